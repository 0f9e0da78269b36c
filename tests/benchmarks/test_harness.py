"""The benchmark harness: suite discovery and atomic JSON output."""

import json
import time

import pytest

from benchmarks import _timing
from benchmarks.__main__ import available_suites, main, write_json_atomic


def test_core_suite_is_discovered():
    assert "core" in available_suites()


def test_unknown_suite_exits_2(capsys):
    assert main(["no-such-suite"]) == 2
    assert "unknown suite" in capsys.readouterr().err


def test_write_json_atomic_leaves_no_partial_file(tmp_path):
    target = tmp_path / "out" / "result.json"
    write_json_atomic(target, {"a": 1})
    assert json.loads(target.read_text()) == {"a": 1}
    with pytest.raises(TypeError):
        write_json_atomic(target, {"bad": object()})
    assert json.loads(target.read_text()) == {"a": 1}  # old content survives a failed write
    assert [p.name for p in target.parent.iterdir()] == ["result.json"]


def test_best_time_and_ratio():
    calls = []
    seconds = _timing.best_time(lambda: calls.append(1), repeats=3)
    assert len(calls) == 4 and seconds >= 0  # one warm-up, three timed
    calls.clear()
    nap = _timing.best_time(lambda: (calls.append(1), time.sleep(0.01)), 2, False, min_total_s=0.1)
    assert len(calls) >= 10 and 0.01 <= nap < 0.1  # repeated until 0.1 s of calls
    assert _timing.ratio(2.0, 0.5) == 4.0
