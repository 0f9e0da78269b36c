"""The parsing benchmark's per-video score cache (benchmarks/assembly/_scores.py)."""

import jax
import numpy as np
import pytest

from benchmarks.assembly import _scores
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
    monkeypatch.setenv("JAXPOSE_CACHE", str(tmp_path))
    first = _scores.cached_keyframe_scores(model, folder)
    written = list(tmp_path.rglob("*.pkl"))
    assert [p.name for p in written] == ["video_000.pkl"]
    assert written[0].parent.name == "controlled-n1-seed0"

    def fail(*args, **kwargs):
        raise AssertionError("scored again instead of reading the cache")

    monkeypatch.setattr(_scores, "score_modalities", fail)
    again = _scores.cached_keyframe_scores(model, folder)
    assert set(again) == set(ap.MODALITIES)
    for modality in ap.MODALITIES:
        np.testing.assert_array_equal(again[modality].log_lik, first[modality].log_lik)
        np.testing.assert_array_equal(again[modality].scored, first[modality].scored)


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


def test_the_code_key_ignores_docstrings_and_comments_but_not_code():
    source = b'"""Module."""\n\ndef f(x):\n    """Twice x."""\n    return 2 * x  # double\n'
    documented = (b'"""Module, documented."""\n\ndef f(x):\n    """Twice ``x``, in px."""\n'
                  b"    # the factor\n    return 2 * x\n")  # fmt: skip
    changed = b'"""Module."""\n\ndef f(x):\n    """Twice x."""\n    return 3 * x\n'
    undocumented = b"def f(x):\n    return 2 * x\n"
    key = _scores._code_only(source)
    assert _scores._code_only(documented) == key == _scores._code_only(undocumented)
    assert _scores._code_only(changed) != key
