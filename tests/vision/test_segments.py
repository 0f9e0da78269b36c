"""Superpixel voting and object proposals (paper 003 end of sec. 5.2.2) on a constructed frame
run through the whole pre-processing chain: plane fit, foreground, left mask, pixel classes."""

import numpy as np
import pytest
from skimage import color, data, draw
from skimage.measure import label

from jaxpose.vision.pixel_classifier import (
    BACKGROUND,
    BLOCKS,
    HANDS,
    PixelClassifier,
    classify_pixels,
)
from jaxpose.vision.plane import fit_table_plane, foreground_mask, mask_left_region
from jaxpose.vision.segments import segment_frame, vote_superpixels

K = np.array([[268.9122, 0.0, 158.4105], [0.0, 269.5376, 158.4105], [0.0, 0.0, 1.0]])
H, W = 240, 320
RED, GREEN, BLUE, YELLOW = (1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 0.75, 0)
SKIN = np.array([0.87, 0.67, 0.55])
# (row0, row1, col0, col1, height mm, colour): three separated parts, one of two blocks.
BLOCKS_2D = {
    "a": [(40, 54, 60, 88, 19.2, RED)],
    "b": [(150, 164, 200, 214, 19.2, BLUE)],
    "c": [(100, 114, 120, 148, 19.2, YELLOW), (114, 128, 130, 144, 38.4, GREEN)],
}
SLEEVE = (5, 75, 200, 300, 90.0, BLUE)  # 7000 px of saturated blue, an arm's height
LEFT_DISTRACTOR = (100, 130, 0, 25, 30.0, RED)  # inside the masked left tenth


def _classifier():
    """Nearest-colour classifier: the four block colours and three skin shades."""
    means = np.vstack([RED, GREEN, BLUE, YELLOW, SKIN * 0.75, SKIN * 0.9, SKIN * 1.05])
    counts = np.array([[1, 1, 1, 1, 0, 0, 0], [0, 0, 0, 0, 1, 1, 1]], float)
    return PixelClassifier(np.clip(means, 0, 1), counts, smoothing=0.01)


def _frame(seed=0, boxes=None, hand_ellipse=(190, 90, 20, 40)):
    """rgb uint8, uint16 depth (mm) of a table 606 mm below the camera with boxes, a skin blob
    (the hand, 70 mm high: above the blocks), the sleeve and the left distractor; and the hand
    mask."""
    rng = np.random.default_rng(seed)
    if boxes is None:
        boxes = [b for part in BLOCKS_2D.values() for b in part] + [SLEEVE, LEFT_DISTRACTOR]
    normal = np.array([0.03, -0.02, -1.0]) / np.linalg.norm([0.03, -0.02, -1.0])
    offset = 606.0 * -normal[2]
    v, u = np.mgrid[0:H, 0:W].astype(float)
    ray_dot_n = np.stack([u, v, np.ones_like(u)], -1) @ np.linalg.inv(K).T @ normal
    lift = np.zeros((H, W))
    rgb = color.gray2rgb(data.camera()[:H, :W] / 255.0) * [0.8, 0.7, 0.6]
    for r0, r1, c0, c1, h, colour in boxes:
        lift[r0:r1, c0:c1] = h
        rgb[r0:r1, c0:c1] = colour
    rr, cc = draw.ellipse(*hand_ellipse, shape=(H, W))
    hand = np.zeros((H, W), bool)
    hand[rr, cc] = True
    lift[hand] = 70.0
    rgb[hand] = SKIN * (0.75 + 0.3 * data.moon()[:H, :W, None][hand] / 255.0)
    rgb[43:45, 64:68] = rgb[49:51, 80:84] = 1.0  # specular highlights on block a (S = 0)
    rgb = np.clip(rgb + rng.normal(0, 0.02, rgb.shape), 0, 1)
    depth = -(offset - lift) / ray_dot_n + rng.normal(0, 1.5, (H, W))
    return (rgb * 255).astype(np.uint8), np.round(depth).astype(np.uint16), hand


def _preprocess(rgb, depth, **kwargs):
    plane = fit_table_plane(depth, K, rng=0).plane
    fg = mask_left_region(foreground_mask(depth, K, plane), 0.1)
    pixel_labels = classify_pixels(_classifier(), rgb, fg)
    return segment_frame(rgb, fg, pixel_labels, **kwargs), pixel_labels


def _expected(part):
    mask = np.zeros((H, W), bool)
    for r0, r1, c0, c1, *_ in part:
        mask[r0:r1, c0:c1] = True
    rows, cols = np.nonzero(mask)
    return mask, np.array([cols.mean(), rows.mean()]), mask.sum()


def test_vote_superpixels_hand_example():
    sp = np.array([[1, 1, 1, 2, 2], [1, 1, 3, 2, 2], [0, 0, 3, 3, 2]])
    px = np.array([[1, 1, 0, 2, 2], [2, 1, 0, 1, 2], [2, 2, 0, 1, 0]])
    # sp 1: blocks 3, hands 1, bg 1 -> blocks; sp 2: hands 3, blocks 1, bg 1 -> hands;
    # sp 3: bg 2, blocks 1 -> background; label 0 -> background whatever its pixels say.
    want = np.array([[1, 1, 1, 2, 2], [1, 1, 0, 2, 2], [0, 0, 0, 0, 2]])
    np.testing.assert_array_equal(vote_superpixels(sp, px), want)
    # a tie between blocks and hands goes to blocks
    np.testing.assert_array_equal(vote_superpixels(np.ones((1, 2), int), [[2, 1]]), [[1, 1]])


def test_proposals_are_the_block_parts():
    rgb, depth, hand = _frame()
    seg, pixel_labels = _preprocess(rgb, depth)
    props = seg.proposals
    assert len(props.areas) == len(BLOCKS_2D) == seg.segments.max()
    for part in BLOCKS_2D.values():
        mask, centroid, area = _expected(part)
        i = int(np.argmin(np.linalg.norm(props.centroids - centroid, axis=1)))
        np.testing.assert_allclose(props.centroids[i], centroid, atol=1.0)
        assert abs(props.areas[i] - area) <= 0.02 * area
        rows, cols = np.nonzero(mask)
        np.testing.assert_allclose(
            props.bboxes[i], [cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], atol=1
        )
        assert np.mean(seg.segments[mask] == i + 1) > 0.98
    # the highlights were background pixels; the vote gives them back to block a
    assert np.all(pixel_labels[43:45, 64:68] == BACKGROUND)
    assert np.all(seg.labels[43:45, 64:68] == BLOCKS)
    # the hand is hands (missing data), never a proposal; the sleeve and the left object are gone
    assert np.mean(seg.labels[hand] == HANDS) > 0.95
    assert not np.any(seg.segments[hand])
    r0, r1, c0, c1, *_ = SLEEVE
    assert np.all(pixel_labels[r0:r1, c0:c1] == BLOCKS)
    assert np.all(seg.labels[r0:r1, c0:c1] == BACKGROUND)
    assert not np.any(seg.segments[:, :32]) and np.all(seg.superpixels[:, :32] == 0)


def test_partly_occluded_block_keeps_its_visible_part():
    rgb, depth, hand = _frame(seed=2, hand_ellipse=(171, 190, 16, 30))  # over block b
    seg, _ = _preprocess(rgb, depth)
    mask, *_ = _expected(BLOCKS_2D["b"])
    visible = mask & ~hand
    assert 0.5 * mask.sum() < visible.sum() < 0.9 * mask.sum()
    rows, cols = np.nonzero(visible)
    centroid = np.array([cols.mean(), rows.mean()])
    assert len(seg.proposals.areas) == len(BLOCKS_2D)
    i = int(np.argmin(np.linalg.norm(seg.proposals.centroids - centroid, axis=1)))
    np.testing.assert_allclose(seg.proposals.centroids[i], centroid, atol=1.5)
    assert abs(seg.proposals.areas[i] - visible.sum()) <= 0.1 * visible.sum()
    assert np.mean(seg.labels[hand] == HANDS) > 0.95 and not np.any(seg.segments[hand])
    # the hand is the one occluder: its hands-class pixels, grouped (scikit-image's labelling)
    groups = label(seg.labels == HANDS, connectivity=2)
    areas = np.bincount(groups.ravel())[1:]
    assert seg.occluders.areas.tolist() == sorted(areas[areas >= 100].tolist(), reverse=True)
    rows, cols = np.nonzero(groups == 1 + int(np.argmax(areas)))
    np.testing.assert_allclose(seg.occluders.centroids[0], [cols.mean(), rows.mean()], atol=1e-4)
    assert abs(seg.occluders.areas[0] - hand.sum()) <= 0.1 * hand.sum()
    # a threshold above its area leaves no occluder
    high, _ = _preprocess(rgb, depth, min_occluder_area=10 * int(hand.sum()))
    assert high.occluders.centroids.shape == (0, 2)


def test_size_threshold_is_what_removes_the_sleeve():
    rgb, depth, _ = _frame(seed=1)
    seg, _ = _preprocess(rgb, depth, max_segment_area=10_000)
    assert len(seg.proposals.areas) == len(BLOCKS_2D) + 1
    _, centroid, area = _expected([SLEEVE])
    i = int(np.argmax(seg.proposals.areas))
    np.testing.assert_allclose(seg.proposals.centroids[i], centroid, atol=1.0)
    assert abs(seg.proposals.areas[i] - area) <= 0.02 * area
    # raising the lower bound above the small blocks' area drops them too
    seg, _ = _preprocess(rgb, depth, max_segment_area=10_000, min_segment_area=500)
    assert len(seg.proposals.areas) == 2 and np.all(seg.proposals.areas >= 500)  # c, sleeve


def test_no_blocks_no_proposals():
    rgb, depth, hand = _frame(boxes=[])  # only the hand above the table
    seg, _ = _preprocess(rgb, depth)
    assert seg.proposals.centroids.shape == (0, 2) and seg.proposals.bboxes.shape == (0, 4)
    assert not seg.segments.any() and np.mean(seg.labels[hand] == HANDS) > 0.95
    empty = segment_frame(rgb, np.zeros((H, W), bool), np.zeros((H, W), np.int8))
    assert not empty.superpixels.any() and np.all(empty.labels == BACKGROUND)
    assert empty.proposals.areas.shape == (0,)


def test_bad_input():
    rgb = np.zeros((6, 8, 3), np.uint8)
    fg = np.ones((6, 8), bool)
    px = np.ones((6, 8), np.int8)
    with pytest.raises(ValueError, match="foreground: expected shape"):
        segment_frame(rgb, fg[:5], px)
    with pytest.raises(ValueError, match="pixel_labels: expected an integer"):
        segment_frame(rgb, fg, px.astype(float))
    with pytest.raises(ValueError, match="min_segment_area: expected <="):
        segment_frame(rgb, fg, px, max_segment_area=10, min_segment_area=20)
    with pytest.raises(ValueError, match="superpixel_area"):
        segment_frame(rgb, fg, px, superpixel_area=0)
    with pytest.raises(ValueError, match="pixel_labels: expected codes"):
        vote_superpixels(np.ones((2, 2), int), np.full((2, 2), 5))
    with pytest.raises(ValueError, match="superpixels: expected labels >= 0"):
        vote_superpixels(-np.ones((2, 2), int), np.ones((2, 2), int))
