"""The parsing benchmark's score fill on dask (``python -m benchmarks.assembly.parsing --fill``)
of the smoke set (one short controlled video), through a subprocess (tests import only jaxpose,
never benchmarks/)."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from jaxpose.io.block_video import read_block_video
from jaxpose.methods.assembly.store import read_scores

# the fill compiles in its own worker processes: no programs to share with the other assembly
# tests, so the module is its own xdist group and overlaps with them
pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
FILL = [
    sys.executable,
    "-m",
    "benchmarks.assembly.parsing",
    "--fill",
    "--smoke",
    "--no-parallax",
    "--kinds",
    "controlled",
    "--workers",
    "1",
]


def test_a_fill_on_a_local_cluster_writes_each_video_and_a_rerun_scores_none(tmp_path):
    env = {**os.environ, "JAXPOSE_CACHE": str(tmp_path)}
    first = subprocess.run(FILL, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1500)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "fill: 1 videos scored" in first.stdout and "fill scores" in first.stderr
    scores = tmp_path / "benchmarks" / "assembly" / "scores"
    entries = sorted(scores.rglob("*.npz"))
    assert [p.name for p in entries] == ["video_000.npz"]
    version, environment, model, set_name = entries[0].relative_to(scores).parts[:4]
    assert version == "scorer-v1" and set_name == "controlled-n1-seed0-quick"
    assert re.fullmatch(r"jax-[\w.]+_jaxlib-[\w.]+_cpu", environment)
    assert re.fullmatch(r"[0-9a-f]{16}", model)
    assert not list(tmp_path.rglob("*.tmp"))
    for path in entries:  # every modality at every keyframe of its video
        video = read_block_video(tmp_path / "benchmarks" / "assembly" / set_name / path.stem)
        stored = read_scores(path)
        assert set(stored) == {"rgb", "depth", "combined"}
        assert stored["rgb"].frames.tolist() == list(video.keyframes)

    written = {p: p.stat().st_mtime_ns for p in entries}
    again = subprocess.run(FILL, cwd=ROOT, env=env, capture_output=True, text=True, timeout=1500)
    assert again.returncode == 0, again.stderr[-3000:]
    assert "fill: 0 videos scored" in again.stdout
    assert {p: p.stat().st_mtime_ns for p in scores.rglob("*.npz")} == written
