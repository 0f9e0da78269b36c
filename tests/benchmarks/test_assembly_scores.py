"""The parsing benchmark's per-video score cache (benchmarks/assembly/_scores.py)."""

import os
import subprocess
import sys

import jax
import numpy as np
import pytest

from benchmarks.assembly import _scores, parsing
from jaxpose.methods import assembly_parser as ap
from jaxpose.synth.block_video_io import read_block_video
from jaxpose.synth.blocks import VideoConfig, build_video, save_video

pytestmark = pytest.mark.xdist_group("assembly_programs")  # the demo's programs (tests/conftest.py)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A one-video model and a keyframed video inside a set folder."""
    root = tmp_path_factory.mktemp("set") / "controlled-n1-seed0"
    config = VideoConfig(hold_frames=(4, 4), reach_frames=1)
    save_video(build_video("tower", "controlled", 1, config=config), root / "video_000")
    model = ap.AssemblyModel.train([root / "video_000"], jax.random.key(0),
                                   settings=ap.QUICK_SETTINGS, max_pixels=5_000)  # fmt: skip
    return model, read_block_video(root / "video_000")


def test_scores_are_written_once_and_read_back(tiny, tmp_path, monkeypatch):
    model, folder = tiny
    monkeypatch.setenv("JAXPOSE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(_scores, "ARCHIVE", tmp_path / "archive")
    assert not _scores.is_cached(model, folder)
    first = _scores.cached_keyframe_scores(model, folder)
    assert _scores.is_cached(model, folder)
    written = list(tmp_path.rglob("*.npz"))
    assert [p.name for p in written] == ["video_000.npz"]
    assert written[0].parent.name == "controlled-n1-seed0"
    assert not (tmp_path / "archive").exists()  # new scores go to the cache only

    def fail(*args, **kwargs):
        raise AssertionError("scored again instead of reading the cache")

    monkeypatch.setattr(_scores, "score_modalities", fail)
    again = _scores.cached_keyframe_scores(model, folder)
    assert set(again) == set(ap.MODALITIES)
    for modality in ap.MODALITIES:
        np.testing.assert_array_equal(again[modality].log_lik, first[modality].log_lik)
        np.testing.assert_array_equal(again[modality].scored, first[modality].scored)

    # archived, the scores are read from the archive even when the cache is gone
    added = _scores.archive(into=tmp_path / "archive")
    assert [p.relative_to(tmp_path / "archive") for p in added] == [
        written[0].relative_to(tmp_path / "cache" / "benchmarks" / "assembly" / "scores")
    ]
    assert _scores.archive(into=tmp_path / "archive") == []  # already there
    for path in written:
        path.unlink()
    archived = _scores.cached_keyframe_scores(model, folder)
    np.testing.assert_array_equal(archived["rgb"].log_lik, first["rgb"].log_lik)


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_claim_is_exclusive_while_its_process_runs(tiny, tmp_path, monkeypatch):
    model, folder = tiny
    monkeypatch.setenv("JAXPOSE_CACHE", str(tmp_path / "cache"))
    with _scores.claim(model, folder) as first, _scores.claim(model, folder) as second:
        claims = list((tmp_path / "cache").rglob("*.claim"))
        assert (first, second) == (True, False)
        assert [c.read_text() for c in claims] == [_scores.process_identity(os.getpid())]
    assert not list((tmp_path / "cache").rglob("*.claim"))  # released
    claims[0].write_text(str(_dead_pid()))  # left by a killed worker: taken over
    with _scores.claim(model, folder) as third:
        assert third and claims[0].read_text() == _scores.process_identity(os.getpid())
    # left by a killed worker whose pid now belongs to another process (here: this one, with
    # another start time): taken over too
    pid, boot, start = _scores.process_identity(os.getpid()).split()
    claims[0].write_text(f"{pid} {boot} {int(start) + 1}")
    with _scores.claim(model, folder) as fourth:
        assert fourth


def test_process_identity_names_a_running_process_by_boot_and_start_time():
    identity = _scores.process_identity(os.getpid())
    assert identity == _scores.process_identity(os.getpid())  # stable while the process runs
    assert identity.split()[0] == str(os.getpid())
    assert _scores.process_identity(_dead_pid()) is None
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        other = _scores.process_identity(child.pid)
        assert other is not None and other != identity
        if len(identity.split()) == 3:  # procfs: the same boot, a start time of its own
            assert other.split()[1] == identity.split()[1]
            assert int(other.split()[2]) >= int(identity.split()[2])
    finally:
        child.kill()
        child.wait()


def test_fill_scores_skips_videos_claimed_by_a_running_worker(tiny, tmp_path, monkeypatch):
    model, folder = tiny
    monkeypatch.setenv("JAXPOSE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(_scores, "ARCHIVE", tmp_path / "archive")
    # the two models of the benchmark, here both the tiny one; one controlled video only
    setup = parsing._Setup([folder], [], [], ap.QUICK_SETTINGS, jax.random.key(0), model, model)
    monkeypatch.setattr(parsing, "_setup", lambda quick, parallax: setup)
    claim = _scores._cache() / _scores._entry(model, folder).with_suffix(".claim")
    claim.parent.mkdir(parents=True)
    claim.write_text(_scores.process_identity(os.getppid()))  # another worker, still running
    assert parsing.fill_scores() == 0
    assert not _scores.is_cached(model, folder) and claim.exists()
    claim.write_text(str(_dead_pid()))
    assert parsing.fill_scores() == 1
    assert _scores.is_cached(model, folder) and not claim.exists()
    assert parsing.fill_scores() == 0  # already cached: nothing scored again
    with pytest.raises(ValueError, match="parallax"):
        parsing.fill_scores(parallax="yes")


def test_archiving_drops_the_entries_of_other_code(tmp_path, monkeypatch):
    monkeypatch.setenv("JAXPOSE_CACHE", str(tmp_path / "cache"))
    stale = tmp_path / "archive" / "000000000000" / "model" / "set" / "video_000.npz"
    stale.parent.mkdir(parents=True)
    stale.write_bytes(b"")
    assert _scores.archive(into=tmp_path / "archive") == []
    assert not stale.exists() and (tmp_path / "archive").exists()


def test_scores_round_trip_through_plain_arrays():
    """Every field comes back equal (poses as float64), with ragged sub-part counts, NaN
    poses of unscored states and an empty state's (0, 3) poses; no array needs pickle."""
    rng = np.random.default_rng(0)
    counts = np.array([[0, 1, 2], [0, 3, 1]])
    poses = [[rng.normal(size=(c, 3)).astype(np.float32) for c in row] for row in counts]
    poses[1][2][:] = np.nan
    rgb = ap.VideoScores(
        frames=np.array([4, 9], np.int32), granularity="keyframes", modality="rgb",
        log_lik=rng.normal(size=(2, 3)), scored=np.array([[True, True, False]] * 2),
        poses=poses, timings={"plane": 0.5, "register": 12.25},
    )  # fmt: skip
    scores = {"rgb": rgb, "combined": rgb._replace(modality="combined", log_lik=2 * rgb.log_lik)}
    arrays = _scores.scores_to_arrays(scores)
    assert all(a.dtype != object for a in arrays.values())
    back = _scores.scores_from_arrays(arrays)
    assert list(back) == ["rgb", "combined"]
    for name, original in scores.items():
        got = back[name]
        assert (got.granularity, got.modality, got.timings) == (
            original.granularity, original.modality, original.timings
        )  # fmt: skip
        for field in ("frames", "log_lik", "scored"):
            np.testing.assert_array_equal(getattr(got, field), getattr(original, field))
            assert getattr(got, field).dtype == getattr(original, field).dtype
        assert [[p.shape for p in row] for row in got.poses] == [
            [p.shape for p in row] for row in original.poses
        ]
        for row, original_row in zip(got.poses, original.poses, strict=True):
            for p, q in zip(row, original_row, strict=True):
                assert p.dtype == np.float64
                np.testing.assert_array_equal(p, q)


def test_another_model_gets_another_entry(tiny):
    model, _ = tiny
    other = ap.AssemblyModel.train([tiny[1].root], jax.random.key(0),
                                   settings=model.settings, classifier=model.classifier,
                                   smoothing="none")  # fmt: skip
    assert _scores.model_fingerprint(model) == _scores.model_fingerprint(model)
    assert _scores.model_fingerprint(other) != _scores.model_fingerprint(model)
    assert len(_scores.code_fingerprint()) == 12


def test_the_code_key_covers_every_module_the_scorer_imports():
    """The static import graph holds every ``jaxpose`` module that importing the parser loads
    (in a fresh interpreter) and leaves out modules the scores cannot depend on."""
    import subprocess
    import sys

    listing = (
        "import sys, jaxpose.methods.assembly_parser\n"
        "for name, m in sorted(sys.modules.items()):\n"
        "    if name.split('.')[0] == 'jaxpose' and getattr(m, '__file__', None):\n"
        "        print(m.__file__)\n"
    )
    loaded = subprocess.run([sys.executable, "-c", listing], capture_output=True, text=True,
                            check=True).stdout.split()  # fmt: skip
    sources = {str(p) for p in _scores.scorer_sources()}
    assert loaded and {str(_scores.Path(f).resolve()) for f in loaded} <= sources
    names = {str(p.relative_to(_scores._SOURCES)) for p in _scores.scorer_sources()}
    assert {"jaxpose/assembly/registration.py", "kernels/bilinear.py"} <= names
    assert not any(n.startswith(("jaxpose/eval/", "jaxpose/body/", "benchmarks/")) for n in names)
    # the fusion of RGB and depth scores is applied to stored scores, not part of them
    assert "jaxpose/methods/assembly_fusion.py" not in names


def test_the_code_key_ignores_docstrings_and_comments_but_not_code():
    source = b'"""Module."""\n\ndef f(x):\n    """Twice x."""\n    return 2 * x  # double\n'
    documented = (b'"""Module, documented."""\n\ndef f(x):\n    """Twice ``x``, in px."""\n'
                  b"    # the factor\n    return 2 * x\n")  # fmt: skip
    changed = b'"""Module."""\n\ndef f(x):\n    """Twice x."""\n    return 3 * x\n'
    undocumented = b"def f(x):\n    return 2 * x\n"
    key = _scores._code_only(source)
    assert _scores._code_only(documented) == key == _scores._code_only(undocumented)
    assert _scores._code_only(changed) != key
