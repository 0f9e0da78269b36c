"""Decoding of a video's scores to its state sequence (paper 003 eqs. 5-6).

Viterbi max-sum (eq. 5) from the empty state over the model's transitions of the scores'
granularity, with beam pruning coefficient G (eq. 6).

Public API: ``ParseResult``, ``decode``, ``parse_video``.
"""

from __future__ import annotations

import time
from typing import Any, NamedTuple

import numpy as np
from jaxtyping import Int

from jaxpose._checks import (
    check_probability,
)
from jaxpose.assembly.state import AssemblyState
from jaxpose.core.hmm import max_sum
from jaxpose.methods.assembly.scoring import VideoScores, _transitions, score_video
from jaxpose.methods.assembly.training import AssemblyModel, _check_model

__all__ = [
    "ParseResult",
    "decode",
    "parse_video",
]


class ParseResult(NamedTuple):
    """The decoded state sequence of a video (paper 003 eq. 5).

    Attributes:
        frames: ``(T,)`` int32 parsed frame numbers.
        path: ``(T,)`` int32 decoded state index (into ``model.space``) per parsed frame.
        states: the decoded :class:`AssemblyState` per parsed frame.
        log_score: max over paths (inside the pruned hypothesis sets) of
            log p(I_1:T, s_1:T); ``-inf`` if no path is possible.
        visited_fraction: mean share of the states in the hypothesis sets (Fig. 8).
        poses: per parsed frame, ``(C, 3)`` registered ``(theta, tx, ty)`` of the sub-parts of
            the decoded state (``layout`` order; NaN on the bare table), for overlays.
        timings: seconds per stage, ``"plane"``, ``"classify"``, ``"segment"``,
            ``"register"``, ``"decode"``.
    """

    frames: Int[np.ndarray, " T"]
    path: Int[np.ndarray, " T"]
    states: tuple[AssemblyState, ...]
    log_score: float
    visited_fraction: float
    poses: list[np.ndarray]
    timings: dict[str, float]


def decode(model: AssemblyModel, scores: VideoScores, *, prune: float = 0.0) -> ParseResult:
    """Viterbi max-sum over the scored frames with beam pruning (secs. 4.2, 4.2.1).

    The empty state starts every sequence (the transition model's initial distribution); the
    transitions are the model's keyframe or frame transitions, as ``scores.granularity``.

    Args:
        model: the model that produced ``scores``.
        scores: :func:`score_video` output.
        prune: the pruning coefficient G in [0, 1); 0 is exact Viterbi.

    Raises:
        ValueError: naming the argument, for G outside [0, 1) or scores of another space.
    """
    model = _check_model(model)
    if not isinstance(scores, VideoScores):
        raise ValueError(f"scores: expected VideoScores, got {type(scores).__name__}")
    check_probability("prune", prune)
    if prune >= 1:
        raise ValueError(f"prune: expected G in [0, 1), got {prune}")
    if scores.log_lik.shape[1] != len(model.space):
        raise ValueError(
            f"scores: log_lik has {scores.log_lik.shape[1]} states, the model's space "
            f"{len(model.space)}"
        )
    tm = _transitions(model, scores.granularity)
    t0 = time.perf_counter()
    result = max_sum(tm.log_initial, tm.log_transition, scores.log_lik, prune=prune)
    path = np.asarray(result.path, np.int32)
    elapsed = time.perf_counter() - t0
    return ParseResult(
        frames=scores.frames,
        path=path,
        states=tuple(model.space.states[s] for s in path),
        log_score=float(result.log_score),
        visited_fraction=float(result.visited_fraction),
        poses=[scores.poses[t][s] for t, s in enumerate(path)],
        timings={**scores.timings, "decode": elapsed},
    )


def parse_video(
    model: AssemblyModel,
    video: Any,
    *,
    modality: str = "rgb",
    prune: float = 0.0,
    frames: str | None = None,
) -> ParseResult:
    """:func:`score_video` then :func:`decode`: the video's decoded state sequence.

    Args:
        model: a trained :class:`AssemblyModel`.
        video: a video folder path or :class:`BlockVideoFolder`.
        modality: ``"rgb"``, ``"depth"`` or ``"combined"``.
        prune: the pruning coefficient G in [0, 1).
        frames: ``None`` (every frame) or ``"keyframes"`` (the paper's evaluation frames).
    """
    check_probability("prune", prune)
    if prune >= 1:
        raise ValueError(f"prune: expected G in [0, 1), got {prune}")
    scores = score_video(model, video, modality=modality, frames=frames)
    return decode(model, scores, prune=prune)
