"""Soft templates of a sub-part seen from the overhead camera (paper 003 sec. 4.1.1, 4.2.2).

Paper 003 scores a state hypothesis by rendering a template ``T`` of each sub-part in a
canonical pose ``p_c`` and registering it to the image with a planar rigid motion in pixel
coordinates (eq. 7). The camera looks straight down from ``camera_height_mm`` above the table,
so only the top faces of the bricks are visible and a sub-part lying flat on the table renders
as a set of rectangles, one per visible top face. This module takes those faces as arrays (a
``boxes`` NamedTuple with the fields of :class:`jaxpose.assembly.boxes.BlockBoxes`) and the
camera as numbers: it knows nothing of blocks, states or the rig (DESIGN.md, "Layers").

**Projection.** A point ``(x, y)`` (mm, sub-part frame, origin on the optical axis) of a top
face at height ``h`` (mm above the table) projects to the template-pixel offset
``(u, v) = s (x, -y)`` with ``s = focal_px / (camera_height_mm - h)`` px/mm: ``u`` to the right
(image columns), ``v`` down (image rows); the camera is turned 180 degrees about x, which
mirrors y. A brick turned by ``k`` quarter turns counter-clockwise on the table therefore
appears turned clockwise in the image. Studs, side faces and lens distortion are left out.

**Soft rasterisation.** A top face covers a pixel with the smooth coverage
``a = sigmoid((hx - |qx|) / e) * sigmoid((hy - |qy|) / e)``, where ``q`` is the pixel's
position in the face's frame and ``(hx, hy)`` the face's half sizes, both in mm on the face's
plane, and ``e`` is ``softness_px`` pixels expressed in mm there. The integral of ``a`` over
the plane is ``4 hx hy`` up to ``O(e exp(-h/e))``, so the soft area equals the projected area.
Faces are composited front to back by height (a soft z-order: the highest face wins where
faces overlap, with transmittance ``prod(1 - a)`` of the faces above),

    value = sum_b a_b prod_{k above b} (1 - a_k) v_b,   alpha = 1 - prod_b (1 - a_b),

over a zero background (the pre-processed image of sec. 5.2 has background set to zero). The
RGB template carries the block colour ``v_b`` (sec. 5.3.1), the depth template the face's
height above the table in mm. Everything is pure JAX and differentiable in the pose.

Public API: ``Template``, ``render_template``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxpose._checks import check_array, check_int, check_positive, host_values

__all__ = ["Template", "render_template"]

_BOX_FIELDS = {
    "centre_mm": ("B", 2),
    "half_size_mm": ("B", 2),
    "angle": ("B",),
    "top_mm": ("B",),
    "colour": ("B", 3),
}


class Template(NamedTuple):
    """A rendered template on an ``(H, W)`` pixel grid.

    Attributes:
        rgb: ``(H, W, 3)`` premultiplied colour in [0, 1] over a black background.
        depth: ``(H, W)`` premultiplied height above the table, mm (0 on the background).
        alpha: ``(H, W)`` soft coverage in [0, 1].
    """

    rgb: Float[Array, "H W 3"]
    depth: Float[Array, "H W"]
    alpha: Float[Array, "H W"]


def _check_boxes(boxes: Any) -> Any:
    """``boxes`` (a NamedTuple with the fields of ``BlockBoxes``) with its arrays checked."""
    if not hasattr(boxes, "_replace") or not all(
        hasattr(boxes, k) for k in (*_BOX_FIELDS, "present")
    ):
        raise ValueError(
            f"boxes: expected a BlockBoxes-like NamedTuple with fields "
            f"{(*_BOX_FIELDS, 'present')}, got {type(boxes).__name__}"
        )
    dims: dict[str, int] = {}
    checked = {
        k: check_array(f"boxes.{k}", getattr(boxes, k), s, dims=dims)
        for k, s in _BOX_FIELDS.items()
    }
    present = check_array("boxes.present", boxes.present, ("B",), dims=dims, dtype="bool")
    half = host_values(checked["half_size_mm"])
    if half is not None and np.any(half <= 0):
        raise ValueError("boxes.half_size_mm: expected positive half sizes")
    return boxes._replace(**checked, present=present)


def _scale(boxes: Any, focal_px, camera_height_mm) -> Float[Array, " B"]:
    """Pixels per mm on each top face's plane."""
    return focal_px / (camera_height_mm - boxes.top_mm)


@jax.jit
def _render(boxes, pixels, pose, focal_px, camera_height_mm, softness_px, origin):
    """Soft render at image ``pixels (..., 2)`` (x, y); see the module docstring."""
    cos, sin = jnp.cos(pose[0]), jnp.sin(pose[0])
    d = pixels - pose[1:]
    # Template offset u = R(theta)^T (p - tau) + origin (origin: the template frame's centre).
    u = jnp.stack([cos * d[..., 0] + sin * d[..., 1], -sin * d[..., 0] + cos * d[..., 1]], -1)
    u = u + origin
    s = _scale(boxes, focal_px, camera_height_mm)  # (B,)
    # Point on each face's plane, sub-part frame mm (v points down the image, y up the table).
    x = u[..., None, 0] / s - boxes.centre_mm[:, 0]
    y = -u[..., None, 1] / s - boxes.centre_mm[:, 1]
    ca, sa = jnp.cos(boxes.angle), jnp.sin(boxes.angle)
    qx = ca * x + sa * y
    qy = -sa * x + ca * y
    soft = softness_px / s
    cover = jax.nn.sigmoid((boxes.half_size_mm[:, 0] - jnp.abs(qx)) / soft) * jax.nn.sigmoid(
        (boxes.half_size_mm[:, 1] - jnp.abs(qy)) / soft
    )
    cover = jnp.where(boxes.present, cover, 0.0)  # (..., B)
    order = jnp.argsort(-jnp.where(boxes.present, boxes.top_mm, -jnp.inf))  # highest first
    cover = cover[..., order]
    above = jnp.cumprod(1 - cover, axis=-1)
    transmit = jnp.concatenate([jnp.ones_like(above[..., :1]), above[..., :-1]], axis=-1)
    weight = cover * transmit  # (..., B): visible fraction of each face
    rgb = weight @ boxes.colour[order]
    depth = weight @ boxes.top_mm[order]
    return Template(rgb, depth, 1 - above[..., -1])


def render_template(
    boxes: Any,
    shape: tuple[int, int],
    pose: Any = None,
    *,
    focal_px: float,
    camera_height_mm: float,
    origin_px: Any = None,
    softness_px: float = 0.5,
) -> Template:
    """Soft-render a sub-part's RGB, depth and alpha templates (paper 003 sec. 4.1.1).

    Args:
        boxes: the sub-part's top faces, a NamedTuple with the array fields of
            :class:`jaxpose.assembly.boxes.BlockBoxes` (sub-part frame, mm).
        shape: ``(H, W)`` of the pixel grid (pixel centres at integer coordinates).
        pose: ``(3,)`` planar rigid motion ``(theta [rad], tx [px], ty [px])`` of paper 003
            eq. 7: template offset ``u`` lands at image pixel ``R(theta) u + tau`` (``theta``
            turns from the +x column axis towards the +y row axis). Default: the canonical
            pose, ``theta = 0`` and the template origin at the grid centre.
        focal_px: camera focal length, px; camera_height_mm: camera above the table, mm (the
            rig's are in :mod:`jaxpose.assembly.rig`).
        origin_px: ``(2,)`` template origin, px from the projection of the sub-part frame's
            origin (registration passes :func:`jaxpose.assembly.boxes.footprint_centroid_px`);
            default ``(0, 0)``.
        softness_px: width of the sigmoid edge, px.

    Returns:
        A :class:`Template`; differentiable in ``pose`` (and the box geometry).

    Raises:
        ValueError: naming the argument, for bad boxes, a shape not two positive integers, a
            pose not of shape (3,) or not finite, an origin not of shape (2,), non-positive
            scalars, or a face at or above the camera.
    """
    boxes = _check_boxes(boxes)
    if not isinstance(shape, tuple | list) or len(shape) != 2:
        raise ValueError(f"shape: expected (H, W), got {shape!r}")
    height, width = (check_int(f"shape[{i}]", n, minimum=1) for i, n in enumerate(shape))
    check_positive("focal_px", focal_px)
    check_positive("camera_height_mm", camera_height_mm)
    check_positive("softness_px", softness_px)
    top = host_values(boxes.top_mm)
    if top is not None and np.any(top >= camera_height_mm):
        raise ValueError(
            f"boxes.top_mm: faces must lie below the camera "
            f"({camera_height_mm} mm), got max {top.max()}"
        )
    if pose is None:
        pose = jnp.array([0.0, (width - 1) / 2, (height - 1) / 2])
    pose = check_array("pose", pose, (3,))
    origin = jnp.zeros(2) if origin_px is None else check_array("origin_px", origin_px, (2,))
    rows, cols = jnp.mgrid[0:height, 0:width]
    pixels = jnp.stack([cols, rows], -1).astype(pose.dtype)
    return _render(
        boxes, pixels, pose, float(focal_px), float(camera_height_mm), float(softness_px), origin
    )
