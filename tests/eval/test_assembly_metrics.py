"""Tests of jaxpose.eval.assembly_metrics (paper 003 sec. 6.1).

References: hand-computed scores of small videos, and an independent brute-force scorer over
Python sets (blocks, unordered pairs, canonical keys) applied to random videos whose states are
built with ``connect`` along the target models' building orders, with wrong placements mixed in.
"""

import math

import numpy as np
import pytest

from jaxpose.assembly.actions import connect, engaging_labels
from jaxpose.assembly.blocks import LIBRARY
from jaxpose.assembly.lattice import EdgeLabel
from jaxpose.assembly.state import EMPTY, AssemblyState
from jaxpose.assembly.state_space import TARGET_MODELS, build_actions
from jaxpose.eval.assembly_metrics import (
    LEVELS,
    METRICS,
    frame_counts,
    macro_average,
    video_metrics,
)

R2, G2, B2, Y2, R4, G4, B4, Y4 = range(8)
ON_TOP = EdgeLabel(0, 0)  # straight on top, unturned
NAN = math.nan

RG = connect(EMPTY, R2, G2, ON_TOP)  # green 2x2 on red 2x2
RGB = connect(RG, G2, B2, ON_TOP)  # ... and blue on green
BY = connect(EMPTY, B2, Y2, ON_TOP)
PILLARS = connect(RG, B2, Y2, ON_TOP)  # two separate sub-parts {R2, G2}, {B2, Y2}


def assert_metrics(got, want):
    """Equal dicts of floats, NaN == NaN."""
    assert list(got) == list(want)
    for key in want:
        if math.isnan(want[key]):
            assert math.isnan(got[key]), key
        else:
            assert got[key] == pytest.approx(want[key], abs=1e-12), key


def metrics(state, edge, block):
    """A METRICS dict from three (acc, prec, rec) triples."""
    out = {}
    for level, triple in zip(("state", "edge", "block"), (state, edge, block), strict=True):
        out.update({f"{level}_{m}": v for m, v in zip(("acc", "prec", "rec"), triple, strict=True)})
    return out


# ----------------------------------------------------------------------------- hand-computed


def test_keys_and_levels():
    assert LEVELS == ("state", "edge", "block")
    assert set(video_metrics([RG], [RG])) == set(METRICS) and len(METRICS) == 9


def test_partial_tower_by_hand():
    # frames: empty (right), RG (right), RG where the truth is RGB (one block, one edge missed)
    got = video_metrics([EMPTY, RG, RG], [EMPTY, RG, RGB])
    # state: TN, TP, FP+FN -> acc 2/3, prec 1/2, rec 1/2
    # edges: TP 0+1+1, FP 0, FN 0+0+1 -> acc 2/3, prec 1, rec 2/3
    # blocks: TP 0+2+2, FP 0, FN 0+0+1 -> acc 4/5, prec 1, rec 4/5
    assert_metrics(got, metrics((2 / 3, 1 / 2, 1 / 2), (2 / 3, 1, 2 / 3), (4 / 5, 1, 4 / 5)))
    counts = frame_counts([EMPTY, RG, RG], [EMPTY, RG, RGB])
    np.testing.assert_array_equal(counts["state"].tp, [0, 1, 0])
    np.testing.assert_array_equal(counts["state"].fp, [0, 0, 1])
    np.testing.assert_array_equal(counts["state"].fn, [0, 0, 1])
    np.testing.assert_array_equal(counts["state"].tn, [1, 0, 0])
    np.testing.assert_array_equal(counts["block"].tn, [8, 6, 5])  # 8 library blocks
    np.testing.assert_array_equal(counts["edge"].tn, [28, 27, 26])  # 28 pairs of them


def test_wrong_colour_by_hand():
    # blue on red predicted, green on red true: blocks {R2, B2} vs {R2, G2}, pairs disjoint
    got = video_metrics([connect(EMPTY, R2, B2, ON_TOP)], [RG])
    assert_metrics(got, metrics((0, 0, 0), (0, 0, 0), (1 / 3, 1 / 2, 1 / 2)))


def test_missing_sub_part_by_hand():
    # truth has two pillars, prediction only the first: 2 of 4 blocks, 1 of 2 edges
    got = video_metrics([RG, RG], [PILLARS, RG])
    assert_metrics(got, metrics((1 / 2, 1 / 2, 1 / 2), (2 / 3, 1, 2 / 3), (4 / 6, 1, 4 / 6)))


def test_label_counts_only_at_the_state_level():
    shifted = connect(EMPTY, R2, G2, EdgeLabel(1, 0))  # green one stud off
    turned = connect(EMPTY, R4, G4, EdgeLabel(0, 0, 1))  # 2x4 crosswise vs straight
    straight = connect(EMPTY, R4, G4, ON_TOP)
    for pred, true in ((shifted, RG), (turned, straight)):
        assert pred != true
        got = video_metrics([pred], [true])
        assert_metrics(got, metrics((0, 0, 0), (1, 1, 1), (1, 1, 1)))


def test_edge_direction_is_ignored_at_the_edge_level():
    flipped = connect(EMPTY, G2, R2, ON_TOP)  # red on green: same pair, other direction
    assert flipped.edges[0][:2] == (G2, R2) and RG.edges[0][:2] == (R2, G2)
    got = video_metrics([flipped, RGB], [RG, RGB])
    assert_metrics(got, metrics((1 / 2, 1 / 2, 1 / 2), (1, 1, 1), (1, 1, 1)))


# ----------------------------------------------------------------------------- empty states


def test_empty_prediction():
    got = video_metrics([EMPTY, EMPTY, EMPTY], [EMPTY, RG, RGB])
    # nothing predicted: precision undefined at every level; all true blocks / edges missed
    assert_metrics(got, metrics((1 / 3, NAN, 0), (0, NAN, 0), (0, NAN, 0)))


def test_empty_truth():
    got = video_metrics([EMPTY, RG], [EMPTY, EMPTY])
    assert_metrics(got, metrics((1 / 2, 0, NAN), (0, 0, NAN), (0, 0, NAN)))


def test_both_empty():
    got = video_metrics([EMPTY, EMPTY], [EMPTY, EMPTY])
    assert_metrics(got, metrics((1, NAN, NAN), (NAN, NAN, NAN), (NAN, NAN, NAN)))


def test_empty_frames_add_nothing_at_the_set_levels():
    base = video_metrics([RG, RG], [RG, RGB])
    padded = video_metrics([EMPTY, RG, EMPTY, RG], [EMPTY, RG, EMPTY, RGB])
    for key in METRICS:
        if not key.startswith("state"):
            assert padded[key] == pytest.approx(base[key])
    assert padded["state_acc"] == pytest.approx(3 / 4) and base["state_acc"] == 1 / 2


# ----------------------------------------------------------------------------- invariances


def _prefix_states(target, order):
    """The states after each action of building ``target`` in ``order``, from the empty one."""
    state, states = AssemblyState(target.library), []
    for a, b, label in build_actions(target, order):
        state = connect(state, a, b, label)
        states.append(state)
    return states


@pytest.mark.parametrize("model", TARGET_MODELS, ids=lambda m: m.name)
def test_build_order_invariance(model):
    target = model.state
    rng = np.random.default_rng(len(target.blocks))
    orders = [list(target.blocks)[::-1], list(rng.permutation(target.blocks))]
    finals = [_prefix_states(target, order)[-1] for order in orders]
    assert all(final == target for final in finals)
    assert_metrics(video_metrics(finals, [target, target]), metrics(*[(1, 1, 1)] * 3))


def test_partial_state_built_top_down_scores_as_bottom_up():
    # green-blue first, then red pushed underneath green: the same three-block tower as RGB
    top_down = connect(connect(EMPTY, G2, B2, ON_TOP), G2, R2, EdgeLabel(0, 0, 0, -1))
    assert top_down.edges == RGB.edges
    assert_metrics(video_metrics([top_down, RG], [RGB, RG]), metrics(*[(1, 1, 1)] * 3))


def test_frame_order_invariance():
    pred = [EMPTY, RG, RG, PILLARS, BY, RGB]
    true = [EMPTY, RG, RGB, PILLARS, EMPTY, RGB]
    perm = np.random.default_rng(0).permutation(len(pred))
    assert_metrics(
        video_metrics([pred[i] for i in perm], [true[i] for i in perm]),
        video_metrics(pred, true),
    )


# ----------------------------------------------------------------------------- brute force


def _reference(pred_states, true_states):
    """An independent scorer over Python sets, written from the sec. 6.1 definitions."""

    def blocks(s):
        return {b for part in s.canonical_key() for b, *_ in part}

    def pairs(s):
        return {frozenset((a, b)) for a, b, _ in s.edges}

    def ratio(num, den):
        return num / den if den else NAN

    out = {}
    n = len(true_states)
    correct = [
        p.canonical_key() == t.canonical_key()
        for p, t in zip(pred_states, true_states, strict=True)
    ]
    right_nonempty = sum(c and len(p.edges) > 0 for c, p in zip(correct, pred_states, strict=True))
    out["state_acc"] = sum(correct) / n
    out["state_prec"] = ratio(right_nonempty, sum(len(p.edges) > 0 for p in pred_states))
    out["state_rec"] = ratio(right_nonempty, sum(len(t.edges) > 0 for t in true_states))
    for level, items in (("edge", pairs), ("block", blocks)):
        inter = union = n_pred = n_true = 0
        for p, t in zip(pred_states, true_states, strict=True):
            ps, ts = items(p), items(t)
            inter += len(ps & ts)
            union += len(ps | ts)
            n_pred += len(ps)
            n_true += len(ts)
        out[f"{level}_acc"] = ratio(inter, union)
        out[f"{level}_prec"] = ratio(inter, n_pred)
        out[f"{level}_rec"] = ratio(inter, n_true)
    return {key: out[key] for key in METRICS}


def _state_pool(rng):
    """Realistic states: prefixes of every target built in random orders, plus wrong copies
    (one extra block put on top of the finished model at a random engaging placement)."""
    pool = [EMPTY]
    videos = []
    for model in TARGET_MODELS:
        target = model.state
        states = _prefix_states(target, list(rng.permutation(target.blocks)))
        videos.append([EMPTY, *states])
        pool += states
        loose = [b for b in range(len(LIBRARY)) if b not in target.blocks]
        for _ in range(3):
            if not loose:
                break
            extra = int(rng.choice(loose))
            a = int(rng.choice(target.blocks))
            labels = engaging_labels(LIBRARY[a], LIBRARY[extra])
            try:
                pool.append(connect(target, a, extra, labels[rng.integers(len(labels))]))
            except ValueError:  # a collision with another block of the model
                pass
    return pool, videos


def test_matches_brute_force_reference():
    rng = np.random.default_rng(7)
    pool, videos = _state_pool(rng)
    assert len(set(pool)) > 25
    scored = []
    for trial in range(40):
        true = videos[trial % len(videos)]
        keep = rng.random(len(true)) < 0.5
        pred = [t if k else pool[rng.integers(len(pool))] for t, k in zip(true, keep, strict=True)]
        got = video_metrics(pred, true)
        assert_metrics(got, _reference(pred, true))
        counts = frame_counts(pred, true)
        for level, universe in (("block", 8), ("edge", 28)):
            c = counts[level]
            np.testing.assert_array_equal(c.tp + c.fp + c.fn + c.tn, universe)
        scored.append(got)
    # the random videos exercise every metric with scores strictly between 0 and 1
    for key in METRICS:
        assert any(0 < s[key] < 1 for s in scored), key


# ----------------------------------------------------------------------------- macro average


def test_macro_average_matches_manual_mean():
    per_video = [
        video_metrics([EMPTY, RG, RG], [EMPTY, RG, RGB]),
        video_metrics([EMPTY, EMPTY], [EMPTY, RG]),  # precisions undefined
        video_metrics([RG, PILLARS], [PILLARS, PILLARS]),
    ]
    got = macro_average(per_video)
    assert list(got) == list(METRICS)
    for key in METRICS:
        defined = [v[key] for v in per_video if not math.isnan(v[key])]
        assert got[key] == pytest.approx(sum(defined) / len(defined)), key
    # the precisions average over the two videos that have predictions
    assert got["state_prec"] == pytest.approx((1 / 2 + 1 / 2) / 2)
    assert got["block_prec"] == pytest.approx((1 + 1) / 2)
    assert got["state_acc"] == pytest.approx((2 / 3 + 1 / 2 + 1 / 2) / 3)


def test_macro_average_of_undefined_is_nan():
    got = macro_average([{"a": NAN, "b": 0.25}, {"a": NAN, "b": 0.75}])
    assert math.isnan(got["a"]) and got["b"] == pytest.approx(0.5)


# ----------------------------------------------------------------------------- bad input


def test_bad_states():
    with pytest.raises(ValueError, match="pred_states: expected one state per frame"):
        video_metrics([RG], [RG, RG])
    with pytest.raises(ValueError, match="true_states: expected at least one state"):
        video_metrics([], [])
    with pytest.raises(ValueError, match=r"pred_states\[1\]: expected an AssemblyState"):
        video_metrics([RG, "RG"], [RG, RG])
    with pytest.raises(ValueError, match="true_states: expected a sequence"):
        frame_counts([RG], "RG")
    small = AssemblyState(LIBRARY[:4])
    with pytest.raises(ValueError, match=r"pred_states\[0\]: expected a state over the block"):
        video_metrics([small], [EMPTY])


def test_bad_per_video():
    with pytest.raises(ValueError, match="per_video: expected at least one video"):
        macro_average([])
    with pytest.raises(ValueError, match="per_video: expected a sequence"):
        macro_average({"a": 1.0})
    with pytest.raises(ValueError, match=r"per_video\[1\]: expected the keys"):
        macro_average([{"a": 1.0}, {"b": 1.0}])
    with pytest.raises(ValueError, match=r"per_video\[0\]\['a'\]: expected a real number"):
        macro_average([{"a": math.inf}])
    with pytest.raises(ValueError, match=r"per_video\[0\]\['a'\]: expected a real number"):
        macro_average([{"a": "0.5"}])
    with pytest.raises(ValueError, match=r"per_video\[1\]: expected a mapping"):
        macro_average([{"a": 1.0}, 0.5])


# ----------------------------------------------------------------------------- annotated states


@pytest.mark.slow
def test_annotated_states_are_the_written_videos_states(tmp_path):
    from jaxpose.eval.assembly_metrics import annotated_states
    from jaxpose.io.block_video import read_block_video
    from jaxpose.synth import block_scripts as scripts
    from jaxpose.synth import blocks

    config = scripts.VideoConfig(hold_frames=(4, 4), reach_frames=1)
    video = blocks.build_video("pyramid", "controlled", 2, config=config)
    folder = read_block_video(blocks.save_video(video, tmp_path / "v"))
    frames = [*video.keyframes.tolist(), 0]
    # reference: the in-memory video the folder was written from
    assert annotated_states(folder, frames) == [video.states[video.frame_states[f]] for f in frames]
    with pytest.raises(ValueError, match="frames: frame"):
        annotated_states(folder, [len(video.frame_states)])
    with pytest.raises(FileNotFoundError):
        annotated_states(read_block_video(_unannotated(tmp_path)), [0])


def _unannotated(tmp_path):
    from jaxpose.io.block_video import write_block_video

    rgb = np.zeros((1, 240, 320, 3), np.uint8)
    return write_block_video(tmp_path / "bare", rgb=rgb, depth_mm=np.full((1, 240, 320), 500.0))
