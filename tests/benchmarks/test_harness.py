"""The benchmark harness (benchmarks/__main__.py, benchmarks/_timing.py), through subprocesses:
the tests import only jaxpose, never benchmarks/."""

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _python(*args, code=None):
    command = [sys.executable, *(("-c", code) if code else ()), *args]
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)


def test_the_suites_are_listed():
    done = _python("-m", "benchmarks", "--list")
    assert done.returncode == 0, done.stderr
    names = [line.split()[0] for line in done.stdout.splitlines() if line.strip()]
    assert {"core", "assembly"} <= set(names)


def test_an_unknown_suite_exits_2():
    done = _python("-m", "benchmarks", "no-such-suite")
    assert done.returncode == 2 and "unknown suite" in done.stderr


_JSON_AND_TIMING = """
import json, sys, time
from pathlib import Path
from benchmarks import _timing
from benchmarks.__main__ import write_json_atomic
target = Path(sys.argv[1]) / "out" / "result.json"
write_json_atomic(target, {"a": 1})
try:
    write_json_atomic(target, {"bad": object()})
    failed = False
except TypeError:
    failed = True
calls = []
seconds = _timing.best_time(lambda: calls.append(1), repeats=3)
counted = len(calls)
calls.clear()
clock = [0.0]  # a fake clock: each call takes exactly 1/64 s
time.perf_counter = lambda: clock[0]
step = lambda: (calls.append(1), clock.__setitem__(0, clock[0] + 1 / 64))
nap = _timing.best_time(step, 2, False, min_total_s=0.125)
print(json.dumps({"failed": failed, "files": sorted(p.name for p in target.parent.iterdir()),
                  "content": json.loads(target.read_text()), "counted": counted,
                  "seconds": seconds, "naps": len(calls), "nap": nap,
                  "ratio": _timing.ratio(2.0, 0.5)}))
"""


def test_json_output_is_atomic_and_timing_takes_the_best_call(tmp_path):
    done = _python(str(tmp_path), code=_JSON_AND_TIMING)
    assert done.returncode == 0, done.stderr
    got = json.loads(done.stdout.splitlines()[-1])
    # the old content survives a failed write, and no temporary file is left
    assert got["failed"] and got["files"] == ["result.json"] and got["content"] == {"a": 1}
    assert got["counted"] == 4 and got["seconds"] >= 0  # one warm-up, three timed
    assert got["naps"] == 8 and got["nap"] == 1 / 64  # repeated until 0.125 s of calls
    assert got["ratio"] == 4.0
