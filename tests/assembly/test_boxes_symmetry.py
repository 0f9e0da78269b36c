"""The order of a sub-part template's rotational symmetry (``rotational_symmetry``), against
the soft renderer: a template rendered in its canonical pose on a square grid centred on the
footprint centroid is unchanged by ``np.rot90`` exactly when the order says so."""

import numpy as np
import pytest

from jaxpose.assembly.boxes import boxes_from_layout, footprint_centroid_px, rotational_symmetry
from jaxpose.assembly.lattice import BlockPlacement as P
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.render import render_template

R2, G2, B2, R4, G4 = 0, 1, 2, 4, 5  # red, green, blue 2x2; red, green 2x4
LAYOUTS = {
    "2x2": ({R2: P.on_lattice(0, 0, 0, 0)}, 4),
    "2x4": ({R4: P.on_lattice(0, 0, 0, 0)}, 2),
    "2x4 turned": ({R4: P.on_lattice(0, 0, 0, 1)}, 2),
    "2x2 tower of two colours": ({R2: P.on_lattice(0, 0, 0, 0), G2: P.on_lattice(0, 0, 1, 0)}, 4),
    "2x2 centred on a 2x4": ({R4: P.on_lattice(0, 0, 0, 0), G2: P.on_lattice(0, 0, 1, 0)}, 2),
    "2x4 crossed on a 2x4": ({R4: P.on_lattice(0, 0, 0, 0), G4: P.on_lattice(0, 0, 1, 1)}, 2),
    "2x2 on one end of a 2x4": ({R4: P.on_lattice(0, 0, 0, 0), G2: P.on_lattice(1, 0, 1, 0)}, 1),
    "two 2x2 side by side": ({R2: P.on_lattice(0, 0, 0, 0), B2: P.on_lattice(1, 0, 0, 0)}, 1),
}


def _canonical_template(boxes, size=81):
    template = render_template(
        boxes, (size, size), origin_px=footprint_centroid_px(boxes),
        focal_px=FOCAL_PX, camera_height_mm=CAMERA_HEIGHT_MM,
    )  # fmt: skip
    return np.concatenate([np.asarray(template.rgb), np.asarray(template.depth)[..., None]], -1)


@pytest.mark.parametrize("name", LAYOUTS)
def test_the_order_is_the_symmetry_of_the_rendered_template(name):
    placements, order = LAYOUTS[name]
    boxes = boxes_from_layout(placements)
    assert rotational_symmetry(boxes) == order
    image = _canonical_template(boxes)
    assert np.ptp(image[..., 3]) > 1.0  # something is drawn
    for quarter_turns in (1, 2):
        gap = np.abs(np.rot90(image, quarter_turns) - image).max()
        if order * quarter_turns % 4 == 0:  # a turn by a multiple of 2 pi / order
            assert gap < 1e-3, (name, quarter_turns, gap)
        else:
            assert gap > 0.1, (name, quarter_turns, gap)


def test_padding_rows_are_ignored():
    placements, order = LAYOUTS["2x4"]
    assert rotational_symmetry(boxes_from_layout(placements, max_blocks=3)) == order
