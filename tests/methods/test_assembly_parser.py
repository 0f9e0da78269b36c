"""Paper 003's parser end to end on the test world: train on two videos, parse a third."""

import json

import cv2
import jax
import numpy as np
import pytest

from jaxpose.assembly.state import edges_with_poses, layout
from jaxpose.io.block_video import read_block_video
from jaxpose.methods import assembly as ap
from jaxpose.synth.block_scripts import VideoConfig
from jaxpose.synth.blocks import build_video, save_video

# The demo's settings, in its xdist group: one worker compiles the registration programs of them
# all (tests/conftest.py).
pytestmark = [pytest.mark.xdist_group("assembly_programs"), pytest.mark.slow]
SHORT = VideoConfig(hold_frames=(4, 4), reach_frames=1)
SETTINGS = ap.QUICK_SETTINGS


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Two training videos of different targets and a test video of one of them."""
    root = tmp_path_factory.mktemp("blocks")
    for name, target, seed in (("train_tower", "tower", 1), ("train_pyramid", "pyramid", 2)):
        save_video(build_video(target, "controlled", seed, config=SHORT), root / name)
    save_video(build_video("tower", "controlled", 3, config=SHORT), root / "test")
    model = ap.AssemblyModel.train(
        [root / "train_tower", root / "train_pyramid"],
        jax.random.key(0),
        settings=SETTINGS,
        max_pixels=20_000,
    )
    scores = ap.score_video(model, root / "test", frames="keyframes")
    return root, model, scores


def _truth(model, folder, frames):
    states = folder.ground_truth_states()
    frame_states = folder.ground_truth()["frame_states"]
    return np.array([model.space.index(states[frame_states[f]]) for f in frames])


def test_model_holds_the_training_states_and_both_granularities(world):
    root, model, _ = world
    # empty + three tower states + the pyramid's states (2x4 pair bridged, then the 2x2)
    expected = {s for name in ("train_tower", "train_pyramid")
                for s in read_block_video(root / name).ground_truth_states()}  # fmt: skip
    assert set(model.space.states) == expected and model.space.states[0].is_empty()
    key_a = np.exp(np.asarray(model.keyframe_transitions.log_transition))
    frame_a = np.exp(np.asarray(model.frame_transitions.log_transition))
    np.testing.assert_allclose(key_a.sum(1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(frame_a.sum(1), 1.0, rtol=1e-5)
    # Keyframes change state at every step; frames hold a state for 4 frames: 3 counts to
    # itself, 1 to the next state and the smoothing's extra 1 into the empty state (5.3.2).
    tower_2 = 1  # first non-empty state of the first training video
    assert key_a[tower_2, tower_2] == 0.0
    assert frame_a[tower_2, tower_2] == pytest.approx(3 / 5, rel=1e-5)
    assert frame_a[tower_2, 0] == pytest.approx(1 / 5, rel=1e-5)


def test_keyframe_states_are_decoded(world):
    root, model, scores = world
    folder = read_block_video(root / "test")
    np.testing.assert_array_equal(scores.frames, folder.keyframes)
    assert scores.log_lik.shape == (len(folder.keyframes), len(model.space))
    result = ap.decode(model, scores)
    truth = _truth(model, folder, result.frames)
    accuracy = float(np.mean(result.path == truth))
    assert accuracy >= 0.75, (result.path, truth)
    assert result.path[0] == 0  # every sequence starts empty
    # The registered tower lies on its segment: its translation is near the proposal centroid.
    for f, state, pose in zip(result.frames[1:], result.states[1:], result.poses[1:], strict=True):
        assert pose.shape == (len(layout(state)), 3) and np.all(np.isfinite(pose))
        pre = ap.preprocess_frame(
            folder.rgb(int(f)), folder.depth_mm(int(f)), folder.intrinsics.K, model.classifier,
            model.settings,
        )  # fmt: skip
        assert np.min(np.linalg.norm(pre.centroids - pose[0, 1:], axis=1)) < 4.0
    assert set(result.timings) == {"plane", "classify", "segment", "register", "decode"}


def test_pruning_never_beats_exact_viterbi_and_visits_fewer_states(world):
    _, model, scores = world
    exact = ap.decode(model, scores, prune=0.0)
    pruned = ap.decode(model, scores, prune=0.5)
    assert pruned.log_score <= exact.log_score + 1e-6 * abs(exact.log_score)
    assert pruned.visited_fraction < exact.visited_fraction
    # Exact Viterbi against brute force over all state paths of the keyframes.
    tm = model.keyframe_transitions
    a, pi = np.asarray(tm.log_transition, np.float64), np.asarray(tm.log_initial, np.float64)
    lik = scores.log_lik
    best = -np.inf
    for path in np.ndindex(*(lik.shape[1],) * lik.shape[0]):
        score = pi[path[0]] + lik[0, path[0]]
        score += sum(a[path[t - 1], path[t]] + lik[t, path[t]] for t in range(1, len(path)))
        best = max(best, score)
    assert exact.log_score == pytest.approx(best, rel=1e-6)


def test_overlay_paints_the_registered_template(world):
    root, model, scores = world
    folder = read_block_video(root / "test")
    result = ap.decode(model, scores)
    t = len(result.frames) - 1
    frame = folder.rgb(int(result.frames[t]))
    image = ap.overlay(frame, result.states[t], result.poses[t], opacity=1.0)
    assert image.dtype == np.uint8 and image.shape == frame.shape
    x, y = np.rint(result.poses[t][0, 1:]).astype(int)
    # the centre of the tower's template shows the colour of its highest block
    part = layout(result.states[t])[0]
    top = result.states[t].library[max(part, key=lambda b: part[b].z_mm)].colour
    np.testing.assert_allclose(image[y, x] / 255.0, top, atol=0.05)
    untouched = ap.overlay(frame, result.states[0], result.poses[0])
    np.testing.assert_array_equal(untouched, frame)


def test_parse_video_folder_json_and_overlays(world, tmp_path):
    root, model, _ = world
    out = tmp_path / "overlays"
    summary = ap.parse_video_folder(
        root / "test", model, frames="keyframes", prune=0.0, out_dir=out
    )
    text = json.dumps(summary)  # JSON-ready
    assert json.loads(text)["n_states"] == len(model.space)
    last = summary["sequence"][-1]
    assert last["edges"] == edges_with_poses(model.space.states[last["state"]])
    assert sorted(p.name for p in out.iterdir()) == summary["overlays"]
    png = cv2.imread(str(out / summary["overlays"][0]))
    assert png.shape == (240, 320, 3)


def test_bad_inputs(world, tmp_path):
    root, model, scores = world
    with pytest.raises(ValueError, match="modality"):
        ap.score_video(model, root / "test", modality="infrared")
    with pytest.raises(ValueError, match="frames"):
        ap.score_video(model, root / "test", frames="all")
    with pytest.raises(ValueError, match="prune"):
        ap.decode(model, scores, prune=1.0)
    with pytest.raises(ValueError, match="prune"):
        ap.parse_video(model, root / "test", prune=-0.1)
    with pytest.raises(ValueError, match="model"):
        ap.decode(None, scores)
    with pytest.raises(ValueError, match="videos"):
        ap.AssemblyModel.train([], jax.random.key(0))
    with pytest.raises(ValueError, match="key"):
        ap.AssemblyModel.train([root / "test"], 0)
    with pytest.raises(ValueError, match="settings.parallax"):
        ap.AssemblyModel.train([root / "test"], jax.random.key(0),
                               settings=ap.ParserSettings(parallax=1))  # fmt: skip
    with pytest.raises(FileNotFoundError):
        ap.score_video(model, tmp_path / "nowhere")
    with pytest.raises(ValueError, match="rgb: expected uint8"):
        ap.preprocess_frame(np.zeros((4, 4, 3)), np.ones((4, 4)), np.eye(3), model.classifier)
    with pytest.raises(ValueError, match="depth_mm"):
        ap.preprocess_frame(
            np.zeros((4, 4, 3), np.uint8), np.ones((4, 5)), np.eye(3), model.classifier
        )
    with pytest.raises(ValueError, match="poses"):
        ap.overlay(np.zeros((8, 8, 3), np.uint8), model.space.states[1], np.zeros((2, 3)))
    occupied = tmp_path / "occupied"
    occupied.mkdir()
    (occupied / "keep.txt").write_text("x")
    with pytest.raises(ValueError, match="out_dir"):
        ap.parse_video_folder(root / "test", model, out_dir=occupied)
    assert [p.name for p in occupied.iterdir()] == ["keep.txt"]


def test_modalities_share_one_pass_and_reachable_states_suffice(world):
    root, model, scores = world
    every = ap.score_modalities(model, root / "test", frames="keyframes", reachable_only=False)
    assert every["rgb"].scored.all() and np.all(np.isfinite(every["rgb"].log_lik))
    np.testing.assert_array_equal(
        every["combined"].log_lik, every["rgb"].log_lik + every["depth"].log_lik
    )
    # the fusion module's weight 1 is the paper's sum, scores and timings; 0 is RGB alone
    fused = ap.combine(every, 1.0)
    np.testing.assert_array_equal(fused.log_lik, every["combined"].log_lik)
    assert fused.timings == every["combined"].timings
    rgb_only = ap.combine(every, 0.0)
    np.testing.assert_array_equal(
        ap.decode(model, rgb_only).path, ap.decode(model, every["rgb"]).path
    )
    # reachable-only scores: the same values where scored, -inf elsewhere (at the first
    # keyframe only the empty state is reachable: every assembly starts empty)
    assert not scores.scored.all() and scores.scored[0, 0] and scores.scored[0].sum() == 1
    done = scores.scored
    np.testing.assert_array_equal(scores.log_lik[done], every["rgb"].log_lik[done])
    assert np.all(scores.log_lik[~scores.scored] == -np.inf)
    for prune in (0.0, 1e-30, 0.5):
        a, b = ap.decode(model, scores, prune=prune), ap.decode(model, every["rgb"], prune=prune)
        np.testing.assert_array_equal(a.path, b.path)
        assert a.log_score == b.log_score and a.visited_fraction == b.visited_fraction


def test_fold_models_reuse_the_classifier_and_select_their_states(world):
    root, model, scores = world
    extra = [read_block_video(root / "test").ground_truth_states()]
    fold = ap.AssemblyModel.train(
        [root / "train_pyramid"], jax.random.key(1), settings=SETTINGS,
        classifier=model.classifier, sequences=extra,
    )  # fmt: skip
    assert fold.classifier is model.classifier
    # the pyramid video's states plus the extra tower sequence's: the same set as the model's
    assert set(fold.space.states) == set(model.space.states)
    index = [model.space.index(s) for s in fold.space.states]
    sub = scores.select(index)
    np.testing.assert_array_equal(sub.log_lik, scores.log_lik[:, index])
    assert [len(p) for p in sub.poses[-1]] == [len(layout(s)) for s in fold.space.states]
    with pytest.raises(ValueError, match="states"):
        scores.select([len(model.space)])
    with pytest.raises(ValueError, match=r"sequences\[0\]"):
        ap.AssemblyModel.train([root / "test"], jax.random.key(0), sequences=[[None]],
                               classifier=model.classifier)  # fmt: skip
    with pytest.raises(ValueError, match="classifier"):
        ap.AssemblyModel.train([root / "test"], jax.random.key(0), classifier="kmeans")
