"""Stored keyframe scores of the assembly parser (jaxpose/methods/assembly/store.py).

References: the key is checked part by part against the versions jax reports; the digest
against a fresh interpreter with another hash seed; reproduction against scores that the same
code computed over the whole space (untouched: no mismatch; one value perturbed beyond the
tolerance: exactly that value flagged).
"""

import dataclasses
import os
import subprocess
import sys

import jax
import jaxlib
import numpy as np
import pytest

from jaxpose.assembly.boxes import rotational_symmetry
from jaxpose.io.block_video import read_block_video
from jaxpose.methods import assembly as ap
from jaxpose.methods.assembly import store
from jaxpose.synth import VideoConfig, build_video, save_video

# the demo's compiled programs (tests/conftest.py); scoring a video: a slow test
pytestmark = [pytest.mark.xdist_group("assembly_programs"), pytest.mark.slow]

_TRAIN = (
    "import jax, sys\n"
    "from jaxpose.methods import assembly as ap\nfrom jaxpose.methods.assembly import store\n"
    "model = ap.AssemblyModel.train([sys.argv[1]], jax.random.key(0),\n"
    "                               settings=ap.QUICK_SETTINGS, max_pixels=5_000)\n"
    "print(store.model_digest(model))\n"
)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A one-video model, its keyframed video inside a set folder and its keyframe scores."""
    root = tmp_path_factory.mktemp("set") / "controlled-n1-seed0"
    config = VideoConfig(hold_frames=(4, 4), reach_frames=1)
    save_video(build_video("tower", "controlled", 1, config=config), root / "video_000")
    model = ap.AssemblyModel.train(
        [root / "video_000"], jax.random.key(0), settings=ap.QUICK_SETTINGS, max_pixels=5_000
    )
    folder = read_block_video(root / "video_000")
    return model, folder, ap.score_modalities(model, folder, frames="keyframes")


def test_the_digest_is_canonical_and_covers_arrays_and_settings(tiny):
    model, folder, _ = tiny
    digest = store.model_digest(model)
    assert len(digest) == 16 and int(digest, 16) >= 0
    # the same model trained in another interpreter with another hash seed
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    other = subprocess.run(
        [sys.executable, "-c", _TRAIN, str(folder.root)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()[-1]
    assert other == digest
    # a copy with equal arrays: equal; one float32 ulp in one classifier mean: different
    means = np.array(model.classifier.means)
    copy = dataclasses.replace(
        model, classifier=dataclasses.replace(model.classifier, means=jax.numpy.asarray(means))
    )
    assert store.model_digest(copy) == digest
    means[0, 0] = np.nextafter(means[0, 0], np.float32(2.0))
    nudged = dataclasses.replace(model.classifier, means=jax.numpy.asarray(means))
    assert store.model_digest(dataclasses.replace(model, classifier=nudged)) != digest
    renamed = dataclasses.replace(model, settings=model.settings._replace(num_rotations=9))
    assert store.model_digest(renamed) != digest
    # no transition smoothing: other transitions, another digest
    unsmoothed = ap.AssemblyModel.train(
        [folder],
        jax.random.key(0),
        settings=model.settings,
        classifier=model.classifier,
        smoothing="none",
    )
    assert store.model_digest(unsmoothed) != digest


def test_the_encoding_ignores_dict_insertion_order_but_not_types():
    def digest(value):
        h = store.hashlib.sha256()
        store._feed(h, value)
        return h.hexdigest()

    assert digest({"a": 1, "b": (2.0, "x")}) == digest({"b": (2.0, "x"), "a": 1})
    assert digest((1,)) != digest((1.0,)) != digest([1.0])
    assert digest(np.zeros(2, np.float32)) != digest(np.zeros(2, np.float64))
    assert digest(np.zeros((2, 1))) != digest(np.zeros((1, 2)))
    with pytest.raises(TypeError, match="canonical"):
        digest({1, 2})  # a set's order depends on the hash seed


def test_the_key_names_version_environment_model_set_and_video(tiny):
    model, folder, _ = tiny
    key = store.ScoreKey.of(model, folder)
    assert ap.SCORER_VERSION == 1
    environment = f"jax-{jax.__version__}_jaxlib-{jaxlib.__version__}_{jax.default_backend()}"
    assert key.path.parts == (
        "scorer-v1",
        environment,
        store.model_digest(model),
        "controlled-n1-seed0",
        "video_000.npz",
    )
    assert store.ScoreKey.of(model, folder.root) == key


def test_scores_round_trip_through_plain_arrays(tmp_path):
    """Every field comes back equal (poses as float64), with ragged sub-part counts, NaN
    poses of unscored states and an empty state's (0, 3) poses; no array needs pickle."""
    rng = np.random.default_rng(0)
    counts = np.array([[0, 1, 2], [0, 3, 1]])
    poses = [[rng.normal(size=(c, 3)).astype(np.float32) for c in row] for row in counts]
    poses[1][2][:] = np.nan
    rgb = ap.VideoScores(
        frames=np.array([4, 9], np.int32),
        granularity="keyframes",
        modality="rgb",
        log_lik=rng.normal(size=(2, 3)),
        scored=np.array([[True, True, False]] * 2),
        poses=poses,
        timings={"plane": 0.5, "register": 12.25},
    )
    scores = {"rgb": rgb, "combined": rgb._replace(modality="combined", log_lik=2 * rgb.log_lik)}
    assert all(a.dtype != object for a in store.scores_to_arrays(scores).values())
    back = store.read_scores(store.write_scores(tmp_path / "a" / "v.npz", scores))
    assert list(back) == ["rgb", "combined"]
    for name, original in scores.items():
        got = back[name]
        assert (got.granularity, got.modality, got.timings) == (
            original.granularity,
            original.modality,
            original.timings,
        )
        for field in ("frames", "log_lik", "scored"):
            np.testing.assert_array_equal(getattr(got, field), getattr(original, field))
            assert getattr(got, field).dtype == getattr(original, field).dtype
        for row, original_row in zip(got.poses, original.poses, strict=True):
            for p, q in zip(row, original_row, strict=True):
                assert p.dtype == np.float64 and p.shape == q.shape
                np.testing.assert_array_equal(p, q)


def test_a_file_with_a_pickled_array_is_refused(tmp_path):
    path = tmp_path / "bad.npz"
    np.savez(path, **{"rgb.frames": np.array([{"a": 1}], dtype=object)})
    with pytest.raises(ValueError, match="pickle"):
        store.read_scores(path)


def test_a_failed_write_leaves_nothing_behind(tmp_path, monkeypatch):
    scores = {
        "rgb": ap.VideoScores(
            np.array([0], np.int32),
            "keyframes",
            "rgb",
            np.zeros((1, 1)),
            np.ones((1, 1), bool),
            [[np.zeros((0, 3))]],
            {},
        )
    }

    def fail(file, **arrays):
        file.write(b"half")
        raise OSError("disk full")

    monkeypatch.setattr(np, "savez_compressed", fail)
    with pytest.raises(OSError, match="disk full"):
        store.write_scores(tmp_path / "v.npz", scores)
    assert list(tmp_path.iterdir()) == []


def _perturbed(scores, t, s):
    """``scores`` with the depth log-likelihood of (t, s) moved by 1e-4 relative (beyond the
    tolerance) and its rgb pose's tx by 0.01 px."""
    depth = scores["depth"].log_lik.copy()
    depth[t, s] *= 1 + 1e-4
    poses = [list(row) for row in scores["rgb"].poses]
    poses[t][s] = poses[t][s].copy()
    poses[t][s][0, 1] += 0.01
    return {
        **scores,
        "depth": scores["depth"]._replace(log_lik=depth),
        "rgb": scores["rgb"]._replace(poses=poses),
    }


def test_reproduction_passes_on_untouched_scores_and_flags_a_perturbed_one(tiny):
    model, folder, scores = tiny
    stored = store.read_scores(store.write_scores(folder.root.parent / "s.npz", scores))
    result = store.reproduce(model, folder, stored, keyframes=2, states=3)
    last = len(scores["rgb"].frames) - 1
    expected = min(3, int(scores["rgb"].scored[0].sum())) + min(
        3, int(scores["rgb"].scored[last].sum())
    )
    assert result.passed and result.pairs == expected and result.video == str(folder.root)
    # the last keyframe's last scored state is always in the sample (first and last are)
    s = int(np.flatnonzero(scores["rgb"].scored[last])[-1])
    assert s != 0 and len(scores["rgb"].poses[last][s])  # a state with sub-parts
    bad = store.reproduce(model, folder, _perturbed(stored, last, s), keyframes=2, states=3)
    frame = int(scores["rgb"].frames[last])
    assert not bad.passed
    assert [(m.modality, m.frame, m.state, m.field) for m in bad.mismatches] == [
        ("rgb", frame, s, "pose"),
        ("depth", frame, s, "log_lik"),
    ]
    log_lik = bad.mismatches[1]
    assert log_lik.stored == pytest.approx(log_lik.fresh * (1 + 1e-4), rel=1e-5)


def test_a_turn_by_a_symmetry_of_the_template_is_the_same_pose(tiny):
    model, folder, scores = tiny
    last = len(scores["rgb"].frames) - 1
    s = int(np.flatnonzero(scores["rgb"].scored[last])[-1])  # always in the sample
    orders = np.array([rotational_symmetry(boxes) for boxes in model.hypotheses()[s]])
    assert orders.max() > 1  # the tower's sub-parts are stacks that a half turn maps onto itself
    c = int(np.argmax(orders))
    period = 2 * np.pi / orders[c]

    def turned(angle):
        poses = [list(row) for row in scores["rgb"].poses]
        poses[last][s] = poses[last][s].copy()
        poses[last][s][c, 0] += angle
        return {**scores, "rgb": scores["rgb"]._replace(poses=poses)}

    for angle in (period, -2 * period):
        assert store.reproduce(model, folder, turned(angle), keyframes=2, states=3).passed
    bad = store.reproduce(model, folder, turned(period / 2), keyframes=2, states=3)
    frame = int(scores["rgb"].frames[last])
    assert [(m.modality, m.frame, m.state, m.field) for m in bad.mismatches] == [
        ("rgb", frame, s, "pose")
    ]


def test_migration_moves_reproduced_entries_and_refuses_stale_ones(tiny, tmp_path):
    model, folder, scores = tiny
    old = tmp_path / "old" / "0123456789ab" / "controlled-n1-seed0" / "video_000.npz"
    last = len(scores["rgb"].frames) - 1
    s = int(np.flatnonzero(scores["rgb"].scored[last])[-1])
    store.write_scores(old, _perturbed(scores, last, s))
    refused = store.migrate([(old, model, folder)], tmp_path / "new", keyframes=2, states=2)
    assert not refused.passed and refused.moved == () and old.exists()
    assert not (tmp_path / "new").exists()

    store.write_scores(old, scores)
    data = old.read_bytes()
    seen = []
    moved = store.migrate(
        [(old, model, folder)], tmp_path / "new", keyframes=2, states=2, progress=seen.append
    )
    target = tmp_path / "new" / store.ScoreKey.of(model, folder).path
    assert moved.passed and moved.moved == (target,) and seen == list(moved.checked)
    assert target.read_bytes() == data and not old.exists()
