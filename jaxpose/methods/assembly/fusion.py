"""Weighted fusion of the RGB and depth scores of paper 003's parser (an extension of sec. 5.3.2).

Sec. 5.3.2: "When doing combined RGBD inference, we register RGB and depth templates separately
and send the sum of their resulting log probabilities as the input to the Viterbi decoder. This
is equivalent to assuming that the modalities are independent." Eq. 2 also treats every pixel
as independent, so each modality's log-likelihood is a sum over thousands of pixels whose
errors are not independent (template edges, parallax, depth noise that is correlated across
neighbouring pixels, holes at depth edges): both sums are over-confident, and by different
amounts. On the child's play set the paper's combined result fell below RGB alone (Table 2:
state accuracy 59.72 vs 62.02), "likely because of lower confidence in the RGB modality
producing a less skewed interpolation between RGB and depth results".

:func:`combine` therefore tempers the depth term::

    log P_combined(I_t | s) = log P_rgb(I_t | s) + w * log P_depth(I_t | s),   w >= 0,

where ``w = 1`` is the paper's sum (``score_modalities``'s ``"combined"``, bit for bit) and
``w = 0`` is RGB alone; scaling a Gaussian log-likelihood by ``w`` is the same as dividing its
variance by ``w`` (sigma^2 = 100 / w for depth) up to a term constant across states of equal
pixel counts. ``w`` is a hyperparameter to be chosen on training data
(:func:`select_depth_weight`, over :data:`DEPTH_WEIGHTS`; ``benchmarks/assembly/parsing.py``
selects it by nested leave-one-video-out cross-validation), never on the test videos.

The module is separate from :mod:`jaxpose.methods.assembly.scoring` on purpose: it only combines
scores that the parser has registered, so the registration (hours on the benchmark's sets, and
keyed by the parser's code in the benchmark's score store) does not depend on it.

Public API: ``DEPTH_WEIGHTS``, ``combine``, ``select_depth_weight``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from jaxpose._checks import check_nonnegative
from jaxpose.methods.assembly.scoring import VideoScores

__all__ = ["DEPTH_WEIGHTS", "combine", "select_depth_weight"]

DEPTH_WEIGHTS: tuple[float, ...] = (0.0, 0.01, 0.03, 0.1, 0.3, 1.0)
"""Candidate depth weights ``w`` of :func:`combine`, from RGB alone (0) to the paper's sum (1),
about evenly spaced in log w."""

#: The figures :func:`select_depth_weight` compares, in order (``jaxpose.eval.assembly_metrics``
#: names): the state accuracy first, the coarser levels' precisions to break its ties.
SELECTION_CRITERIA: tuple[str, ...] = ("state_acc", "edge_prec", "block_prec")


def combine(scores: Mapping[str, VideoScores], depth_weight: float) -> VideoScores:
    """The combined RGB-D scores ``rgb + depth_weight * depth`` of one video (module docstring).

    Args:
        scores: ``{"rgb": VideoScores, "depth": VideoScores, ...}`` of the same frames and
            states, as ``score_modalities`` returns them (other modalities are ignored).
        depth_weight: ``w >= 0``; 1 is the paper's sum of sec. 5.3.2, 0 is RGB alone.

    Returns:
        ``VideoScores`` with ``modality="combined"``: ``log_lik`` = ``rgb + w * depth`` where
        both were registered (``-inf`` elsewhere, also for ``w = 0``), the poses of the RGB
        registration (as ``score_modalities``'s ``"combined"``) and the timings of both
        registrations (``"register"`` summed).

    Raises:
        ValueError: naming the argument, for a missing modality, scores of different frames or
            states, or a negative or non-finite weight.
    """
    for modality in ("rgb", "depth"):
        if not isinstance(scores.get(modality), VideoScores):
            raise ValueError(f"scores[{modality!r}]: expected VideoScores, got "
                             f"{type(scores.get(modality)).__name__}")  # fmt: skip
    check_nonnegative("depth_weight", depth_weight)
    rgb, depth = scores["rgb"], scores["depth"]
    if (
        rgb.log_lik.shape != depth.log_lik.shape
        or not np.array_equal(rgb.frames, depth.frames)
        or not np.array_equal(rgb.scored, depth.scored)
    ):
        raise ValueError(
            "scores: expected rgb and depth scores of the same frames and states, got "
            f"log_lik {rgb.log_lik.shape} and {depth.log_lik.shape}"
        )
    scored = np.asarray(rgb.scored, bool)
    # only registered pairs are added: 0 * -inf would be NaN for w = 0
    depth_term = np.where(scored, depth.log_lik, 0.0)
    log_lik = np.where(scored, rgb.log_lik + float(depth_weight) * depth_term, -np.inf)
    timings = {**rgb.timings, "register": rgb.timings["register"] + depth.timings["register"]}
    return rgb._replace(modality="combined", log_lik=log_lik, timings=timings)


def select_depth_weight(metrics_by_weight: Mapping[float, Mapping[str, float]]) -> float:
    """The depth weight whose decodes scored best on training videos.

    Args:
        metrics_by_weight: ``{w: macro-averaged metrics}`` (``jaxpose.eval.assembly_metrics``
            names, fractions or percent) of the training videos decoded with
            ``combine(..., w)``; NaN (e.g. no prediction to take a precision of) ranks lowest.

    Returns:
        The ``w`` with the highest :data:`SELECTION_CRITERIA`, compared in order; among equal
        figures the largest ``w`` (the closest to the paper's independent sum).

    Raises:
        ValueError: for an empty mapping, a negative weight or a missing figure.
    """
    if not metrics_by_weight:
        raise ValueError("metrics_by_weight: expected at least one weight")

    def rank(weight: float) -> tuple[float, ...]:
        check_nonnegative("metrics_by_weight (a weight)", weight)
        figures = metrics_by_weight[weight]
        missing = [c for c in SELECTION_CRITERIA if c not in figures]
        if missing:
            raise ValueError(f"metrics_by_weight[{weight}]: missing {missing}")
        values = [figures[c] for c in SELECTION_CRITERIA]
        return (*(-math.inf if v is None or math.isnan(v) else v for v in values), weight)

    return max(metrics_by_weight, key=rank)
