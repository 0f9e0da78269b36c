"""Bilinear image sampling, differentiable in the sample coordinates.

The image is a function on a pixel grid whose pixel *centres* sit at integer coordinates: pixel
``image[r, c]`` is the value at row ``r``, column ``c``. Between centres the value is the bilinear
blend of the four surrounding pixels, so ``bilinear_sample(image, coords)`` agrees with
``scipy.ndimage.map_coordinates(image, [rows, cols], order=1, mode="nearest")``.

Samples outside the grid of centres (``x < 0``, ``x > W - 1``, ``y < 0`` or ``y > H - 1``) take
the value of the nearest border point (the coordinate is clamped, scipy's ``mode="nearest"``),
so values stay finite and continuous, and the returned ``valid`` mask marks them ``False`` for
callers that treat them otherwise (template registration, paper 003 eq. 7, takes them as bare
table). Along a clamped axis the derivative with respect to the coordinate is zero.

Used by template registration (paper 003 eq. 7: ``I(R x + tau)`` for template pixels ``x``).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Shaped

from jaxpose._checks import check_array, check_choice

__all__ = ["bilinear_sample"]


@jax.jit
def _bilinear_xy(image: Float[Array, "H W *C"], x: Float[Array, "*S"], y: Float[Array, "*S"]):
    height, width = image.shape[0], image.shape[1]
    valid = (x >= 0) & (x <= width - 1) & (y >= 0) & (y <= height - 1)
    xc = jnp.clip(x, 0, width - 1)
    yc = jnp.clip(y, 0, height - 1)
    x0 = jnp.clip(jnp.floor(xc), 0, width - 1)
    y0 = jnp.clip(jnp.floor(yc), 0, height - 1)
    fx = xc - x0
    fy = yc - y0
    c0 = jax.lax.stop_gradient(x0).astype(jnp.int32)
    r0 = jax.lax.stop_gradient(y0).astype(jnp.int32)
    c1 = jnp.minimum(c0 + 1, width - 1)
    r1 = jnp.minimum(r0 + 1, height - 1)
    # Broadcast the weights over trailing channel axes.
    extra = (None,) * (image.ndim - 2)
    fx = fx[(..., *extra)]
    fy = fy[(..., *extra)]
    top = image[r0, c0] * (1 - fx) + image[r0, c1] * fx
    bottom = image[r1, c0] * (1 - fx) + image[r1, c1] * fx
    return top * (1 - fy) + bottom * fy, valid


def bilinear_sample(
    image: Shaped[Array, "H W *C"],
    coords: Float[Array, "*S 2"],
    *,
    order: str = "xy",
) -> tuple[Float[Array, "*values"], Bool[Array, "*samples"]]:
    """Sample ``image`` bilinearly at real-valued pixel coordinates.

    Args:
        image: ``(H, W)`` grey or ``(H, W, C)`` multi-channel image; pixel centres at integer
            coordinates (``image[r, c]`` is the value at row ``r``, column ``c``), ``H, W >= 1``.
        coords: ``(..., 2)`` sample positions in pixels. With ``order="xy"`` (default) the last
            axis is ``(x, y) = (column, row)``; with ``order="rc"`` it is ``(row, column)``.
        order: ``"xy"`` or ``"rc"``, the meaning of ``coords[..., 0]`` and ``coords[..., 1]``.

    Returns:
        ``(values, valid)``: ``values`` has shape ``(...)`` for a grey image and ``(..., C)`` for
        a multi-channel one (dtype float); samples outside ``[0, W-1] x [0, H-1]`` take the
        nearest border value and have ``valid == False``. Differentiable in ``coords`` (and in
        ``image``); at integer coordinates the derivative is the one-sided one from above.

    Raises:
        ValueError: if ``image`` is not 2-D or 3-D, ``coords`` does not end in 2, either holds
            NaN/inf, or ``order`` is unknown.
    """
    check_choice("order", order, ("xy", "rc"))
    image = check_array("image", image)
    if image.ndim not in (2, 3):
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {tuple(image.shape)}")
    coords = check_array("coords", coords, (..., 2), allow_empty=True)
    coords = coords.astype(jnp.result_type(image.dtype, coords.dtype))
    first, second = coords[..., 0], coords[..., 1]
    x, y = (first, second) if order == "xy" else (second, first)
    return _bilinear_xy(image, x, y)
