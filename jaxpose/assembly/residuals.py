"""Template grids and the residual of paper 003's registration (sec. 4.2.2 eq. 7).

**Residual (eq. 7).** A sub-part's template ``T`` (:func:`jaxpose.render.render_template`, in
its canonical pose: ``theta = 0``, footprint centroid at the centre of an ``S x S`` grid) is
placed in the image ``I`` by a planar rigid motion ``(theta, tx, ty)`` in pixel coordinates:
the template pixel at offset ``u`` from the grid centre lands on image pixel
``x = R(theta) u + tau``. The residual of template pixel ``u`` and channel ``c`` is

    r(u, c) = w(x) (I(x, c) - T(u, c)),

with ``I`` sampled bilinearly (``jaxpose.kernels.bilinear``) and ``w(x)`` the bilinearly
sampled indicator of *present* pixels: pixels classified as hands are missing data (sec.
5.3.2). The pre-processed image is zero on the background (sec. 5.2), as is the template around
the blocks, so block pixels of the image that the template leaves uncovered count against it.
Samples outside the image are bare table (``I = 0``, ``w = 1``): the overhead camera frames the
work surface (sec. 5.1.1), so an assembly lies in view, and a template slid off the image pays
for its blocks there as on the empty table. (With those samples missing instead, a sub-part
that the frame does not show could hide off the image for free: on the child set a removed
two-block sub-part was kept, parked past the top edge.) RGB is in [0, 1]; depth is the height
above the table in mm (0 on the background).

**Grids.** Templates are rendered in their canonical pose on square grids
(:func:`render_parts`): :func:`template_size_px` holds a set of parts at any rotation, and
:func:`grid_size_px` picks one side from the fixed :data:`GRID_LADDER` per sub-part, with room
for the parallax shifts of its layers (:mod:`jaxpose.assembly.parallax`), so that shapes recur
from frame to frame and the registration of a sub-part does not depend on its company.
:func:`layered_residuals` is eq. 7 with the layered model of :mod:`jaxpose.assembly.parallax`.

Public API: ``template_size_px``, ``GRID_LADDER``, ``grid_size_px``, ``render_parts``,
``template_offsets``, ``warp_residuals``, ``layered_residuals``.
"""

from __future__ import annotations

from collections.abc import Sequence

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxpose._checks import check_choice, check_int
from jaxpose.assembly.boxes import BlockBoxes, footprint_centroid_px
from jaxpose.assembly.parallax import (
    parallax_margin_px,
    parallax_model,
)
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.kernels.bilinear import bilinear_sample
from jaxpose.render.templates import render_template

__all__ = [
    "template_size_px",
    "GRID_LADDER",
    "grid_size_px",
    "render_parts",
    "template_offsets",
    "warp_residuals",
    "layered_residuals",
]


def template_size_px(
    parts: Sequence[BlockBoxes],
    *,
    margin_px: int = 4,
    multiple: int = 8,
    focal_px: float = FOCAL_PX,
    camera_height_mm: float = CAMERA_HEIGHT_MM,
) -> int:
    """Side ``S`` of a square grid that holds every part's template at any rotation.

    Twice the largest distance of a face corner from its part's footprint centroid, plus
    ``margin_px`` on each side, rounded up to a multiple of ``multiple`` (fewer distinct shapes,
    fewer compilations).
    """
    if not parts:
        raise ValueError("parts: expected at least one BlockBoxes")
    check_int("margin_px", margin_px, minimum=0)
    check_int("multiple", multiple, minimum=1)
    radius = 0.0
    for boxes in parts:
        centre = np.asarray(
            footprint_centroid_px(boxes, focal_px=focal_px, camera_height_mm=camera_height_mm)
        )
        s = focal_px / (camera_height_mm - np.asarray(boxes.top_mm))
        reach = np.hypot(*np.asarray(boxes.half_size_mm).T) * s
        uv = np.asarray(boxes.centre_mm) * np.array([1.0, -1.0]) * s[:, None]
        dist = np.linalg.norm(uv - centre, axis=1) + reach
        radius = max(radius, float(np.max(dist[np.asarray(boxes.present)])))
    size = 2 * (int(np.ceil(radius)) + margin_px) + 1
    return int(-(-size // multiple) * multiple)


GRID_LADDER = (24, 32, 48, 64, 96, 128, 192, 256)
"""Template grid sides (px) of :func:`grid_size_px`: few sizes, so the scorer's buckets (and
their compiled shapes) recur from frame to frame."""


def grid_size_px(boxes: BlockBoxes, reach_px: float = 0.0) -> int:
    """The smallest :data:`GRID_LADDER` side that holds ``boxes``' template at any rotation
    (:func:`template_size_px`), with room for the parallax shifts of its layers when the
    template origin may lie up to ``reach_px`` from the principal point
    (:func:`jaxpose.assembly.parallax.parallax_margin_px`; 0: no parallax); beyond the ladder,
    that size rounded up to a multiple of 64.

    The grid of a sub-part depends on the sub-part (and the camera) alone, so its registration
    (and every hypothesis score built from it) does not depend on which other hypotheses are
    scored.
    """
    if not isinstance(boxes, BlockBoxes):
        raise ValueError(f"boxes: expected a BlockBoxes, got {type(boxes).__name__}")
    size = template_size_px([boxes], margin_px=4 + parallax_margin_px(boxes, reach_px))
    return next((s for s in GRID_LADDER if s >= size), -(-size // 64) * 64)


def render_parts(parts: Sequence[BlockBoxes], size: int, modality: str) -> Float[Array, "T S S C"]:
    """The canonical templates of ``parts`` on ``size x size`` grids, stacked.

    ``modality`` ``"rgb"`` gives ``C = 3`` colours in [0, 1], ``"depth"`` ``C = 1`` heights in
    mm (:class:`jaxpose.render.Template`).
    """
    check_choice("modality", modality, ("rgb", "depth"))
    size = check_int("size", size, minimum=1)
    if not parts:
        raise ValueError("parts: expected at least one BlockBoxes")
    out = []
    for boxes in parts:
        t = render_template(
            boxes,
            (size, size),
            focal_px=FOCAL_PX,
            camera_height_mm=CAMERA_HEIGHT_MM,
            origin_px=footprint_centroid_px(boxes),
        )
        out.append(t.rgb if modality == "rgb" else t.depth[..., None])
    return jnp.stack(out)


def template_offsets(size: int) -> Float[Array, "S2 2"]:
    """``(size * size, 2)`` offsets ``(u, v)`` of the grid's pixels from its centre, row-major."""
    size = check_int("size", size, minimum=1)
    c = (size - 1) / 2
    rows, cols = jnp.mgrid[0:size, 0:size]
    return jnp.stack([cols.ravel() - c, rows.ravel() - c], -1).astype(float)


def _sample(pose, image, present, offsets):
    """Image values ``(S2, C)`` and present weights ``(S2,)`` at ``R(theta) u + tau``; outside
    the image, the bare table (value 0, present: module docstring)."""
    cos, sin = jnp.cos(pose[0]), jnp.sin(pose[0])
    x = cos * offsets[:, 0] - sin * offsets[:, 1] + pose[1]
    y = sin * offsets[:, 0] + cos * offsets[:, 1] + pose[2]
    coords = jnp.stack([x, y], -1)
    values, inside = bilinear_sample(image, coords)
    weight, _ = bilinear_sample(present, coords)
    return jnp.where(inside[:, None], values, 0.0), jnp.where(inside, weight, 1.0)


def warp_residuals(pose: Float[Array, 3], args: tuple) -> Float[Array, " S2C"]:
    """Residuals of eq. 7 (module docstring), flattened ``(S * S * C,)``.

    Args:
        pose: ``(theta [rad], tx [px], ty [px])``.
        args: ``(image (H, W, C), present (H, W) float in [0, 1], template (S*S, C),
            offsets (S*S, 2))`` (:func:`template_offsets`).
    """
    image, present, template, offsets = args
    values, weight = _sample(pose, image, present, offsets)
    return (weight[:, None] * (values - template)).ravel()


def layered_residuals(pose: Float[Array, 3], args: tuple) -> Float[Array, " S2C"]:
    """Residuals ``w(x) (I(x) - M(u))`` of eq. 7 with the layered parallax model ``M``
    (:func:`jaxpose.assembly.parallax.parallax_model`) in place of the template, flattened.

    Args:
        pose: ``(theta [rad], tx [px], ty [px])``, ``tau`` at the reference height.
        args: ``(image (H, W, C), present (H, W) float, layers (L, S, S, C + 1),
            factors (L,), origin (2,), principal_point (2,) (x, y) px, offsets (S*S, 2))``.
    """
    image, present, layers, factors, origin, principal, offsets = args
    values, weight = _sample(pose, image, present, offsets)
    model = parallax_model(pose, layers, factors, origin, principal, offsets)
    return (weight[:, None] * (values - model)).ravel()
