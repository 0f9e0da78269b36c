"""The ``requires_data`` mark (tests/conftest.py): skip with one reason, or fail under CI's flag."""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[2]
REASON = "no data root: run `jaxpose data fetch` or set JAXPOSE_DATA"
# one test that reads the real data and one that does not
TESTS = ["tests/body/test_bvh.py::test_real_headers", "tests/body/test_bvh.py::test_tiny_structure"]


def _pytest(**env):
    environ = {k: v for k, v in os.environ.items() if k != "JAXPOSE_REQUIRE_DATA"}
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:xdist", *TESTS],
        cwd=REPO_ROOT, env={**environ, **env}, capture_output=True, text=True, timeout=600,
    )  # fmt: skip


@pytest.mark.slow
def test_without_a_data_root_data_tests_are_skipped_with_the_reason():
    run = _pytest(JAXPOSE_DATA="/nonexistent")
    assert run.returncode == 0, run.stdout + run.stderr
    skipped = rf"SKIPPED \[1\] tests/body/test_bvh.py:\d+: {re.escape(REASON)}\n"
    assert re.search(skipped, run.stdout)
    assert "1 passed, 1 skipped" in run.stdout


@pytest.mark.slow
def test_under_jaxpose_require_data_a_missing_root_is_an_error():
    run = _pytest(JAXPOSE_DATA="/nonexistent", JAXPOSE_REQUIRE_DATA="1")
    assert run.returncode == 1, run.stdout + run.stderr
    assert "1 passed, 1 error" in run.stdout and "skipped" not in run.stdout
    assert "JAXPOSE_REQUIRE_DATA=1 but jaxpose data root not found" in run.stdout
