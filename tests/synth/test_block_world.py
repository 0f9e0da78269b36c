"""Tests of the block-assembly test world (jaxpose.synth.blocks), against K maths and replays."""

import numpy as np
import pytest

from jaxpose.assembly.actions import connect, disconnect
from jaxpose.assembly.blocks import BRICK_HEIGHT_MM, LIBRARY, STUD_HEIGHT_MM
from jaxpose.assembly.lattice import BlockPlacement, EdgeLabel
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, RIG_INTRINSICS
from jaxpose.assembly.state import AssemblyState, layout
from jaxpose.assembly.state_space import TARGET_MODELS
from jaxpose.synth import block_scene as scene
from jaxpose.synth import block_scripts as scripts
from jaxpose.synth import blocks as B

FAST = scripts.VideoConfig(hold_frames=(6, 7), reach_frames=2)
FAST_CHILD = scripts.VideoConfig(
    **{**scripts.CHILD.__dict__, "hold_frames": (6, 8), "reach_frames": 2}
)


def _state(*blocks):
    return AssemblyState.from_layout([{b: BlockPlacement.on_lattice(*p) for b, p in blocks}])


def _table_points(rows, cols, depth_mm):
    """Table-frame (mm) points seen through pixel centres at camera depth ``depth_mm``."""
    k = RIG_INTRINSICS
    x = (cols - k.cx) / k.fx * depth_mm
    y = -(rows - k.cy) / k.fy * depth_mm  # camera y points down the table's -y
    return x, y


@pytest.fixture(scope="module")
def controlled():
    return B.build_video("tower", "controlled", 3, config=FAST)


@pytest.fixture(scope="module")
def child():
    return B.build_video("bridge", "child", 5, config=FAST_CHILD)


def test_depth_matches_analytic_heights():
    # a 2x4 (id 4) on the table, a 2x2 (id 0) on top at +1 stud in x
    state = _state((4, (0, 0, 0, 0)), (0, (1, 0, 1, 0)))
    frame = scene.render_state(state, [scene.TablePose(0.0, 0.0, 0.0)])
    place = layout(state)[0]
    assert place[4][:3] == (0.0, 0.0, 0.0)  # the root sits at the sub-part origin
    ux = place[0].x_mm  # +-16 mm: the canonical frame may be the half-turned one
    assert abs(ux) == 16.0
    rows, cols = np.indices(frame.labels.shape)
    top1 = CAMERA_HEIGHT_MM - BRICK_HEIGHT_MM
    top2 = CAMERA_HEIGHT_MM - 2 * BRICK_HEIGHT_MM
    assert np.isclose(top1, 586.8)
    x, y = _table_points(rows, cols, top1)
    studs = LIBRARY[4].stud_positions_mm()[:, :2]
    far = np.min(np.hypot(x[..., None] - studs[:, 0], y[..., None] - studs[:, 1]), -1) > 6.0
    inside = (
        (np.abs(x) < 30.0) & (np.abs(y) < 14.0) & (x * np.sign(ux) < -1.0)
    )  # clear of the 2x2 above
    face = inside & far
    assert face.sum() > 50
    np.testing.assert_allclose(frame.depth_mm[face], top1, atol=0.5)
    assert np.all(frame.labels[face] == 4)
    lower = studs[:, 0] * np.sign(ux) < 0
    # stud tops of the uncovered half of the lower brick are 3.4 mm higher
    near = (
        np.min(np.hypot(x[..., None] - studs[lower, 0], y[..., None] - studs[lower, 1]), -1) < 3.0
    )
    np.testing.assert_allclose(frame.depth_mm[near], top1 - STUD_HEIGHT_MM, atol=0.5)
    # the upper brick's top face, between its studs
    x2, y2 = _table_points(rows, cols, top2)
    upper = LIBRARY[0].stud_positions_mm()[:, :2] + (ux, 0.0)
    gap = np.min(np.hypot(x2[..., None] - upper[:, 0], y2[..., None] - upper[:, 1]), -1) > 6.0
    face2 = gap & (np.abs(x2 - ux) < 14.0) & (np.abs(y2) < 14.0)
    np.testing.assert_allclose(frame.depth_mm[face2], top2, atol=0.5)
    # the table far from the blocks
    table = frame.labels == scene.TABLE
    np.testing.assert_allclose(frame.depth_mm[table], CAMERA_HEIGHT_MM, atol=0.5)


@pytest.mark.parametrize("yaw", [0.0, np.pi / 2])
def test_footprint_and_position_follow_the_projection(yaw):
    # two 2x4 bricks stacked exactly: the top one hides the lower one from above
    state = _state((4, (0, 0, 0, 0)), (5, (0, 0, 1, 0)))
    x0, y0 = 10.0, 20.0
    frame = scene.render_state(state, [scene.TablePose(x0, y0, yaw)])
    depth = CAMERA_HEIGHT_MM - 2 * BRICK_HEIGHT_MM
    length, width, _ = LIBRARY[5].size_mm
    ex, ey = (length, width) if yaw == 0 else (width, length)
    k = RIG_INTRINSICS
    mask = frame.labels == 5
    rows, cols = np.nonzero(mask)
    assert abs((cols.max() - cols.min() + 1) - ex * k.fx / depth) <= 1.5
    assert abs((rows.max() - rows.min() + 1) - ey * k.fy / depth) <= 1.5
    assert abs(mask.sum() - ex * ey * k.fx * k.fy / depth**2) / mask.sum() < 0.08
    # centroid at the projected centre (x right, table y up the image)
    assert abs(cols.mean() - (k.cx + k.fx * x0 / depth)) < 0.6
    assert abs(rows.mean() - (k.cy - k.fy * y0 / depth)) < 0.6
    assert set(np.unique(frame.labels)) == {scene.TABLE, 5}


def test_hands_are_labelled_and_effects_apply():
    state = _state((4, (0, 0, 0, 0)), (5, (0, 0, 1, 0)))
    hand = scene.HandPose((0.0, 0.0), 120.0, -np.pi / 2)
    effects = scene.SensorEffects(pixel_sigma=3.0, depth_noise=True, hole_fraction=0.05)
    frame = scene.render_state(
        state, [scene.TablePose(0, 0, 0)], hands=[hand], effects=effects, rng=1
    )
    hand_px = frame.labels == scene.HAND
    assert hand_px.sum() > 500
    assert np.nanmax(frame.depth_mm[hand_px]) < CAMERA_HEIGHT_MM - 80  # hovering above
    assert 0.02 < np.isnan(frame.depth_mm).mean() < 0.08
    # the hand hides part of the brick (fingertips reach the table origin)
    assert (frame.labels == 5).sum() < 29 * 14


def test_bad_arguments():
    state = _state((4, (0, 0, 0, 0)), (5, (0, 0, 1, 0)))
    with pytest.raises(ValueError, match="placements"):
        scene.render_state(state, [])
    with pytest.raises(ValueError, match="placements\\[0\\]"):
        scene.render_state(state, [(0.0, np.nan, 0.0)])
    with pytest.raises(ValueError, match="rng"):
        scene.render_state(state, [(0, 0, 0)], effects=scene.SensorEffects(pixel_sigma=1.0))
    with pytest.raises(ValueError, match="kind"):
        B.build_video("tower", "adult")
    with pytest.raises(ValueError, match="target"):
        B.build_video("castle")
    with pytest.raises(ValueError, match="hold_frames"):
        scripts.VideoConfig(hold_frames=(4, 4), reach_frames=2)


def _replay(video):
    state = AssemblyState(LIBRARY)
    assert video.states[0] == state
    for k, action in enumerate(video.actions):
        a, b = action["a"], action["b"]
        if action["action"] == "connect":
            state = connect(state, a, b, EdgeLabel.from_json(action["label"]))
        else:
            state = disconnect(state, a, b)
        assert state == video.states[k + 1]
        # the state changes exactly at the action frame
        t = action["frame"]
        assert video.frame_states[t - 1] == k and video.frame_states[t] == k + 1


@pytest.mark.slow
def test_controlled_video_ground_truth(controlled):
    v = controlled
    assert v.rgb.shape[1:] == (240, 320, 3) and v.rgb.dtype == np.uint8
    _replay(v)
    assert v.states[-1] == TARGET_MODELS[0].state
    assert len(v.keyframes) == len(v.states)
    for k, f in enumerate(v.keyframes):
        assert v.frame_states[f] == k
        assert v.occlusion[f] == 0.0  # controlled: unobstructed keyframes
        seen = set(np.unique(v.labels[f])) - {scene.TABLE}
        assert seen and seen <= set(v.states[k].blocks) or v.states[k].is_empty()
    assert (v.labels == scene.HAND).any()  # hands appear around actions ...
    assert not (v.labels[v.keyframes] == scene.HAND).any()  # ... never in keyframes
    # sub-parts move smoothly: the visible centroid moves < 3 px between frames of a state
    f = np.flatnonzero(v.frame_states == 2)
    cents = [np.argwhere(v.labels[i] >= 0).mean(0) for i in f if not (v.labels[i] == -2).any()]
    assert np.max(np.abs(np.diff(cents, axis=0))) < 3.0


@pytest.mark.slow
def test_child_video_ground_truth(child):
    _replay(child)
    for k, f in enumerate(child.keyframes):
        frames = np.flatnonzero(child.frame_states == k)
        assert child.frame_states[f] == k
        assert child.occlusion[f] == child.occlusion[frames].min()  # least occluded
    assert np.isnan(child.depth_mm).any()


@pytest.mark.slow
def test_determinism(controlled):
    again = B.build_video("tower", "controlled", 3, config=FAST)
    np.testing.assert_array_equal(again.rgb, controlled.rgb)
    np.testing.assert_array_equal(again.depth_mm, controlled.depth_mm)
    assert again.ground_truth() == controlled.ground_truth()


@pytest.mark.slow
def test_state_sequence_is_the_video_ground_truth(child):
    # the script-only sequence equals the rendered video's states, for the same arguments
    seed = child.meta["seed"]
    states = scripts.state_sequence(child.meta["target"], "child", seed, config=FAST_CHILD)
    assert states == child.states
    target, video_seed = scripts.video_plan(7, seed=1)
    assert target == TARGET_MODELS[1]
    assert scripts.video_plan(7, seed=1) == (target, video_seed) != scripts.video_plan(7, seed=2)
    with pytest.raises(ValueError, match="kind"):
        scripts.state_sequence("tower", "adult")
    with pytest.raises(ValueError, match="index"):
        scripts.video_plan(-1)
