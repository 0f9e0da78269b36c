"""Camera placement for the test world: look-at poses, intrinsics from a field of view, rings.

Cameras follow :mod:`jaxpose.core.cameras`: world -> camera ``X_c = R X + t``, camera axes x
right, y down, z forward (the optical axis), pixels ``x ~ K X_c``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxpose._checks import check_array, check_int, check_positive
from jaxpose.core.cameras import PerspectiveCamera

__all__ = ["look_at", "intrinsics_from_fov", "look_at_camera", "ring_rig"]


def look_at(eye: Any, target: Any, up: Any = (0.0, 1.0, 0.0)) -> tuple[np.ndarray, np.ndarray]:
    """World -> camera rotation ``R`` ``(3, 3)`` and translation ``t`` ``(3,)`` of a camera at
    ``eye`` looking at ``target`` (metres) with the world ``up`` direction pointing up in the
    image (image y runs down)."""
    eye = np.asarray(check_array("eye", eye, (3,), finite=True), np.float64)
    target = np.asarray(check_array("target", target, (3,), finite=True), np.float64)
    up = np.asarray(check_array("up", up, (3,), finite=True), np.float64)
    forward = target - eye
    if np.linalg.norm(forward) < 1e-9:
        raise ValueError("target: must differ from eye")
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-9:
        raise ValueError("up: must not be parallel to the viewing direction")
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rotation = np.stack([right, down, forward])
    return rotation, -rotation @ eye


def intrinsics_from_fov(image_size: tuple[int, int], horizontal_fov_deg: float) -> np.ndarray:
    """``K`` ``(3, 3)`` with square pixels, the principal point at the image centre (pixel
    centres at integer coordinates) and the given horizontal field of view (degrees)."""
    if len(image_size) != 2:
        raise ValueError(f"image_size: expected (H, W), got {image_size!r}")
    height = check_int("image_size[0]", image_size[0], minimum=1)
    width = check_int("image_size[1]", image_size[1], minimum=1)
    fov = check_positive("horizontal_fov_deg", horizontal_fov_deg)
    if fov >= 180:
        raise ValueError(f"horizontal_fov_deg: expected < 180, got {fov}")
    focal = 0.5 * width / np.tan(np.radians(fov) / 2)
    return np.array([[focal, 0, (width - 1) / 2], [0, focal, (height - 1) / 2], [0, 0, 1.0]])


def look_at_camera(K: Any, eye: Any, target: Any, up: Any = (0.0, 1.0, 0.0)) -> PerspectiveCamera:
    """A :class:`PerspectiveCamera` with intrinsics ``K`` at ``eye`` looking at ``target``."""
    rotation, translation = look_at(eye, target, up)
    return PerspectiveCamera(np.asarray(K, np.float64), rotation, translation)


def ring_rig(
    K: Any,
    centre: Any,
    radius: float,
    height: float,
    n_views: int,
    *,
    start_azimuth_deg: float = 45.0,
    target_height: float | None = None,
) -> list[PerspectiveCamera]:
    """``n_views`` cameras evenly spaced on a horizontal circle around a subject (Y up).

    Args:
        K: ``(3, 3)`` intrinsics shared by the cameras.
        centre: ``(3,)`` the subject's centre; its y is ignored for the camera height.
        radius: camera distance from the vertical axis through ``centre`` (metres).
        height: camera height above y = 0 (metres).
        n_views: number of cameras (e.g. 4 around the subject as in paper 002).
        start_azimuth_deg: azimuth of the first camera, measured from +Z towards +X.
        target_height: height of the point looked at (default: the centre's y).
    """
    centre = np.asarray(check_array("centre", centre, (3,), finite=True), np.float64)
    radius = check_positive("radius", radius)
    n_views = check_int("n_views", n_views, minimum=1)
    target = centre.copy()
    if target_height is not None:
        target[1] = float(target_height)
    cameras = []
    for k in range(n_views):
        azimuth = np.radians(start_azimuth_deg + 360.0 * k / n_views)
        eye = centre + radius * np.array([np.sin(azimuth), 0.0, np.cos(azimuth)])
        eye[1] = float(height)
        cameras.append(look_at_camera(K, eye, target))
    return cameras
