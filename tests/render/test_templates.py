"""Soft templates of paper 003 sec. 4.1.1: areas, colours, depths, z-order, orientation, grads."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxpose.assembly.blocks import LIBRARY
from jaxpose.assembly.boxes import BlockBoxes, boxes_from_layout, footprint_centroid_px
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.render import render_template

P = BlockPlacement
SHAPE = (64, 80)
RIG = {"focal_px": FOCAL_PX, "camera_height_mm": CAMERA_HEIGHT_MM}


def _centred(boxes, shape, pose=None, **options):
    """The template with its origin at the footprint centroid, as registration renders it."""
    origin = footprint_centroid_px(boxes)
    return render_template(boxes, shape, pose, origin_px=origin, **RIG, **options)


def _scale(top_mm):
    return FOCAL_PX / (CAMERA_HEIGHT_MM - top_mm)


@pytest.mark.parametrize("block, turns", [(0, 0), (5, 0), (6, 1)])
def test_single_block_area_colour_and_depth(block, turns):
    boxes = boxes_from_layout({block: P(0.0, 0.0, 0.0, turns)})
    t = _centred(boxes, SHAPE)
    length, width, height = LIBRARY[block].size_mm
    expected_area = length * width * _scale(height) ** 2  # mm^2 -> px^2 on the top face
    assert float(t.alpha.sum()) == pytest.approx(expected_area, rel=0.02)
    inside = np.asarray(t.alpha) > 0.99
    assert inside.sum() > 0.3 * expected_area
    np.testing.assert_allclose(
        np.asarray(t.rgb)[inside],
        np.broadcast_to(LIBRARY[block].colour, (inside.sum(), 3)),
        atol=0.01,
    )
    np.testing.assert_allclose(np.asarray(t.depth)[inside], height, atol=0.01 * height)
    assert float(np.abs(t.depth).max()) <= height + 1e-3
    # The long side runs along the image columns unless the brick is turned.
    rows, cols = np.nonzero(inside)
    extent = (np.ptp(cols), np.ptp(rows))
    assert (extent[0] >= extent[1]) == (turns % 2 == 0)


def test_highest_face_wins_and_depth_is_its_height():
    # A green 2x2 on the right half of a red 2x4.
    boxes = boxes_from_layout({4: P(0.0, 0.0, 0.0, 0), 1: P(16.0, 0.0, 19.2, 0)})
    t = render_template(boxes, SHAPE, **RIG)
    cy, cx = (SHAPE[0] - 1) / 2, (SHAPE[1] - 1) / 2
    right = (int(round(cy)), int(round(cx + 16 * _scale(38.4))))
    left = (int(round(cy)), int(round(cx - 16 * _scale(19.2))))
    np.testing.assert_allclose(t.rgb[right], LIBRARY[1].colour, atol=1e-3)
    np.testing.assert_allclose(t.depth[right], 38.4, atol=0.05)
    np.testing.assert_allclose(t.rgb[left], LIBRARY[4].colour, atol=1e-3)
    np.testing.assert_allclose(t.depth[left], 19.2, atol=0.05)


def test_table_y_points_up_the_image_and_turns_are_clockwise_on_screen():
    boxes = boxes_from_layout({0: P(32.0, 48.0, 0.0, 0)})
    t = render_template(boxes, SHAPE, **RIG)
    rows, cols = np.mgrid[0 : SHAPE[0], 0 : SHAPE[1]]
    a = np.asarray(t.alpha)
    u = (a * cols).sum() / a.sum() - (SHAPE[1] - 1) / 2
    v = (a * rows).sum() / a.sum() - (SHAPE[0] - 1) / 2
    s = _scale(19.2)
    np.testing.assert_allclose([u, v], [32 * s, -48 * s], atol=0.05)
    np.testing.assert_allclose(footprint_centroid_px(boxes), [32 * s, -48 * s], atol=1e-4)
    # Pose rotation theta turns the +u axis towards +v (eq. 7 convention).
    long = boxes_from_layout({4: P(0.0, 0.0, 0.0, 0)})
    turned = _centred(long, SHAPE, jnp.array([np.pi / 2, 39.5, 31.5]))
    a = np.asarray(turned.alpha) > 0.5
    assert np.ptp(np.nonzero(a)[0]) > np.ptp(np.nonzero(a)[1])


def test_template_gradient_matches_central_differences():
    boxes = boxes_from_layout({4: P(0.0, 0.0, 0.0, 1), 2: P(0.0, 16.0, 19.2, 0)})
    weights = jax.random.normal(jax.random.key(0), (*SHAPE, 3))

    def f(pose):
        t = _centred(boxes, SHAPE, pose, softness_px=1.0)
        return jnp.sum(weights * t.rgb) + 0.01 * jnp.sum(t.depth * weights[..., 0])

    pose = jnp.array([0.4, 40.3, 31.7])
    grad = np.asarray(jax.grad(f)(pose))
    assert np.all(np.isfinite(grad))
    eps = np.array([1e-3, 1e-2, 1e-2])
    numeric = [(f(pose + e) - f(pose - e)) / (2 * e[i]) for i, e in enumerate(np.diag(eps))]
    np.testing.assert_allclose(grad, np.asarray(numeric), rtol=3e-2, atol=0.05)


def test_padding_rows_are_not_drawn():
    one = boxes_from_layout({3: P(0.0, 0.0, 0.0, 0)})
    padded = boxes_from_layout({3: P(0.0, 0.0, 0.0, 0)}, max_blocks=3)
    assert padded.present.tolist() == [True, False, False]
    np.testing.assert_allclose(_centred(padded, SHAPE).rgb, _centred(one, SHAPE).rgb, atol=1e-6)


def test_bad_input_is_rejected():
    boxes = boxes_from_layout({0: P(0.0, 0.0, 0.0, 0)})
    with pytest.raises(ValueError, match="boxes"):
        render_template({"centre_mm": 0}, SHAPE, **RIG)
    with pytest.raises(ValueError, match="shape"):
        render_template(boxes, (64,), **RIG)
    with pytest.raises(ValueError, match="pose"):
        render_template(boxes, SHAPE, jnp.zeros(2), **RIG)
    with pytest.raises(ValueError, match="pose"):
        render_template(boxes, SHAPE, jnp.array([0.0, np.nan, 1.0]), **RIG)
    with pytest.raises(ValueError, match="top_mm"):
        render_template(boxes, SHAPE, focal_px=FOCAL_PX, camera_height_mm=10.0)
    with pytest.raises(ValueError, match="half_size_mm"):
        render_template(boxes._replace(half_size_mm=np.zeros((1, 2), np.float32)), SHAPE, **RIG)
    with pytest.raises(ValueError, match="boxes.colour"):
        render_template(boxes._replace(colour=np.zeros((2, 3), np.float32)), SHAPE, **RIG)
    with pytest.raises(ValueError, match="origin_px"):
        render_template(boxes, SHAPE, origin_px=np.zeros(3), **RIG)
    with pytest.raises(TypeError, match="focal_px"):
        render_template(boxes, SHAPE)  # the camera is the caller's: render knows no rig
    with pytest.raises(ValueError, match="placements"):
        boxes_from_layout({99: P(0.0, 0.0, 0.0, 0)})
    with pytest.raises(ValueError, match="max_blocks"):
        boxes_from_layout({0: P(0.0, 0.0, 0.0, 0), 1: P(0.0, 0.0, 19.2, 0)}, max_blocks=1)
    assert isinstance(boxes, BlockBoxes)
