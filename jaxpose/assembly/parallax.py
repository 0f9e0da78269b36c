"""Parallax of multi-level sub-parts in the overhead view (an extension of paper 003 eq. 7).

Eq. 7 places a sub-part's canonical template (:func:`jaxpose.render.render_template`, the
sub-part frame's origin on the optical axis) in the image by one planar rigid motion
``(R, tau)`` in pixel coordinates. That is exact for faces at one height only: the camera is a
pinhole ``H`` = 606 mm above the table, so a face point at height ``h`` and table position
``Q`` (mm from the optical axis) projects to ``c + f Q / (H - h)`` (``c`` the principal point),
and away from the axis the levels of a tower drift apart. A brick 77 mm up (four levels), 250 mm
from the axis, lands ~10 px farther out than the planar motion of the canonical template puts
it; the depth registration then explains the frame better with a wrong state (the top brick one
stud off, ``benchmarks/assembly/parsing.py``'s Table 1 diagnosis).

**Exact layered motion.** Split the template into height layers ``l`` (the faces at height
``h_l``; soft renders ``V_l``, premultiplied colour or height, and ``A_l``, alpha, on the
template grid, all with the template origin ``o`` of the canonical template: the footprint
centroid, :func:`jaxpose.assembly.boxes.footprint_centroid_px`). Let ``tau`` be where the template
origin lands at the reference height ``h_ref`` (the visible-area mean height of the faces, so
that ``tau`` stays where the canonical template's registration puts it). With the sub-part
frame's origin at table position ``P`` and the template offset of a face point
``u = s_l X - o`` (``s_l = f / (H - h_l)`` px/mm), the point lands at
``c + s_l (P + R X) = R u + tau + k_l (tau - c - R o)``, where

    k_l = (H - h_ref) / (H - h_l) - 1

(positive above the reference height, negative below; ``k = 0`` for a one-level sub-part, and
the shift vanishes where ``tau - R o`` is the principal point). On the residual grid of eq. 7,
``x(u) = R u + tau``, the model is therefore the front-to-back composite of the layers, each
sampled where its own motion puts it (highest layer first):

    M(u) = sum_l V_l(u - d_l) prod_{m above l} (1 - A_m(u - d_m)),
    d_l = R^T k_l (tau - c - R o),

and the residual is ``r(u) = w(x) (I(x) - M(u))`` as in eq. 7
(:func:`jaxpose.assembly.residuals.layered_residuals`). At ``d = 0`` the composite is
the canonical template (the layers partition its faces and the soft z-order of
:mod:`jaxpose.render.templates` composites faces in the same order), so one-level sub-parts
register exactly as before. Hidden side faces and lens distortion stay out of the model.

Public API: ``ParallaxLayers``, ``layer_heights``, ``parallax_margin_px``, ``render_layers``,
``parallax_model``, ``check_layers``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxpose._checks import check_array, check_choice, check_int
from jaxpose.assembly.boxes import BlockBoxes, footprint_centroid_px
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.kernels.bilinear import bilinear_sample
from jaxpose.render.templates import render_template

__all__ = [
    "ParallaxLayers",
    "layer_heights",
    "parallax_margin_px",
    "render_layers",
    "parallax_model",
    "check_layers",
]


class ParallaxLayers(NamedTuple):
    """Height layers of ``T`` templates for :func:`parallax_model`.

    Attributes:
        layers: ``(T, L, S, S, C + 1)`` per layer (highest first) its premultiplied value
            (``C`` channels) and alpha on the template grid; padding layers are zero.
        factors: ``(T, L)`` shift factors ``k_l`` (module docstring), 0 for padding layers.
        origin: ``(T, 2)`` template origin ``o`` in px from the projection of the sub-part
            frame's origin (:func:`jaxpose.assembly.boxes.footprint_centroid_px`).
    """

    layers: Float[Array, "T L S S C1"]
    factors: Float[Array, "T L"]
    origin: Float[Array, "T 2"]


def layer_heights(boxes: BlockBoxes) -> np.ndarray:
    """The distinct top-face heights (mm) of ``boxes``' present faces, highest first."""
    if not isinstance(boxes, BlockBoxes):
        raise ValueError(f"boxes: expected a BlockBoxes, got {type(boxes).__name__}")
    top = np.asarray(boxes.top_mm, np.float64)[np.asarray(boxes.present)]
    return np.unique(top)[::-1]


def _factors(heights: np.ndarray, areas: np.ndarray, camera_height_mm: float) -> np.ndarray:
    """``k_l`` of the module docstring from layer heights and visible areas."""
    reference = float(np.sum(areas * heights) / np.sum(areas)) if np.sum(areas) > 0 else 0.0
    return (camera_height_mm - reference) / (camera_height_mm - heights) - 1.0


def parallax_margin_px(
    boxes: BlockBoxes, reach_px: float, camera_height_mm: float = CAMERA_HEIGHT_MM
) -> int:
    """Grid margin (px) that holds every layer's shift ``d_l`` when ``|tau - c - R o|`` is at
    most ``reach_px`` (e.g. the largest distance of an image pixel from the principal point
    plus ``|o|``): ``ceil(max_l |k_l| reach_px)`` with the reference height bounded by the
    lowest and highest layer (0 for one layer)."""
    heights = layer_heights(boxes)
    if len(heights) < 2:
        return 0
    spread = (camera_height_mm - heights[-1]) / (camera_height_mm - heights[0]) - 1.0
    return int(np.ceil(spread * float(reach_px)))


def render_layers(
    parts: Sequence[BlockBoxes],
    size: int,
    modality: str,
    *,
    num_layers: int | None = None,
    camera_height_mm: float = CAMERA_HEIGHT_MM,
) -> ParallaxLayers:
    """The height layers of ``parts``' canonical templates on ``size x size`` grids.

    Args:
        parts: the sub-parts (:func:`jaxpose.assembly.boxes.boxes_from_layout`).
        size: the grid side (the canonical template's, :func:`render_template` centred).
        modality: ``"rgb"`` (``C = 3``) or ``"depth"`` (``C = 1``, height in mm).
        num_layers: ``L``, at least the most layers of any part (default: exactly that).
        camera_height_mm: camera above the table, mm.

    Returns:
        A :class:`ParallaxLayers`; each part's layers composite (front to back, unshifted) to
        its canonical template.
    """
    check_choice("modality", modality, ("rgb", "depth"))
    size = check_int("size", size, minimum=1)
    if not parts:
        raise ValueError("parts: expected at least one BlockBoxes")
    heights = [layer_heights(boxes) for boxes in parts]
    most = max(len(h) for h in heights)
    num_layers = most if num_layers is None else check_int("num_layers", num_layers, minimum=most)
    centre = (size - 1) / 2
    layers, factors, origins = [], [], []
    for boxes, levels in zip(parts, heights, strict=True):
        origin = np.asarray(footprint_centroid_px(boxes), np.float64)
        pose = jnp.array([0.0, centre - origin[0], centre - origin[1]])
        stack, cover = [], np.ones((size, size))
        areas = []
        top = np.asarray(boxes.top_mm)
        for h in levels:
            level = boxes._replace(present=np.asarray(boxes.present) & (top == h))
            t = render_template(
                level, (size, size), pose, focal_px=FOCAL_PX, camera_height_mm=camera_height_mm
            )
            value = t.rgb if modality == "rgb" else t.depth[..., None]
            stack.append(jnp.concatenate([value, t.alpha[..., None]], -1))
            alpha = np.asarray(t.alpha, np.float64)
            areas.append(float(np.sum(cover * alpha)))
            cover = cover * (1.0 - alpha)
        pad = num_layers - len(levels)
        stack += [jnp.zeros_like(stack[0])] * pad
        layers.append(jnp.stack(stack))
        k = _factors(levels, np.array(areas), camera_height_mm)
        factors.append(np.concatenate([k, np.zeros(pad)]))
        origins.append(origin)
    dtype = layers[0].dtype
    return ParallaxLayers(
        jnp.stack(layers),
        jnp.asarray(np.array(factors), dtype),
        jnp.asarray(np.array(origins), dtype),
    )


def _composite(layers: Float[Array, "L N C1"]) -> Float[Array, "N C"]:
    """Front-to-back composite of sampled layers (highest first):
    ``sum_l V_l prod_{m < l} (1 - A_m)``."""
    alpha = layers[..., -1]
    transmit = jnp.cumprod(1.0 - alpha, axis=0)
    transmit = jnp.concatenate([jnp.ones_like(transmit[:1]), transmit[:-1]], axis=0)
    return jnp.sum(transmit[..., None] * layers[..., :-1], axis=0)


def parallax_model(
    pose: Float[Array, 3],
    layers: Float[Array, "L S S C1"],
    factors: Float[Array, " L"],
    origin: Float[Array, 2],
    principal: Float[Array, 2],
    offsets: Float[Array, "S2 2"],
) -> Float[Array, "S2 C"]:
    """The layered model ``M(u)`` (module docstring) at the grid ``offsets`` of eq. 7.

    Args:
        pose: ``(theta [rad], tx [px], ty [px])``, ``tau`` at the reference height.
        layers, factors, origin: one template's rows of :class:`ParallaxLayers`.
        principal: the principal point ``(x, y)``, px.
        offsets: ``(S*S, 2)`` template offsets ``u`` of the residual grid.
    """
    cos, sin = jnp.cos(pose[0]), jnp.sin(pose[0])
    rot = jnp.array([[cos, -sin], [sin, cos]])
    lever = pose[1:] - principal - rot @ origin  # tau - c - R o
    shifts = factors[:, None] * (lever @ rot)  # (L, 2): R^T k_l (tau - c - R o)
    centre = (layers.shape[1] - 1) / 2
    grid = offsets[None] - shifts[:, None] + centre  # (L, S2, 2) layer grid (x, y)
    sampled = jax.vmap(lambda layer, at: bilinear_sample(layer, at)[0])(layers, grid)
    return _composite(sampled)


def check_layers(parallax: ParallaxLayers, num_templates: int, channels: int) -> None:
    """Raise ``ValueError`` naming ``parallax`` unless it holds ``T`` templates of ``C``
    channels on square grids."""
    if not isinstance(parallax, ParallaxLayers):
        raise ValueError(
            f"parallax: expected ParallaxLayers or None, got {type(parallax).__name__}"
        )
    dims = {"T": num_templates, "C1": channels + 1}
    check_array("parallax.layers", parallax.layers, ("T", None, "S", "S", "C1"), dims=dims)
    dims["L"] = parallax.layers.shape[1]
    check_array("parallax.factors", parallax.factors, ("T", "L"), dims=dims)
    check_array("parallax.origin", parallax.origin, ("T", 2), dims=dims)
