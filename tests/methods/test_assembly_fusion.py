"""Weighted RGB-D fusion of the parser's scores (jaxpose.methods.assembly.fusion)."""

import math

import numpy as np
import pytest

from jaxpose.methods.assembly import DEPTH_WEIGHTS, VideoScores, combine, select_depth_weight


def _scores(seed: int, shape=(5, 7)) -> dict[str, VideoScores]:
    """RGB and depth scores of the same frames and states, some pairs unregistered."""
    rng = np.random.default_rng(seed)
    scored = rng.random(shape) < 0.6
    scored[:, 0] = True
    out = {}
    for modality, scale in (("rgb", 3e3), ("depth", 8e3)):
        log_lik = np.where(scored, -scale * rng.random(shape), -np.inf)
        poses = [[np.full((1, 3), float(t * 10 + s)) for s in range(shape[1])]
                 for t in range(shape[0])]  # fmt: skip
        timings = {"plane": 0.5, "register": 2.0 if modality == "rgb" else 3.25}
        out[modality] = VideoScores(np.arange(shape[0]) * 4, "keyframes", modality, log_lik,
                                    scored, poses, timings)  # fmt: skip
    return out


def test_combine_is_the_weighted_sum_on_registered_pairs():
    scores = _scores(0)
    rgb, depth = scores["rgb"], scores["depth"]
    for w in (*DEPTH_WEIGHTS, 2.5):
        fused = combine(scores, w)
        expected = np.full(rgb.log_lik.shape, -np.inf)
        for t, s in zip(*np.nonzero(rgb.scored), strict=True):
            expected[t, s] = rgb.log_lik[t, s] + w * depth.log_lik[t, s]
        np.testing.assert_array_equal(fused.log_lik, expected)
        assert not np.isnan(fused.log_lik).any()
        assert fused.modality == "combined" and fused.poses is rgb.poses
        np.testing.assert_array_equal(fused.scored, rgb.scored)
        assert fused.timings == {"plane": 0.5, "register": 5.25}
    # the paper's sum, bit for bit, and RGB alone
    np.testing.assert_array_equal(combine(scores, 1.0).log_lik, rgb.log_lik + depth.log_lik)
    np.testing.assert_array_equal(combine(scores, 0.0).log_lik, rgb.log_lik)


def test_combine_rejects_bad_input():
    scores = _scores(1)
    with pytest.raises(ValueError, match=r"scores\['depth'\]"):
        combine({"rgb": scores["rgb"]}, 1.0)
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError, match="depth_weight"):
            combine(scores, bad)
    other = _scores(2, shape=(5, 6))
    with pytest.raises(ValueError, match="same frames and states"):
        combine({"rgb": scores["rgb"], "depth": other["depth"]}, 1.0)
    shifted = scores["depth"]._replace(frames=scores["depth"].frames + 1)
    with pytest.raises(ValueError, match="same frames and states"):
        combine({"rgb": scores["rgb"], "depth": shifted}, 1.0)


def test_select_depth_weight_ranks_state_accuracy_then_precisions_then_weight():
    def figures(state, edge, block):
        return {"state_acc": state, "edge_prec": edge, "block_prec": block, "edge_acc": 0.0}

    assert select_depth_weight({0.0: figures(0.7, 0.9, 0.9), 0.1: figures(0.8, 0.5, 0.5),
                                1.0: figures(0.6, 1.0, 1.0)}) == 0.1  # fmt: skip
    # equal state accuracy: the edge precision, then the block precision decide
    assert select_depth_weight({0.0: figures(0.8, 0.9, 0.9), 0.3: figures(0.8, 0.95, 0.1)}) == 0.3
    assert select_depth_weight({0.0: figures(0.8, 0.9, 0.95), 0.3: figures(0.8, 0.9, 0.9)}) == 0.0
    # all equal: the largest weight, the closest to the paper's sum
    same = {w: figures(0.8, 0.9, 0.9) for w in DEPTH_WEIGHTS}
    assert select_depth_weight(same) == 1.0
    # NaN ranks below every number
    unset = {0.0: figures(0.8, 0.0, 0.0), 1.0: figures(0.8, math.nan, 1.0)}
    assert select_depth_weight(unset) == 0.0
    with pytest.raises(ValueError, match="metrics_by_weight"):
        select_depth_weight({})
    with pytest.raises(ValueError, match="missing"):
        select_depth_weight({0.1: {"state_acc": 1.0}})
