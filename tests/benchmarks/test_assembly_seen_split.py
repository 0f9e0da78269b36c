"""The parsing benchmark's split of keyframes by seen / unseen true state (``seen_split``),
run in a subprocess (tests import only jaxpose, never benchmarks/).

Reference: a small two-video case counted by hand (blocks, unordered pairs, exact states).
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

_CASES = """
import json
from benchmarks.assembly.parsing import seen_split
from jaxpose.assembly import EMPTY, EdgeLabel, connect

R2, G2, B2, Y2 = range(4)
ON_TOP = EdgeLabel(0, 0)
RG = connect(EMPTY, R2, G2, ON_TOP)  # one pair {R2, G2}
RGB = connect(RG, G2, B2, ON_TOP)  # pairs {R2, G2}, {G2, B2}
BY = connect(EMPTY, B2, Y2, ON_TOP)  # one pair {B2, Y2}
PILLARS = connect(RG, B2, Y2, ON_TOP)  # pairs {R2, G2}, {B2, Y2}
two = seen_split([[EMPTY, RG, RG], [PILLARS, EMPTY]], [[EMPTY, RG, RGB], [BY, EMPTY]],
                 [[EMPTY, RG], [EMPTY, PILLARS]])
one = seen_split([[EMPTY]], [[EMPTY]], [[EMPTY]])
try:
    seen_split([[EMPTY]], [[EMPTY], [EMPTY]], [[EMPTY]])
    misaligned = None
except ValueError as error:
    misaligned = str(error)
print(json.dumps({"two": two, "one": one, "misaligned": misaligned}))
"""


@pytest.fixture(scope="module")
def split():
    done = subprocess.run(
        [sys.executable, "-c", _CASES], cwd=ROOT, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


def test_keyframes_are_pooled_by_whether_their_truth_is_in_the_space(split):
    got = split["two"]
    # seen: EMPTY/EMPTY, RG/RG, EMPTY/EMPTY: all right; one predicted pair, right
    assert got["seen"] == {"keyframes": 3, "state_acc": 100.0, "edge_prec": 100.0}
    # unseen: RGB decoded as RG (pair right, one missed: no false pair), BY decoded as
    # PILLARS ({B2, Y2} right, {R2, G2} false): 2 TP, 1 FP, no exact state
    assert got["unseen"]["keyframes"] == 2
    assert got["unseen"]["state_acc"] == 0.0
    assert got["unseen"]["edge_prec"] == pytest.approx(200.0 / 3.0)


def test_a_group_without_keyframes_or_predicted_pairs_has_no_ratio(split):
    assert split["one"]["seen"] == {"keyframes": 1, "state_acc": 100.0, "edge_prec": None}
    assert split["one"]["unseen"] == {"keyframes": 0, "state_acc": None, "edge_prec": None}


def test_videos_must_align(split):
    assert split["misaligned"] is not None
