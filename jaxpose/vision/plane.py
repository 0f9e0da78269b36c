"""Table-plane background removal from an overhead depth image (paper 003, sec. 5.2.1).

"We remove the background by fitting a plane to the depth image and masking all pixels within a
set distance from the plane. We also mask the left-most portions of each image." The depth image
(mm along the optical axis, 0 or NaN where the sensor gave nothing) is back-projected with the
intrinsics ``K`` to camera-frame points, a plane is fitted robustly (RANSAC with MSAC scoring,
then a total-least-squares refit on the inliers), and pixels higher than ``min_height_mm`` above
it (towards the camera) are foreground.

Frames and units: camera frame (x right, y down, z along the optical axis), millimetres; pixel
``(u, v)`` is column ``u``, row ``v`` with integer pixel centres, the convention of ``K``. Lens
distortion is not modelled (the rig's k1 = 0.043, k2 = -0.157 bend the far corners by a few
pixels, well inside the inlier band). The functions run on the host (numpy) and return numpy
arrays: this is per-frame pre-processing, not a compiled hot path.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from jaxtyping import ArrayLike, Bool, Float

from jaxpose._checks import check_array, check_int, check_positive, check_probability, check_rng
from jaxpose.core.cameras import PerspectiveCamera

__all__ = [
    "DEFAULT_INLIER_MM",
    "DEFAULT_MIN_HEIGHT_MM",
    "Plane",
    "PlaneFit",
    "backproject_depth",
    "fit_plane",
    "fit_table_plane",
    "height_above_plane",
    "foreground_mask",
    "mask_left_region",
]

DEFAULT_INLIER_MM = 5.0
"""RANSAC inlier band (mm): a few times the Carmine's depth noise at 0.6 m (about 1-2 mm)."""

DEFAULT_MIN_HEIGHT_MM = 10.0
"""Foreground height (mm): about half a DUPLO brick (19.2 mm), twice the inlier band. This is
also the paper's "depth threshold" that sends pixels to the background (sec. 5.2.2)."""

_UNIT_TOL = 1e-3


class Plane(NamedTuple):
    """The plane ``{X : normal . X + offset = 0}`` in the camera frame.

    Attributes:
        normal: ``(3,)`` unit normal, oriented towards the camera (so ``offset >= 0``).
        offset: scalar, mm; the camera centre's height above the plane (606 mm on the rig).
    """

    normal: Float[np.ndarray, " 3"]
    offset: Float[np.ndarray, ""]


class PlaneFit(NamedTuple):
    """Result of a robust plane fit.

    Attributes:
        plane: the total-least-squares plane of the inliers.
        inliers: bool mask of the input points (``(N,)``, or ``(H, W)`` for
            :func:`fit_table_plane`) within ``inlier_mm`` of the plane before the last refit.
        rms_mm: root-mean-square distance (mm) of the inliers to ``plane``.
    """

    plane: Plane
    inliers: Bool[np.ndarray, " ..."]
    rms_mm: float


def _depth_arg(depth: Any) -> np.ndarray:
    """``(H, W)`` depth (mm) as float32 with NaN for missing (0 or NaN); rejects < 0 and inf."""
    depth = np.asarray(check_array("depth", depth, (None, None), finite=False), np.float32)
    if np.any(np.isinf(depth)):
        raise ValueError("depth: contains infinite values (use 0 or NaN for missing pixels)")
    if np.any(depth < 0):
        raise ValueError(f"depth: expected non-negative mm, got min {np.nanmin(depth)}")
    return np.where(depth > 0, depth, np.nan).astype(np.float32)


def _plane_arg(plane: Any) -> tuple[np.ndarray, float]:
    if not isinstance(plane, tuple) or len(plane) != 2:
        raise ValueError("plane: expected a Plane(normal, offset)")
    normal = np.asarray(check_array("plane.normal", plane[0], (3,)), np.float64)
    if abs(np.linalg.norm(normal) - 1.0) > _UNIT_TOL:
        raise ValueError(f"plane.normal: expected a unit vector, got norm {np.linalg.norm(normal)}")
    offset = np.asarray(check_array("plane.offset", plane[1], ()), np.float64)
    return normal, float(offset)


def backproject_depth(
    depth: ArrayLike, K: ArrayLike
) -> tuple[Float[np.ndarray, "H W 3"], Bool[np.ndarray, "H W"]]:
    """Camera-frame points (mm) of every pixel of a depth image, and the valid-pixel mask.

    ``X(u, v) = z(u, v) K^-1 (u, v, 1)``, computed from the viewing rays of
    :meth:`PerspectiveCamera.backproject` (identity pose) scaled to depth ``z``.

    Args:
        depth: ``(H, W)`` depth along the optical axis, mm (uint16 or float); 0 or NaN = missing.
        K: ``(3, 3)`` intrinsics (pixels).

    Returns:
        ``(points, valid)``: ``(H, W, 3)`` float32 points (NaN where missing) and ``(H, W)`` bool.
    """
    z = _depth_arg(depth)
    camera = PerspectiveCamera(K, np.eye(3, dtype=np.float32), np.zeros(3, np.float32))
    v, u = np.mgrid[0 : z.shape[0], 0 : z.shape[1]].astype(np.float32)
    rays = np.asarray(camera.backproject(np.stack([u, v], axis=-1)).directions)
    points = rays * (z / rays[..., 2])[..., None]
    return points.astype(np.float32), np.isfinite(z)


def _tls_plane(points: np.ndarray) -> Plane:
    """Total-least-squares plane of ``(N, 3)`` points (smallest right singular vector)."""
    centroid = points.mean(axis=0)
    normal = np.linalg.svd(points - centroid, full_matrices=False)[2][-1]
    offset = -normal @ centroid
    sign = -1.0 if offset < 0 else 1.0
    return Plane((sign * normal).astype(np.float32), np.float32(sign * offset))


def _signed_distance(points: np.ndarray, plane: Plane) -> np.ndarray:
    return points @ np.asarray(plane.normal, np.float64) + float(plane.offset)


def fit_plane(
    points: ArrayLike,
    *,
    inlier_mm: float = DEFAULT_INLIER_MM,
    n_hypotheses: int = 256,
    n_score: int = 4096,
    refits: int = 2,
    rng: np.random.Generator | int = 0,
) -> PlaneFit:
    """Robust plane through ``(N, 3)`` points: RANSAC, then least-squares refits on the inliers.

    All ``n_hypotheses`` minimal samples (three points each) are scored at once against one
    random subsample of ``n_score`` points with the MSAC cost ``sum min(r^2, inlier_mm^2)``
    (Torr & Zisserman), which prefers the tighter of two planes with equally many inliers.
    The best hypothesis is refined ``refits`` times: select the points within ``inlier_mm``,
    fit the total-least-squares plane to them (SVD of the centred inliers).

    Args:
        points: ``(N, 3)`` finite points, mm, ``N >= 3``.
        inlier_mm: inlier band half-width, mm.
        n_hypotheses: number of RANSAC samples (>= 1).
        n_score: size of the scoring subsample (>= 3; all points if ``N`` is smaller).
        refits: number of inlier-selection + refit rounds (>= 1).
        rng: a ``numpy.random.Generator`` or an integer seed.

    Returns:
        :class:`PlaneFit`; ``inliers`` is ``(N,)``.

    Raises:
        ValueError: bad arguments, or all hypotheses degenerate (collinear points).
    """
    pts = np.asarray(check_array("points", points, (None, 3)), np.float64)
    if pts.shape[0] < 3:
        raise ValueError(f"points: expected at least 3 points, got {pts.shape[0]}")
    check_positive("inlier_mm", inlier_mm)
    n_hypotheses = check_int("n_hypotheses", n_hypotheses, minimum=1)
    n_score = check_int("n_score", n_score, minimum=3)
    refits = check_int("refits", refits, minimum=1)
    rng = check_rng("rng", rng)

    n = pts.shape[0]
    sample = pts[rng.integers(0, n, size=(n_hypotheses, 3))]  # (Hy, 3, 3)
    cross = np.cross(sample[:, 1] - sample[:, 0], sample[:, 2] - sample[:, 0])
    length = np.linalg.norm(cross, axis=-1)
    scale = np.max(np.ptp(pts, axis=0)) ** 2
    ok = length > 1e-9 * scale
    if not np.any(ok):
        raise ValueError("points: every RANSAC sample is degenerate (are the points collinear?)")
    normals = cross[ok] / length[ok, None]
    offsets = -np.sum(normals * sample[ok, 0], axis=-1)
    subset = pts[rng.choice(n, size=min(n_score, n), replace=False)]
    residual = subset @ normals.T + offsets  # (n_score, Hy)
    cost = np.minimum(residual**2, float(inlier_mm) ** 2).sum(axis=0)
    best = int(np.argmin(cost))
    plane = Plane(normals[best], offsets[best])

    for _ in range(refits):
        inliers = np.abs(_signed_distance(pts, plane)) < inlier_mm
        plane = _tls_plane(pts[inliers])
    rms = float(np.sqrt(np.mean(_signed_distance(pts[inliers], plane) ** 2)))
    return PlaneFit(plane, inliers, rms)


def fit_table_plane(
    depth: ArrayLike,
    K: ArrayLike,
    **kwargs: Any,
) -> PlaneFit:
    """Fit the table plane to a depth image (paper 003, sec. 5.2.1).

    Back-projects the valid pixels (:func:`backproject_depth`) and calls :func:`fit_plane`
    with ``kwargs`` (``inlier_mm``, ``n_hypotheses``, ``n_score``, ``refits``, ``rng``).

    Returns:
        :class:`PlaneFit` whose ``inliers`` is an ``(H, W)`` mask (False at missing pixels).
    """
    points, valid = backproject_depth(depth, K)
    if np.count_nonzero(valid) < 3:
        raise ValueError("depth: fewer than 3 valid pixels")
    fit = fit_plane(points[valid], **kwargs)
    inliers = np.zeros(valid.shape, bool)
    inliers[valid] = fit.inliers
    return fit._replace(inliers=inliers)


def height_above_plane(depth: ArrayLike, K: ArrayLike, plane: Plane) -> Float[np.ndarray, "H W"]:
    """Signed height (mm) of every pixel's point above ``plane``, positive towards the camera.

    Returns:
        ``(H, W)`` float32, NaN at missing pixels.
    """
    normal, offset = _plane_arg(plane)
    points, _ = backproject_depth(depth, K)
    return (points @ normal.astype(np.float32) + np.float32(offset)).astype(np.float32)


def foreground_mask(
    depth: ArrayLike,
    K: ArrayLike,
    plane: Plane,
    min_height_mm: float = DEFAULT_MIN_HEIGHT_MM,
) -> Bool[np.ndarray, "H W"]:
    """Valid pixels more than ``min_height_mm`` above ``plane`` (towards the camera).

    Everything else (the table, anything below it, missing depth) is background: sec. 5.2.1's
    plane removal and sec. 5.2.2's depth threshold in one test.
    """
    check_positive("min_height_mm", min_height_mm)
    with np.errstate(invalid="ignore"):
        return height_above_plane(depth, K, plane) > min_height_mm


def mask_left_region(mask: ArrayLike, fraction: float) -> Bool[np.ndarray, "... H W"]:
    """A copy of ``mask`` (``(..., H, W)`` bool) with its left-most ``round(fraction * W)``
    columns set False (sec. 5.2.1: that region "frequently contains distracting objects").

    Args:
        mask: ``(..., H, W)`` bool.
        fraction: share of the image width to clear, in ``[0, 1]``.
    """
    mask = np.array(check_array("mask", mask, (..., None, None), dtype="bool"))
    check_probability("fraction", fraction)
    mask[..., : int(round(float(fraction) * mask.shape[-1]))] = False
    return mask
