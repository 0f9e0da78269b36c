"""Scores of state hypotheses from registered sub-parts (paper 003 sec. 4.1.1 eq. 2, 5.3.2).

**Scores (eq. 2).** With ``sigma^2`` = 1 (RGB) or 100 (depth) (sec. 5.3.1) and ``N`` the
present pixel-channels of the whole image, a hypothesis whose sub-parts are pasted at their
registered poses (overlaps and occlusions between sub-parts ignored, sec. 4.1.1) has

    log P(I | p*, s) = -(E_0 - sum_c G_c) / (2 sigma^2) - N/2 log(2 pi sigma^2),

where ``E_0 = sum_present I^2`` is the SSE of the empty scene (all background) and
``G_c = SSE_c(zero template) - SSE_c(T_c)`` the SSE the template of sub-part ``c`` removes at
its pose (both over its grid). So hypotheses with any number of sub-parts, the empty state
included (``G = 0``), are scored on the same pixels. The combined RGB-D score is the sum of the
two modalities' log-probabilities, each registered separately (sec. 5.3.2).

**Every sub-part is somewhere.** Eq. 2 renders the template of the *whole* state, so each
sub-part has a pose in the image, and the placements of a hypothesis' sub-parts are chosen
together (:func:`jaxpose.assembly.placement.best_placement`, the Hungarian assignment of sec.
5.3.2 without collisions between sub-parts) over a segment classified as blocks (registered
from its centroid), an *occluder* (a region classified as hands, registered from its centroid,
the gain capped at 0: a hidden sub-part explains no visible pixel, and pays for the part of its
template that sticks out onto the table or off the image) or the bare table (``G_c = -sum
T_c^2``, the template on the empty background). So a state cannot claim a sub-part that the
frame shows nowhere for free, nor explain a frame's pixels twice: with more sub-parts than
segments, the extra ones must fit under the hands or pay their whole template energy (the empty
table is present data). Each distinct sub-part is registered from every segment centroid, and
from an occluder's only when a placement needs it (the cap bounds it before).

Public API: ``SIGMA2``, ``PARALLAX_DRIFT_PX``, ``HypothesisScores``, ``score_hypotheses``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np
from jaxtyping import Array, Float

from jaxpose._checks import check_array, check_choice
from jaxpose._programs import drop_programs_near_map_limit
from jaxpose.assembly.boxes import BlockBoxes, footprint_centroid_px
from jaxpose.assembly.parallax import (
    layer_heights,
    render_layers,
)
from jaxpose.assembly.placement import best_placement
from jaxpose.assembly.registration import NUM_ROTATIONS, _check_image, register
from jaxpose.assembly.residuals import grid_size_px, render_parts, template_offsets

__all__ = [
    "SIGMA2",
    "PARALLAX_DRIFT_PX",
    "HypothesisScores",
    "score_hypotheses",
]


SIGMA2: dict[str, float] = {"rgb": 1.0, "depth": 100.0}
"""Observation variances of eq. 2 (sec. 5.3.1): RGB in [0, 1], depth in mm."""


class HypothesisScores(NamedTuple):
    """Scores of a frame's state hypotheses.

    Attributes:
        log_lik: ``(N_h,)`` log P(I | p*, s) of eq. 2 (module docstring); with
            ``modality="combined"`` the sum of the RGB and depth values.
        segments: per hypothesis, where each sub-part was placed: ``k < K`` the segment
            ``k``, ``K + j`` the occluder ``j``, ``-1`` the bare table.
        poses: per hypothesis, ``(C_h, 3)`` registered ``(theta, tx, ty)`` of each sub-part
            (NaN on the bare table); for ``"combined"``, the RGB poses.
    """

    log_lik: np.ndarray
    segments: list[np.ndarray]
    poses: list[np.ndarray]


def _part_key(boxes: BlockBoxes) -> tuple:
    """A hashable key equal for equal sub-parts (every field's dtype, shape and bytes)."""
    return tuple((a.dtype.str, a.shape, a.tobytes()) for a in map(np.asarray, boxes))


PARALLAX_DRIFT_PX = 16.0
"""How far (px) a registered template origin may end from its segment centroid for the grid
margin of the parallax shifts (:func:`_reach_px`); beyond it the outer layers may be cut."""


def _reach_px(boxes: BlockBoxes, centroids: np.ndarray, principal: np.ndarray) -> float:
    """A bound on ``|tau - c - R o|`` (:mod:`jaxpose.assembly.parallax`) for registrations
    started at ``centroids``: the farthest centroid from the principal point, plus
    :data:`PARALLAX_DRIFT_PX` and the template origin's ``|o|``."""
    origin = np.asarray(footprint_centroid_px(boxes), np.float64)
    farthest = float(np.max(np.linalg.norm(np.asarray(centroids) - principal, axis=1)))
    return farthest + PARALLAX_DRIFT_PX + float(np.linalg.norm(origin))


class _DistinctParts:
    """The distinct sub-parts of a frame's hypotheses, registered on demand from its starts.

    Attributes:
        gain: ``(D, K)`` gains ``G`` of the ``D`` parts registered from the ``K`` starts (NaN
            where not registered yet).
        pose: ``(D, K, 3)`` their registered poses (NaN likewise).
        done: ``(D, K)`` bool, the pairs registered so far.
        energy: ``(D,)`` template energies (the sum of squares of each canonical template,
            :func:`_placements`).

    The parts are grouped by grid size (:func:`grid_size_px`) and rendered once per group;
    each :meth:`register` is one :func:`register` call per group with pairs to solve. With a
    ``principal`` point the layers of multi-level parts move with their parallax, on grids
    wide enough for every start (so a pair's result does not depend on when it is solved).
    """

    def __init__(self, image, missing, parts, starts, modality, options, principal):
        self._frame = (image, missing, starts, options)
        self.gain = np.full((len(parts), len(starts)), np.nan)
        self.pose = np.full((len(parts), len(starts), 3), np.nan)
        self.done = np.zeros((len(parts), len(starts)), bool)
        self._support: dict[int, np.ndarray] = {}  # per part: offsets of its template's pixels
        self.energy = np.zeros(len(parts))
        buckets: dict[tuple[int, int], list[int]] = {}
        for i, boxes in enumerate(parts):
            size = grid_size_px(boxes)
            layered = principal is not None and len(layer_heights(boxes)) > 1 and len(starts) > 0
            wide = grid_size_px(boxes, _reach_px(boxes, starts, principal)) if layered else 0
            buckets.setdefault((size, wide), []).append(i)
        self._groups = []
        for (size, wide), members in sorted(buckets.items()):
            chosen = [parts[i] for i in members]
            templates = render_parts(chosen, size, modality)
            self.energy[members] = np.sum(np.asarray(templates, np.float64) ** 2, axis=(1, 2, 3))
            camera = {}
            if wide:
                camera = {"parallax": render_layers(chosen, wide, modality),
                          "principal_point": principal}  # fmt: skip
            self._groups.append((np.array(members), templates, camera))
            covered = np.asarray(templates).reshape(len(members), size * size, -1).any(-1)
            offsets = np.asarray(template_offsets(size))
            for i, row in zip(members, covered, strict=True):
                self._support[i] = offsets[row]
        self._shape = np.asarray(image).shape[:2]
        self._pixels: dict[tuple[int, int], np.ndarray] = {}

    def register(self, wanted: np.ndarray) -> None:
        """Register the ``(D, K)`` bool ``wanted`` pairs not registered yet."""
        image, missing, starts, options = self._frame
        todo = wanted & ~self.done
        for members, templates, camera in self._groups:
            pairs = todo[members]
            if not pairs.any():
                continue
            drop_programs_near_map_limit()  # long runs over many shape buckets (jaxpose._programs)
            reg = register(image, missing, templates, starts, **options, **camera, pairs=pairs)
            rows, cols = np.nonzero(pairs)
            gain = np.asarray(reg.sse_zero - reg.sse, np.float64)
            self.gain[members[rows], cols] = gain[rows, cols]
            self.pose[members[rows], cols] = np.asarray(reg.pose)[rows, cols]
        self.done |= todo

    def pixels(self, part: int, start: int) -> np.ndarray:
        """Sorted unique codes of the image pixels (rounded, off the image included) that the
        template of ``part`` covers at its registered pose from ``start``."""
        key = (part, start)
        if key not in self._pixels:
            theta, tx, ty = self.pose[part, start]
            u = self._support[part]
            x = np.rint(np.cos(theta) * u[:, 0] - np.sin(theta) * u[:, 1] + tx).astype(np.int64)
            y = np.rint(np.sin(theta) * u[:, 0] + np.cos(theta) * u[:, 1] + ty).astype(np.int64)
            span = 4 * max(self._shape)  # codes stay distinct well past the image
            self._pixels[key] = np.unique((y + span) * 3 * span + (x + span))
        return self._pixels[key]


def _score_modality(image, missing, hypotheses, centroids, occluders, modality, options,
                    principal):  # fmt: skip
    image, present = _check_image(image, missing)
    sigma2 = SIGMA2[modality]
    num = float(np.asarray(present).sum()) * image.shape[2]
    e0 = float(np.sum(np.asarray(present)[..., None] * np.asarray(image) ** 2))
    const = -0.5 * num * np.log(2 * np.pi * sigma2)
    # Sub-parts repeat across states (a lone 2x2 is a sub-part of many): register each once.
    index: dict[tuple, int] = {}
    parts: list[BlockBoxes] = []
    which = []  # per hypothesis: the row in ``parts`` of each sub-part
    for hyp in hypotheses:
        rows = []
        for boxes in hyp:
            key = _part_key(boxes)
            if key not in index:
                index[key] = len(parts)
                parts.append(boxes)
            rows.append(index[key])
        which.append(np.array(rows, int))
    num_k = len(centroids)
    starts = np.concatenate([np.asarray(centroids, np.float64).reshape(-1, 2),
                             np.asarray(occluders, np.float64).reshape(-1, 2)])  # fmt: skip
    distinct = _DistinctParts(image, missing, parts, starts, modality, options, principal)
    on_segments = np.zeros(distinct.done.shape, bool)
    on_segments[:, :num_k] = True
    distinct.register(on_segments)
    # each hypothesis' placement search asks for the occluder gains it needs (placement
    # module); the requests of all searches are registered together, then they resume
    placed: dict[int, tuple[np.ndarray, float]] = {}
    searches = {}
    for h, rows_of in enumerate(which):
        if len(rows_of):
            searches[h] = best_placement(
                lambda rows_of=rows_of: (distinct.gain[rows_of], distinct.done[rows_of]),
                distinct.energy[rows_of],
                num_k,
                lambda c, col, rows_of=rows_of: distinct.pixels(rows_of[c], col),
            )
    while searches:
        wanted = np.zeros(distinct.done.shape, bool)
        for h, search in list(searches.items()):
            try:
                for c, col in next(search):
                    wanted[which[h][c], col] = True
            except StopIteration as finished:
                placed[h] = finished.value
                del searches[h]
        distinct.register(wanted)
    log_lik, segments, poses = [], [], []
    for h, rows_of in enumerate(which):
        seg, total = placed.get(h, (np.full(0, -1), 0.0))
        pose = np.full((len(rows_of), 3), np.nan)
        on = seg >= 0
        pose[on] = distinct.pose[rows_of[on], seg[on]]
        log_lik.append(-(e0 - total) / (2 * sigma2) + const)
        segments.append(seg)
        poses.append(pose)
    return np.array(log_lik), segments, poses


def score_hypotheses(
    hypotheses: Sequence[Sequence[BlockBoxes]],
    centroids: Float[Array, "K 2"],
    missing: Any,
    *,
    rgb: Any = None,
    depth: Any = None,
    modality: str = "rgb",
    num_rotations: int = NUM_ROTATIONS,
    coarse_to_fine: bool = True,
    principal_point: Any = None,
    occluders: Any = None,
) -> HypothesisScores:
    """Score a frame's state hypotheses by registration (sec. 4.2.2) and eq. 2.

    Args:
        hypotheses: per hypothesis, the :class:`BlockBoxes` of each sub-part (an empty
            sequence for the empty state).
        centroids: ``(K, 2)`` centroids ``(x, y)`` px of the segments classified as blocks
            (``K`` may be 0).
        missing: ``(H, W)`` bool mask of missing (hand) pixels.
        rgb: ``(H, W, 3)`` pre-processed colour image in [0, 1] (for ``"rgb"``/``"combined"``).
        depth: ``(H, W)`` height above the table in mm (for ``"depth"``/``"combined"``).
        modality: ``"rgb"``, ``"depth"`` or ``"combined"`` (sum of the two log-probabilities).
        num_rotations: rotation starts per centroid.
        coarse_to_fine: :func:`register`'s option.
        principal_point: ``(2,)`` ``(x, y)`` px of the camera: multi-level sub-parts are then
            registered with the parallax of their layers (:mod:`jaxpose.assembly.parallax`);
            ``None``: eq. 7's single rigid motion for every sub-part.
        occluders: ``(J, 2)`` centroids ``(x, y)`` px of the regions classified as hands,
            where a sub-part may lie hidden (module docstring); ``None``: no such region.

    Returns:
        A :class:`HypothesisScores`. Each distinct sub-part (equal :class:`BlockBoxes`) is
        registered once however many hypotheses share it, on the grid of
        :func:`grid_size_px`; the distinct sub-parts of one grid size are registered in one
        compiled call per modality.

    Raises:
        ValueError: naming the argument, for a missing image of the chosen modality, no
            hypotheses, entries that are not ``BlockBoxes`` or bad images / centroids.
    """
    check_choice("modality", modality, ("rgb", "depth", "combined"))
    if (
        isinstance(hypotheses, str | bytes)
        or not isinstance(hypotheses, Sequence)
        or not (hypotheses)
    ):
        raise ValueError("hypotheses: expected a non-empty sequence of sequences of BlockBoxes")
    for i, hyp in enumerate(hypotheses):
        if not isinstance(hyp, Sequence) or not all(isinstance(b, BlockBoxes) for b in hyp):
            raise ValueError(f"hypotheses[{i}]: expected a sequence of BlockBoxes")
    check_array("centroids", centroids, (None, 2), allow_empty=True)
    if occluders is None:
        occluders = np.zeros((0, 2))
    check_array("occluders", occluders, (None, 2), allow_empty=True)
    used = ("rgb", "depth") if modality == "combined" else (modality,)
    images = {"rgb": rgb, "depth": depth}
    for name in used:
        if images[name] is None:
            raise ValueError(f"{name}: required for modality={modality!r}")
    options = {"num_rotations": num_rotations, "coarse_to_fine": coarse_to_fine}
    principal = None
    if principal_point is not None:
        principal = np.asarray(check_array("principal_point", principal_point, (2,)), np.float64)
    results = [
        _score_modality(
            images[name], missing, hypotheses, centroids, occluders, name, options, principal
        )
        for name in used
    ]
    log_lik = sum(r[0] for r in results)
    return HypothesisScores(log_lik, results[0][1], results[0][2])
