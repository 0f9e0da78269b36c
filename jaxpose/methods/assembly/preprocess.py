"""Pre-processing of one RGB-D frame (paper 003 sec. 5.2) before registration.

RANSAC table plane, foreground above it, left-most columns masked (sec. 5.2.1), blocks/hands
pixel classes (sec. 5.2.2), SLIC voting and object proposals: the image, height map, missing
data and proposal centroids that registration (eq. 7) scores hypotheses on. Images: RGB uint8
(``[0, 1]`` floats inside), depth in mm (NaN = missing), pixel ``(x, y)`` = (column, row).

Public API: ``Preprocessed``, ``preprocess_frame``.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import numpy as np
from jaxtyping import ArrayLike, Bool, Float

from jaxpose._checks import (
    check_array,
)
from jaxpose.methods.assembly.settings import DEFAULT_SETTINGS, ParserSettings, _check_settings
from jaxpose.vision.pixel_classifier import (
    HANDS,
    PixelClassifier,
    classify_pixels,
)
from jaxpose.vision.plane import (
    fit_table_plane,
    height_above_plane,
    mask_left_region,
)
from jaxpose.vision.segments import Segmentation, segment_frame

__all__ = [
    "Preprocessed",
    "preprocess_frame",
]


class Preprocessed(NamedTuple):
    """One frame after sec. 5.2, ready for registration.

    Attributes:
        rgb: ``(H, W, 3)`` float32 colour in [0, 1] on the object proposals, 0 elsewhere.
        height: ``(H, W)`` float32 height above the table plane (mm) on the proposals, 0
            elsewhere (the depth image of the registration).
        missing: ``(H, W)`` bool missing data: hand pixels and the masked left region.
        centroids: ``(K, 2)`` float32 proposal centroids ``(x, y)`` px (``K`` may be 0).
        occluders: ``(J, 2)`` float32 centroids ``(x, y)`` px of the hands regions where a
            sub-part may lie hidden (``J`` may be 0).
        segmentation: the :class:`~jaxpose.vision.segments.Segmentation` (for figures).
        timings: seconds spent in ``"plane"``, ``"classify"`` and ``"segment"``.
    """

    rgb: Float[np.ndarray, "H W 3"]
    height: Float[np.ndarray, "H W"]
    missing: Bool[np.ndarray, "H W"]
    centroids: Float[np.ndarray, "K 2"]
    occluders: Float[np.ndarray, "J 2"]
    segmentation: Segmentation
    timings: dict[str, float]


def _foreground(depth_mm, K, settings: ParserSettings) -> tuple[np.ndarray, np.ndarray]:
    """``(foreground, height)``: plane removal and left mask (sec. 5.2.1), height in mm."""
    fit = fit_table_plane(depth_mm, K, inlier_mm=settings.inlier_mm, rng=settings.plane_seed)
    height = height_above_plane(depth_mm, K, fit.plane)
    with np.errstate(invalid="ignore"):
        above = height > settings.min_height_mm
    return mask_left_region(above, settings.left_fraction), height


def preprocess_frame(
    rgb: ArrayLike,
    depth_mm: ArrayLike,
    K: ArrayLike,
    classifier: PixelClassifier,
    settings: ParserSettings = DEFAULT_SETTINGS,
) -> Preprocessed:
    """Sec. 5.2 on one frame: background removal, pixel and segment classes, proposals.

    Args:
        rgb: ``(H, W, 3)`` uint8 colour image.
        depth_mm: ``(H, W)`` depth along the optical axis, mm; 0 or NaN where missing.
        K: ``(3, 3)`` camera intrinsics, px.
        classifier: the fitted blocks/hands :class:`PixelClassifier`.
        settings: :class:`ParserSettings`.

    Returns:
        A :class:`Preprocessed`.

    Raises:
        ValueError: naming the argument, for images of the wrong shape or dtype, or bad K.
    """
    settings = _check_settings(settings)
    dims: dict[str, int] = {}
    rgb = np.asarray(check_array("rgb", rgb, ("H", "W", 3), dims=dims, dtype="any"))
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected uint8 colours, got dtype {rgb.dtype}")
    check_array("depth_mm", depth_mm, ("H", "W"), dims=dims, finite=False)
    check_array("K", K, (3, 3))
    if not isinstance(classifier, PixelClassifier):
        raise ValueError(f"classifier: expected a PixelClassifier, got {type(classifier).__name__}")

    t0 = time.perf_counter()
    foreground, height = _foreground(depth_mm, K, settings)
    t1 = time.perf_counter()
    labels = classify_pixels(classifier, rgb, foreground, min_saturation=settings.min_saturation)
    t2 = time.perf_counter()
    seg = segment_frame(rgb, foreground, labels)
    t3 = time.perf_counter()

    on = seg.segments > 0
    missing = ~mask_left_region(seg.labels != HANDS, settings.left_fraction)
    return Preprocessed(
        rgb=np.where(on[..., None], rgb / np.float32(255), 0).astype(np.float32),
        height=np.where(on, np.nan_to_num(height), 0).astype(np.float32),
        missing=missing,
        centroids=seg.proposals.centroids,
        occluders=seg.occluders.centroids,
        segmentation=seg,
        timings={"plane": t1 - t0, "classify": t2 - t1, "segment": t3 - t2},
    )
