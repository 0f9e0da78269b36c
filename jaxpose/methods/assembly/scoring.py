"""Hypothesis scores of every parsed frame (paper 003 eq. 2, registration of eq. 7).

Each parsed frame is pre-processed (:mod:`jaxpose.methods.assembly.preprocess`), then every
state of the model's space is registered to it (all sub-parts of all hypotheses from all
proposal centroids, Hungarian assignment of sub-parts to segments, hands regions or the bare
table; :func:`jaxpose.assembly.hypothesis_scores.score_hypotheses`) and scored by eq. 2: one row of
the ``(T, S)`` log-likelihood matrix log P(I_t, p*_t | s). ``frames="keyframes"`` scores the
paper's evaluation frames (one per state, secs. 5.1.1, 6.1), ``frames=None`` every frame.

:data:`SCORER_VERSION` is the key of cached scores: bump it on purpose whenever
:func:`score_modalities`' output changes.

Public API: ``SCORER_VERSION``, ``VideoScores``, ``score_modalities``, ``score_video``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from jaxtyping import Bool, Float, Int

from jaxpose._checks import (
    check_choice,
)
from jaxpose.assembly.hypothesis_scores import score_hypotheses
from jaxpose.assembly.state_space import TransitionModel
from jaxpose.core.hmm import max_sum
from jaxpose.io.block_video import BlockVideoFolder
from jaxpose.methods.assembly.preprocess import preprocess_frame
from jaxpose.methods.assembly.settings import _STAGES, MODALITIES, _open
from jaxpose.methods.assembly.training import AssemblyModel, _check_model

__all__ = [
    "SCORER_VERSION",
    "VideoScores",
    "score_modalities",
    "score_video",
]


SCORER_VERSION = 1
"""Version of :func:`score_modalities`' output, the key of cached scores: bumped on purpose
whenever the scores it returns change (never implied by an edit elsewhere in the code)."""


class VideoScores(NamedTuple):
    """Hypothesis scores of the parsed frames of a video.

    Attributes:
        frames: ``(T,)`` int32 frame numbers.
        granularity: ``"frames"`` (every frame) or ``"keyframes"``; selects the transitions.
        modality: ``"rgb"``, ``"depth"`` or ``"combined"``.
        log_lik: ``(T, S)`` float64 log P(I_t, p*_t | s) of eq. 2 for every scored state
            ``s``; ``-inf`` where ``scored`` is False.
        scored: ``(T, S)`` bool, the (frame, state) pairs that were registered: every pair, or
            with ``reachable_only`` the hypothesis sets of exact Viterbi (sec. 4.2.1).
        poses: ``poses[t][s]``: ``(C_s, 3)`` registered ``(theta, tx, ty)`` of each sub-part of
            state ``s`` at frame ``t`` (NaN where no segment was assigned or not scored).
        timings: seconds per stage (``"plane"``, ``"classify"``, ``"segment"``,
            ``"register"``), summed over the frames.
    """

    frames: Int[np.ndarray, " T"]
    granularity: str
    modality: str
    log_lik: Float[np.ndarray, "T S"]
    scored: Bool[np.ndarray, "T S"]
    poses: list[list[np.ndarray]]
    timings: dict[str, float]

    def select(self, states: Sequence[int]) -> VideoScores:
        """The scores of the states ``states`` (indices into this space), in that order: the
        scores of a smaller space whose states all lie in this one (e.g. a cross-validation
        fold's, from scores over the union of the folds' spaces)."""
        index = np.asarray(states, np.int64).reshape(-1)
        if index.size and (index.min() < 0 or index.max() >= self.log_lik.shape[1]):
            raise ValueError(f"states: expected indices in [0, {self.log_lik.shape[1]})")
        return self._replace(
            log_lik=self.log_lik[:, index],
            scored=self.scored[:, index],
            poses=[[row[s] for s in index] for row in self.poses],
        )


def _chosen_frames(folder: BlockVideoFolder, frames: str | None) -> np.ndarray:
    check_choice("frames", frames, (None, "keyframes"))
    if frames == "keyframes":
        if not folder.keyframes:
            raise ValueError(f"frames: {folder.root} has no keyframes.json to parse")
        return np.asarray(folder.keyframes, np.int32)
    return np.arange(folder.n_frames, dtype=np.int32)


def _transitions(model: AssemblyModel, granularity: str) -> TransitionModel:
    return model.keyframe_transitions if granularity == "keyframes" else model.frame_transitions


def _reachable(tm: TransitionModel, num_steps: int) -> np.ndarray:
    """``(T, S)`` hypothesis sets of exact Viterbi (G = 0): every state reachable from the
    initial distribution in t moves of nonzero probability. Scores of eq. 2 are finite, so the
    sets do not depend on them; ``jaxpose.core.hmm`` computes them on zero likelihoods."""
    zeros = np.zeros((num_steps, tm.log_transition.shape[0]), np.float32)
    return np.asarray(max_sum(tm.log_initial, tm.log_transition, zeros).visited)


def score_modalities(
    model: AssemblyModel,
    video: Any,
    modalities: Sequence[str] = MODALITIES,
    *,
    frames: str | None = None,
    reachable_only: bool = True,
) -> dict[str, VideoScores]:
    """Pre-process the parsed frames once and score the states on each, per modality.

    Every scored state is registered to the frame (eq. 7, all sub-parts from all proposal
    centroids with ``settings.num_rotations`` rotations by compiled programs per modality,
    Hungarian assignment of sub-parts to segments, hands regions or the bare table) and scored
    by eq. 2 (sec. 4.2.2), in RGB and in depth separately; the combined RGB-D score is their
    sum (sec. 5.3.2).

    Args:
        model: a trained :class:`AssemblyModel`.
        video: a video folder path or :class:`BlockVideoFolder` over the model's library.
        modalities: any of ``"rgb"``, ``"depth"``, ``"combined"``; each image is registered
            once however many of them need it.
        frames: ``None`` for every frame, ``"keyframes"`` for the folder's keyframes.
        reachable_only: register only the states of exact Viterbi's hypothesis sets (the
            states reachable from the empty state under the model's transitions, sec.
            4.2.1). Decoding with any pruning coefficient G then gives the same result as
            with every state scored (pruned sets are subsets of these), for less work when
            the transitions are sparse.

    Returns:
        ``{modality: VideoScores}`` for the requested modalities.

    Raises:
        ValueError: naming the argument: an unknown modality or frame selection, a video
            without keyframes for ``"keyframes"``, a library other than the model's.
    """
    model = _check_model(model)
    if isinstance(modalities, str) or not isinstance(modalities, Sequence) or not modalities:
        raise ValueError(f"modalities: expected a non-empty sequence of {MODALITIES}")
    for i, modality in enumerate(modalities):
        check_choice(f"modalities[{i}]", modality, MODALITIES)
    bases = tuple(b for b in ("rgb", "depth") if b in modalities or "combined" in modalities)
    folder = _open(video)
    if folder.library != model.space.library:
        raise ValueError(f"video: {folder.root}: block library differs from the model's")
    chosen = _chosen_frames(folder, frames)
    granularity = "keyframes" if frames == "keyframes" else "frames"
    num_states = len(model.space)
    if reachable_only:
        scored = _reachable(_transitions(model, granularity), len(chosen))
    else:
        scored = np.ones((len(chosen), num_states), bool)

    hypotheses = model.hypotheses()
    principal = folder.intrinsics.K[:2, 2] if model.settings.parallax else None
    timings = {base: dict.fromkeys(_STAGES[:-1], 0.0) for base in bases}
    log_lik = {base: np.full(scored.shape, -np.inf) for base in bases}
    poses = {base: [] for base in bases}
    for t, f in enumerate(chosen):
        pre = preprocess_frame(
            folder.rgb(f), folder.depth_mm(f), folder.intrinsics.K, model.classifier,
            model.settings,
        )  # fmt: skip
        states = np.flatnonzero(scored[t])
        for base in bases:
            for stage, seconds in pre.timings.items():
                timings[base][stage] += seconds
            t0 = time.perf_counter()
            scores = score_hypotheses(
                [hypotheses[s] for s in states],
                pre.centroids,
                pre.missing,
                rgb=pre.rgb,
                depth=pre.height,
                modality=base,
                num_rotations=model.settings.num_rotations,
                coarse_to_fine=model.settings.coarse_to_fine,
                principal_point=principal,
                occluders=pre.occluders,
            )
            timings[base]["register"] += time.perf_counter() - t0
            log_lik[base][t, states] = scores.log_lik
            row = [np.full((len(h), 3), np.nan) for h in hypotheses]
            for s, pose in zip(states, scores.poses, strict=True):
                row[s] = pose
            poses[base].append(row)
    out = {
        base: VideoScores(chosen, granularity, base, log_lik[base], scored, poses[base],
                          timings[base])
        for base in bases
    }  # fmt: skip
    if "combined" in modalities:  # pre-processing ran once, both registrations count
        both = {**timings["rgb"], "register": sum(timings[b]["register"] for b in bases)}
        out["combined"] = out["rgb"]._replace(
            modality="combined", log_lik=log_lik["rgb"] + log_lik["depth"], timings=both
        )
    return {modality: out[modality] for modality in modalities}


def score_video(
    model: AssemblyModel,
    video: Any,
    *,
    modality: str = "rgb",
    frames: str | None = None,
    reachable_only: bool = True,
) -> VideoScores:
    """:func:`score_modalities` for one modality (``"rgb"``, ``"depth"`` or ``"combined"``).

    Raises:
        ValueError: naming the argument, as :func:`score_modalities`, or an unknown modality.
    """
    check_choice("modality", modality, MODALITIES)
    scores = score_modalities(
        model, video, (modality,), frames=frames, reachable_only=reachable_only
    )
    return scores[modality]
