"""Accuracy, precision and recall of assembly parsing at three levels (paper 003 sec. 6.1).

Paper 003 scores a decoded state sequence against the annotated one "at three levels of
granularity". At the *block* level it asks "whether the system has correctly estimated which
blocks have been incorporated into the model, i.e. correctly detected vertex membership in each
connected component"; the *edge* level "measures whether the system has correctly estimated
which pairs of blocks are joined in the model, i.e. correctly identified each edge present"; the
*state* level measures "if the system has correctly estimated every block, edge, and edge label
(corresponding to relative block poses)". Tables 1-2 give accuracy, precision and recall per
level as "macro-averages" over the test videos. The paper writes no formulas; those below are
the reading its tables support, with the reason for each choice where the text is silent.

**Which frames.** The paper decodes and scores one keyframe per annotated state (sec. 5.1.1;
sec. 7: "The results in this paper rely on one manually identified keyframe per state"), so a
video's score is over its keyframes. The functions here score whatever aligned frames the
caller passes: the keyframes for the paper's protocol, or every frame (the true state of each
frame from the action times) for a denser score.

**Block and edge levels: sets.** At frame t let P_t and T_t be the predicted and the true set:
the blocks of the model (``AssemblyState.blocks``, the blocks in some sub-part; loose blocks are
in the pile, not in the model) or the joined pairs (``AssemblyState.edges`` as unordered pairs
{a, b}). A state's edges are derived from its layout (every engaged pair, directed lower to
upper), so neither the direction nor the label counts at this level: a prediction with a on b
where the truth has b on a gets the edge right and the state wrong. Per frame::

    TP_t = |P_t & T_t|,   FP_t = |P_t - T_t|,   FN_t = |T_t - P_t|,
    TN_t = |U - (P_t | T_t)|   (U: every block of the library, or every unordered pair of them),

and per video, with sums over its frames::

    prec = sum TP / (sum TP + sum FP)          (the predicted blocks / pairs that are right)
    rec  = sum TP / (sum TP + sum FN)          (the true blocks / pairs that are found)
    acc  = sum TP / (sum TP + sum FP + sum FN) (intersection over union; TN not counted)

*Why accuracy ignores TN.* The paper does not say over which universe of blocks or pairs
accuracy runs. Counting TN over the library (8 blocks, 28 pairs) would reward the many blocks
and pairs that are trivially absent, and would usually put accuracy above precision and recall;
in every block and edge row of Tables 1-2 accuracy is *below* both (controlled rgb edges: 97.11
vs 99.54 / 97.48; child rgb blocks: 71.44 vs 93.20 / 73.47), as intersection over union always
is (it is at most min(prec, rec)). :func:`frame_counts` still reports TN. A frame where both
sets are empty adds nothing at these levels.

**State level: exact equality, with the empty state as the negative class.** A frame is right
when the predicted state is the true one, every block, edge and edge label included: equal
``AssemblyState.canonical_key`` (the same sub-parts with the same layouts, built in any order).
With e_t = [pred_t == true_t] and "non-empty" meaning not the empty state::

    TP_t = e_t and pred_t non-empty   (then true_t is non-empty too)
    FP_t = not e_t and pred_t non-empty
    FN_t = not e_t and true_t non-empty
    TN_t = e_t and both empty

    acc  = sum (TP + TN) / number of frames    (the frames whose state is exactly right)
    prec = sum TP / (sum TP + sum FP)          (the non-empty predictions that are right)
    rec  = sum TP / (sum TP + sum FN)          (the non-empty true states that are found)

A wrong frame with both states non-empty is an FP and an FN, so acc is *not* (TP + TN) / (TP +
FP + FN + TN). Treating every state as a class of its own and micro-averaging would make the
three numbers equal; this reading lets them differ as the tables do: in Table 1 acc 92.53 lies
above prec = rec = 91.14 (a correctly decoded empty state counts for accuracy only), in Table 2
rec 56.14 lies below prec 62.84 (non-empty states decoded as empty under occlusion are misses,
not false alarms).

**Macro average.** Each metric is computed per video from that video's pooled counts
(:func:`video_metrics`) and then averaged over the videos with equal weights
(:func:`macro_average`).

**0/0.** A ratio whose denominator is zero is undefined and returned as NaN: the precision of a
video whose predictions are all empty (at the block or edge level: never contain a block, or a
pair), the recall of a video whose truth is all empty, the block or edge accuracy of a video in
which both are empty throughout. :func:`macro_average` averages each metric over the videos
where it is defined (NaN only where it is defined for none). An all-empty prediction so makes no
precision error (it predicts nothing) and pays in recall and accuracy; its precision is neither
rewarded with 1 nor punished with 0.

All values are fractions in [0, 1] (the paper's tables are in percent).

Public API:
    LEVELS, METRICS, Counts, annotated_states, frame_counts, video_metrics, macro_average.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
from jaxtyping import Bool, Int

from jaxpose.assembly.blocks import BlockType
from jaxpose.assembly.state import AssemblyState

__all__ = [
    "LEVELS",
    "METRICS",
    "Counts",
    "frame_counts",
    "video_metrics",
    "macro_average",
    "annotated_states",
]

#: The three levels of granularity of sec. 6.1, finest first.
LEVELS: tuple[str, ...] = ("state", "edge", "block")

#: The keys of :func:`video_metrics`: ``"{level}_{acc|prec|rec}"`` for every level.
METRICS: tuple[str, ...] = tuple(f"{lv}_{m}" for lv in LEVELS for m in ("acc", "prec", "rec"))


class Counts(NamedTuple):
    """Confusion counts at one level, one entry per frame (definitions: module docstring).

    Attributes:
        tp, fp, fn, tn: ``(T,) int64``. At the block and edge levels, numbers of blocks or of
            unordered block pairs; at the state level, 0 or 1 (a wrong frame with both states
            non-empty has ``fp = fn = 1``).
    """

    tp: Int[np.ndarray, " T"]
    fp: Int[np.ndarray, " T"]
    fn: Int[np.ndarray, " T"]
    tn: Int[np.ndarray, " T"]


# ----------------------------------------------------------------------------- validation


def _check_states(
    name: str, states: Any, library: tuple[BlockType, ...] | None
) -> tuple[AssemblyState, ...]:
    """A non-empty sequence of states, all over ``library`` (that of the first state if None)."""
    if isinstance(states, str | bytes) or not isinstance(states, Sequence):
        raise ValueError(
            f"{name}: expected a sequence of AssemblyState, got {type(states).__name__}"
        )
    if len(states) == 0:
        raise ValueError(f"{name}: expected at least one state, got an empty sequence")
    for i, state in enumerate(states):
        if not isinstance(state, AssemblyState):
            raise ValueError(f"{name}[{i}]: expected an AssemblyState, got {type(state).__name__}")
        if library is None:
            library = state.library
        elif state.library is not library and state.library != library:
            raise ValueError(
                f"{name}[{i}]: expected a state over the block library of true_states[0]"
            )
    return tuple(states)


def _check_pair(pred_states: Any, true_states: Any) -> tuple[tuple, tuple]:
    true_states = _check_states("true_states", true_states, None)
    pred_states = _check_states("pred_states", pred_states, true_states[0].library)
    if len(pred_states) != len(true_states):
        raise ValueError(
            f"pred_states: expected one state per frame of true_states ({len(true_states)}), "
            f"got {len(pred_states)}"
        )
    return pred_states, true_states


# ----------------------------------------------------------------------------- counting


def _membership(
    states: Sequence[AssemblyState], n_blocks: int
) -> tuple[Bool[np.ndarray, "T B"], Bool[np.ndarray, "T P"]]:
    """Block membership ``(T, B)`` and joined unordered pairs ``(T, B (B - 1) / 2)``.

    Pair columns follow ``np.triu_indices(B, 1)``; the pair {a, b} is set whichever of a, b is
    the lower block.
    """
    blocks = np.zeros((len(states), n_blocks), dtype=bool)
    joined = np.zeros((len(states), n_blocks, n_blocks), dtype=bool)
    for t, state in enumerate(states):
        blocks[t, list(state.blocks)] = True
        for a, b, _ in state.edges:
            joined[t, a, b] = joined[t, b, a] = True
    rows, cols = np.triu_indices(n_blocks, 1)
    return blocks, joined[:, rows, cols]


def _set_counts(pred: Bool[np.ndarray, "T U"], true: Bool[np.ndarray, "T U"]) -> Counts:
    """Per-frame counts of two membership masks over a universe of U items."""
    return Counts(
        *(
            np.sum(m, axis=1, dtype=np.int64)
            for m in (pred & true, pred & ~true, ~pred & true, ~pred & ~true)
        )
    )


def frame_counts(
    pred_states: Sequence[AssemblyState], true_states: Sequence[AssemblyState]
) -> dict[str, Counts]:
    """Per-frame TP / FP / FN / TN at each level of paper 003 sec. 6.1.

    Args:
        pred_states: the decoded state of each scored frame (e.g. each keyframe), length T.
        true_states: the annotated state of the same frames, length T, over one block library.

    Returns:
        ``{"state": Counts, "edge": Counts, "block": Counts}``, each field ``(T,) int64``
        (definitions in the module docstring).

    Raises:
        ValueError: naming ``pred_states`` / ``true_states`` (or an entry ``[i]``): not a
            non-empty sequence of ``AssemblyState``, states over different block libraries, or
            sequences of different lengths.
    """
    pred_states, true_states = _check_pair(pred_states, true_states)
    n_blocks = len(true_states[0].library)
    pred_blocks, pred_pairs = _membership(pred_states, n_blocks)
    true_blocks, true_pairs = _membership(true_states, n_blocks)
    same = np.array(
        [
            p.canonical_key() == t.canonical_key()
            for p, t in zip(pred_states, true_states, strict=True)
        ]
    )
    pred_nonempty = np.array([not p.is_empty() for p in pred_states])
    true_nonempty = np.array([not t.is_empty() for t in true_states])
    state = Counts(
        *(
            m.astype(np.int64)
            for m in (
                same & pred_nonempty,
                ~same & pred_nonempty,
                ~same & true_nonempty,
                same & ~pred_nonempty,
            )
        )
    )
    return {
        "state": state,
        "edge": _set_counts(pred_pairs, true_pairs),
        "block": _set_counts(pred_blocks, true_blocks),
    }


def _ratio(numerator: int, denominator: int) -> float:
    """``numerator / denominator``, NaN when the denominator is 0 (undefined)."""
    return numerator / denominator if denominator > 0 else math.nan


def video_metrics(
    pred_states: Sequence[AssemblyState], true_states: Sequence[AssemblyState]
) -> dict[str, float]:
    """Accuracy, precision and recall of one video at every level (paper 003 sec. 6.1).

    Counts are pooled over the frames of the video, then turned into ratios (formulas and the
    0/0 convention in the module docstring).

    Args:
        pred_states: the decoded state of each scored frame (the keyframes, for the paper's
            protocol), length T.
        true_states: the annotated states of the same frames, length T.

    Returns:
        ``{key: value}`` for every key of :data:`METRICS` (``state_acc``, ``state_prec``, ...,
        ``block_rec``): fractions in [0, 1], NaN where undefined.

    Raises:
        ValueError: as :func:`frame_counts`.
    """
    counts = frame_counts(pred_states, true_states)
    out: dict[str, float] = {}
    for level in LEVELS:
        tp, fp, fn, tn = (int(np.sum(c)) for c in counts[level])
        if level == "state":
            out["state_acc"] = (tp + tn) / len(counts[level].tp)
        else:
            out[f"{level}_acc"] = _ratio(tp, tp + fp + fn)
        out[f"{level}_prec"] = _ratio(tp, tp + fp)
        out[f"{level}_rec"] = _ratio(tp, tp + fn)
    return {key: out[key] for key in METRICS}


def macro_average(per_video: Sequence[Mapping[str, float]]) -> dict[str, float]:
    """The macro-average over videos of per-video metrics (paper 003 Tables 1-2).

    Every video has the same weight; a metric that is undefined (NaN) for a video is left out of
    that metric's mean, and the mean is NaN only when it is undefined for every video.

    Args:
        per_video: one mapping per video, e.g. :func:`video_metrics` outputs; all with the same
            keys, values real numbers or NaN.

    Returns:
        ``{key: mean}`` with the keys of ``per_video[0]``, in its order.

    Raises:
        ValueError: an empty or non-sequence ``per_video``, an entry ``per_video[i]`` that is
            not a mapping or has other keys than ``per_video[0]``, or a value that is not a
            real number or NaN (infinities included).
    """
    if isinstance(per_video, str | bytes | Mapping) or not isinstance(per_video, Sequence):
        raise ValueError(
            f"per_video: expected a sequence of per-video metric mappings, "
            f"got {type(per_video).__name__}"
        )
    if len(per_video) == 0:
        raise ValueError("per_video: expected at least one video, got an empty sequence")
    keys: list[str] | None = None
    rows = []
    for i, metrics in enumerate(per_video):
        if not isinstance(metrics, Mapping):
            raise ValueError(f"per_video[{i}]: expected a mapping, got {type(metrics).__name__}")
        if keys is None:
            keys = list(metrics)
        elif set(metrics) != set(keys):
            raise ValueError(
                f"per_video[{i}]: expected the keys {sorted(keys)} of per_video[0], "
                f"got {sorted(metrics)}"
            )
        row = []
        for key in keys:
            value = metrics[key]
            if (
                isinstance(value, bool)
                or not isinstance(value, numbers.Real)
                or math.isinf(float(value))
            ):
                raise ValueError(
                    f"per_video[{i}][{key!r}]: expected a real number or NaN, got {value!r}"
                )
            row.append(float(value))
        rows.append(row)
    values = np.asarray(rows, dtype=np.float64)
    defined = ~np.isnan(values)
    n_defined = defined.sum(axis=0)
    sums = np.where(defined, values, 0.0).sum(axis=0)
    means = np.where(n_defined > 0, sums / np.maximum(n_defined, 1), np.nan)
    return {key: float(m) for key, m in zip(keys, means, strict=True)}


def annotated_states(folder, frames: Sequence[int]) -> list[AssemblyState]:
    """The annotated state at each of ``frames`` of a video folder, the truth scored above.

    Args:
        folder: a ``jaxpose.io.block_video.BlockVideoFolder`` with ground truth
            (``ground_truth.json``: ``frame_states`` indexes its ``states`` per frame).
        frames: frame numbers, e.g. ``folder.keyframes`` or a parse's ``frames``.

    Returns:
        One :class:`AssemblyState` per frame, in the order of ``frames``.

    Raises:
        FileNotFoundError / ValueError: no or malformed ground truth, or a frame it does not
            cover.
    """
    states = folder.ground_truth_states()
    frame_states = folder.ground_truth()["frame_states"]
    out = []
    for f in frames:
        f = int(f)
        if not 0 <= f < len(frame_states):
            raise ValueError(
                f"frames: frame {f} is not annotated in {folder.root} "
                f"(frame_states covers 0..{len(frame_states) - 1})"
            )
        out.append(states[frame_states[f]])
    return out
