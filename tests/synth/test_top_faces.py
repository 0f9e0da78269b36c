"""The exact top-face painter against analytic areas and the soft renderer's coverage."""

import numpy as np
import pytest
from scipy import ndimage

from jaxpose.assembly.blocks import LIBRARY
from jaxpose.assembly.boxes import boxes_from_layout, footprint_centroid_px
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.render import render_template
from jaxpose.synth.top_faces import draw_top_faces

P = BlockPlacement
SHAPE = (80, 100)
STACKED = {4: P(0.0, 0.0, 0.0, 0), 2: P(16.0, 0.0, 19.2, 0)}  # blue 2x2 on a red 2x4


def _paint(boxes, pose):
    rgb, depth = np.zeros((*SHAPE, 3)), np.zeros(SHAPE)
    draw_top_faces(rgb, depth, boxes, pose)
    return rgb, depth


def test_pixel_count_matches_the_projected_face_area():
    rng = np.random.default_rng(0)
    block = 4
    length, width, height = LIBRARY[block].size_mm
    scale = FOCAL_PX / (CAMERA_HEIGHT_MM - height)
    area = length * width * scale**2  # px^2
    perimeter = 2 * (length + width) * scale
    boxes = boxes_from_layout({block: P(0.0, 0.0, 0.0, 0)})
    counts = []
    for _ in range(20):
        pose = [rng.uniform(-np.pi, np.pi), *rng.uniform(30.0, 60.0, 2)]
        rgb, depth = _paint(boxes, pose)
        painted = depth > 0
        counts.append(painted.sum())
        colour = np.broadcast_to(LIBRARY[block].colour, (painted.sum(), 3))
        np.testing.assert_allclose(rgb[painted], colour)
        assert np.allclose(depth[painted], height)
    assert np.all(np.abs(np.array(counts) - area) < perimeter / 2)
    assert np.mean(counts) == pytest.approx(area, rel=0.03)


def test_agrees_with_the_soft_template_away_from_the_edges():
    boxes = boxes_from_layout(STACKED)
    for pose in ([0.4, 48.3, 37.6], [2.3, 52.0, 41.2], [-1.1, 45.5, 40.0]):
        rgb, depth = _paint(boxes, pose)
        soft = render_template(
            boxes,
            SHAPE,
            np.array(pose, np.float32),
            focal_px=FOCAL_PX,
            camera_height_mm=CAMERA_HEIGHT_MM,
            origin_px=footprint_centroid_px(boxes),
        )
        alpha = np.asarray(soft.alpha)
        # Away from every face edge: the painted height is constant over a 5 x 5 window.
        flat = ndimage.maximum_filter(depth, 5) == ndimage.minimum_filter(depth, 5)
        inside, outside = flat & (alpha > 0.999), alpha < 1e-3
        assert inside.sum() > 100
        # The soft edge (0.5 px sigmoid) leaves < 1% of a neighbour face 2 px from an edge.
        np.testing.assert_allclose(rgb[inside], np.asarray(soft.rgb)[inside], atol=0.01)
        np.testing.assert_allclose(depth[inside], np.asarray(soft.depth)[inside], atol=0.5)
        assert not np.any(depth[outside])
        # The higher (blue, 2x2) face covers the red one beneath it.
        top = depth == depth.max()
        np.testing.assert_allclose(rgb[top], np.broadcast_to(LIBRARY[2].colour, (top.sum(), 3)))


def test_bad_input_is_rejected():
    boxes = boxes_from_layout(STACKED)
    rgb, depth = np.zeros((*SHAPE, 3)), np.zeros(SHAPE)
    with pytest.raises(ValueError, match="image"):
        draw_top_faces(rgb[..., :2], depth, boxes, [0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="image"):
        draw_top_faces(rgb.tolist(), depth, boxes, [0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="depth"):
        draw_top_faces(rgb, depth[:10], boxes, [0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="boxes"):
        draw_top_faces(rgb, depth, STACKED, [0.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="pose"):
        draw_top_faces(rgb, depth, boxes, [0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match="pose"):
        draw_top_faces(rgb, depth, boxes, [0.0, 1.0])
