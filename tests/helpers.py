"""Shared test problems and independent references for the test suite.

Tests import only ``jaxpose`` and this module, never ``benchmarks/``. pytest puts ``tests/`` on
``sys.path`` (``pythonpath = ["tests"]`` in pyproject.toml), so a test module imports it as
``from helpers import warp_residuals_reference``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["bilinear_reference", "warp_residuals_reference"]


def bilinear_reference(channel: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``channel (H, W)`` sampled at column ``x`` and row ``y`` (pixel centres at integers) by
    explicit bilinear weights in float64; points outside ``[0, W-1] x [0, H-1]`` are clamped
    to the border (callers mask them)."""
    channel = np.asarray(channel, np.float64)
    h, w = channel.shape
    x = np.clip(np.asarray(x, np.float64), 0, w - 1)
    y = np.clip(np.asarray(y, np.float64), 0, h - 1)
    x0 = np.minimum(np.floor(x).astype(int), w - 2)
    y0 = np.minimum(np.floor(y).astype(int), h - 2)
    fx, fy = x - x0, y - y0
    top = (1 - fx) * channel[y0, x0] + fx * channel[y0, x0 + 1]
    bottom = (1 - fx) * channel[y0 + 1, x0] + fx * channel[y0 + 1, x0 + 1]
    return (1 - fy) * top + fy * bottom


def warp_residuals_reference(params, image, present, template, offsets) -> np.ndarray:
    """Paper 003 eq. 7 in plain numpy (float64), independent of the package's sampler: the
    template pixel at offset ``u`` lands at ``x = R(theta) u + tau``; the residual there is
    ``w(x) (I(x) - T(u))`` with ``w`` the bilinear ``present`` weight inside the image and the
    bare table outside it (image value 0, full weight).

    Args:
        params: ``(3,)`` pose ``(theta [rad], tx [px], ty [px])``.
        image: ``(H, W, C)`` observed image; present: ``(H, W)`` weight (1 = not occluded).
        template: ``(S2, C)`` flattened template; offsets: ``(S2, 2)`` offsets ``(u, v)`` px.

    Returns:
        ``(S2 * C,)`` residuals, row-major over (pixel, channel).
    """
    theta, tx, ty = np.asarray(params, np.float64)
    offsets = np.asarray(offsets, np.float64)
    rotation = np.array([[np.cos(theta), -np.sin(theta)], [np.sin(theta), np.cos(theta)]])
    x, y = (offsets @ rotation.T + [tx, ty]).T
    h, w = present.shape
    inside = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)
    weight = np.where(inside, bilinear_reference(present, x, y), 1.0)
    values = np.stack(
        [bilinear_reference(image[..., c], x, y) for c in range(image.shape[-1])], axis=-1
    )
    values[~inside] = 0.0
    return (weight[:, None] * (values - np.asarray(template, np.float64))).ravel()
