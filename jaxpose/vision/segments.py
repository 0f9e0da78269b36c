"""Segment-level classification and object proposals (paper 003, end of sec. 5.2.2).

"We segment frames into superpixels using the implementation of SLIC in scikit-image. Then, we
assign segments larger than a set threshold to the background to avoid detecting obviously
incorrect objects such as sleeves or arms. Finally we group contiguous pixels assigned to the
same class, giving a set of segments which we use as object proposals."

Here: (1) SLIC superpixels on the foreground; (2) each superpixel takes the majority label of
its pixels (the "majority voting" of sec. 5.2.2), which fills specular highlights and specks;
(3) contiguous blocks-class superpixels are grouped (8-connectivity); (4) groups larger than
``max_segment_area`` (sleeves, arms mistaken for blocks) or smaller than ``min_segment_area``
(specks) go to the background; the rest are the object proposals, whose centroids initialise
the registration's translation (sec. 5.3.2). The size test is applied to the grouped segments,
not to single superpixels: SLIC bounds every superpixel to about three times its nominal size,
so only a group can be "obviously" too large. Hands-class pixels are never sent to the
background by size: they are the missing data of the registration, however large the arm.
Contiguous hands-class pixels are grouped as well (the same 8-connectivity); the groups of at
least ``min_occluder_area`` pixels are the *occluders*, the places where a sub-part may lie
hidden (``jaxpose.assembly.registration``, "Every sub-part is somewhere").

Pixel coordinates: ``(x, y)`` = (column, row), as :meth:`PerspectiveCamera.project`. Host-side
numpy and scikit-image; per frame, not compiled.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import ArrayLike, Float, Int
from skimage.measure import label, regionprops_table
from skimage.segmentation import slic

from jaxpose._checks import check_array, check_int, check_nonnegative
from jaxpose.vision.pixel_classifier import BACKGROUND, BLOCKS, HANDS, unit_rgb

__all__ = [
    "DEFAULT_SUPERPIXEL_AREA",
    "DEFAULT_MAX_SEGMENT_AREA",
    "DEFAULT_MIN_SEGMENT_AREA",
    "DEFAULT_MIN_OCCLUDER_AREA",
    "Proposals",
    "Segmentation",
    "vote_superpixels",
    "segment_frame",
]

DEFAULT_SUPERPIXEL_AREA = 64
"""Nominal SLIC superpixel area (px): 8x8, about a third of a 2x2 brick's top (14x14 px at
606 mm with the rig's f = 269 px)."""

DEFAULT_MAX_SEGMENT_AREA = 5000
"""Largest proposal (px): about 1.5 times the top area of eight 2x4 bricks (28x14 px each at
606 mm), the largest target model; bigger blocks-class regions are sleeves or arms."""

DEFAULT_MIN_SEGMENT_AREA = 20
"""Smallest proposal (px): a tenth of a 2x2 brick's top; smaller regions are specks."""

DEFAULT_MIN_OCCLUDER_AREA = 100
"""Smallest occluder (px): half a 2x2 brick's top; a smaller hands region hides no sub-part."""


class Proposals(NamedTuple):
    """Per-segment properties of the object proposals, ordered as the segment labels 1..n.

    Attributes:
        centroids: ``(n, 2)`` float32 mean pixel ``(x, y)`` of each segment.
        areas: ``(n,)`` int32 pixel counts.
        bboxes: ``(n, 4)`` int32 ``(x0, y0, x1, y1)``, end-exclusive.
    """

    centroids: Float[np.ndarray, "n 2"]
    areas: Int[np.ndarray, " n"]
    bboxes: Int[np.ndarray, "n 4"]


class Segmentation(NamedTuple):
    """Result of :func:`segment_frame`.

    Attributes:
        superpixels: ``(H, W)`` int32 SLIC labels 1..S on the foreground, 0 elsewhere.
        labels: ``(H, W)`` int8 :data:`BACKGROUND` / :data:`BLOCKS` / :data:`HANDS` after
            voting and the size filter (hands are the registration's missing data).
        segments: ``(H, W)`` int32 proposal index 1..n, 0 elsewhere.
        proposals: :class:`Proposals` of segments 1..n.
        occluders: :class:`Proposals` of the contiguous hands-class regions of at least
            ``min_occluder_area`` px, largest first.
    """

    superpixels: Int[np.ndarray, "H W"]
    labels: Int[np.ndarray, "H W"]
    segments: Int[np.ndarray, "H W"]
    proposals: Proposals
    occluders: Proposals


def vote_superpixels(
    superpixels: Int[ArrayLike, "H W"], pixel_labels: Int[ArrayLike, "H W"]
) -> Int[np.ndarray, "H W"]:
    """Majority label (:data:`BACKGROUND`, :data:`BLOCKS` or :data:`HANDS`) of the pixels of
    each superpixel, painted back on the image; label 0 (no superpixel) stays background. Ties
    go to the lower code (background before blocks before hands).

    Args:
        superpixels: ``(H, W)`` non-negative integer labels, 0 = none.
        pixel_labels: ``(H, W)`` integer pixel labels in ``{0, 1, 2}``.

    Returns:
        ``(H, W)`` int8.
    """
    dims: dict[str, int] = {}
    sp = np.asarray(check_array("superpixels", superpixels, ("H", "W"), dims=dims, dtype="int"))
    px = np.asarray(check_array("pixel_labels", pixel_labels, ("H", "W"), dims=dims, dtype="int"))
    if sp.min() < 0:
        raise ValueError(f"superpixels: expected labels >= 0, got min {sp.min()}")
    if not np.isin(px, (BACKGROUND, BLOCKS, HANDS)).all():
        raise ValueError(f"pixel_labels: expected codes {BACKGROUND}, {BLOCKS}, {HANDS}")
    n_classes = 3
    votes = np.bincount(sp.ravel() * n_classes + px.ravel(), minlength=(sp.max() + 1) * n_classes)
    winner = votes.reshape(-1, n_classes).argmax(axis=1).astype(np.int8)
    winner[0] = BACKGROUND
    return winner[sp]


def _proposals(segments: np.ndarray) -> Proposals:
    table = regionprops_table(segments, properties=("area", "centroid", "bbox"))
    centroids = np.column_stack([table["centroid-1"], table["centroid-0"]]).astype(np.float32)
    bboxes = np.column_stack([table[f"bbox-{i}"] for i in (1, 0, 3, 2)]).astype(np.int32)
    return Proposals(
        centroids.reshape(-1, 2), table["area"].astype(np.int32), bboxes.reshape(-1, 4)
    )


def _occluders(labels: np.ndarray, min_area: int) -> Proposals:
    """:class:`Proposals` of the hands-class groups of at least ``min_area`` px, largest first."""
    groups = label(labels == HANDS, background=0, connectivity=2)
    found = _proposals(groups)
    order = np.argsort(-found.areas, kind="stable")
    order = order[found.areas[order] >= max(min_area, 1)]
    return Proposals(found.centroids[order], found.areas[order], found.bboxes[order])


def segment_frame(
    rgb: ArrayLike,
    foreground: ArrayLike,
    pixel_labels: ArrayLike,
    *,
    superpixel_area: int = DEFAULT_SUPERPIXEL_AREA,
    compactness: float = 10.0,
    max_segment_area: int = DEFAULT_MAX_SEGMENT_AREA,
    min_segment_area: int = DEFAULT_MIN_SEGMENT_AREA,
    min_occluder_area: int = DEFAULT_MIN_OCCLUDER_AREA,
) -> Segmentation:
    """Superpixels, voting, size filter and object proposals of one frame (sec. 5.2.2).

    Args:
        rgb: ``(H, W, 3)`` RGB (uint8 or float in ``[0, 1]``).
        foreground: ``(H, W)`` bool depth foreground (plane removal and left mask); SLIC runs
            inside it, so the low-saturation pixels of a block still vote.
        pixel_labels: ``(H, W)`` labels from :func:`classify_pixels` (background outside
            ``foreground``).
        superpixel_area: nominal superpixel area (px); SLIC gets ``foreground area /
            superpixel_area`` seeds.
        compactness: SLIC compactness (CIELAB colour versus space; scikit-image's default).
        max_segment_area, min_segment_area: the size filter (px), ``min <= max``.
        min_occluder_area: the smallest hands region kept as an occluder (px).

    Returns:
        :class:`Segmentation`; no proposals when nothing survives (an empty table).
    """
    dims: dict[str, int] = {}
    # Writable host copies: scikit-image's SLIC kernels reject read-only buffers.
    rgb = np.array(unit_rgb("rgb", rgb), np.float32)
    check_array("rgb", rgb, ("H", "W", 3), dims=dims)
    fg = np.array(check_array("foreground", foreground, ("H", "W"), dims=dims, dtype="bool"))
    px = np.asarray(check_array("pixel_labels", pixel_labels, ("H", "W"), dims=dims, dtype="int"))
    superpixel_area = check_int("superpixel_area", superpixel_area, minimum=1)
    check_nonnegative("compactness", compactness)
    max_segment_area = check_int("max_segment_area", max_segment_area, minimum=1)
    min_segment_area = check_int("min_segment_area", min_segment_area, minimum=0)
    min_occluder_area = check_int("min_occluder_area", min_occluder_area, minimum=0)
    if min_segment_area > max_segment_area:
        raise ValueError(
            f"min_segment_area: expected <= max_segment_area = {max_segment_area}, "
            f"got {min_segment_area}"
        )

    n_fg = int(np.count_nonzero(fg))
    if n_fg == 0:
        superpixels = np.zeros(fg.shape, np.int32)
    else:
        superpixels = slic(
            rgb,
            n_segments=max(1, round(n_fg / superpixel_area)),
            compactness=float(compactness),
            mask=fg,
            start_label=1,
            channel_axis=-1,
        ).astype(np.int32)
    labels = vote_superpixels(superpixels, px)

    groups = label(labels == BLOCKS, background=0, connectivity=2)
    areas = np.bincount(groups.ravel())
    keep = (areas >= min_segment_area) & (areas <= max_segment_area)
    keep[0] = False
    labels[(groups > 0) & ~keep[groups]] = BACKGROUND
    new_index = np.zeros(areas.shape, np.int32)
    new_index[keep] = np.arange(1, np.count_nonzero(keep) + 1)
    segments = new_index[groups]
    return Segmentation(superpixels, labels, segments, _proposals(segments),
                        _occluders(labels, min_occluder_area))  # fmt: skip
