"""Cameras: scaled orthographic and pinhole projection, back-projection to viewing rays.

**Cameras** map world points (scene units, e.g. mm) to pixels. Orthographic (papers 000 sec.
5, 001 sec. 2.1): ``u = s (R X)[:2] + t``. Perspective (the calibrated views of paper 002):
``x ~ K (R X + t)``, i.e. ``P = K [R | t]``; camera frame ``X_c = R X + t`` with ``+z``
looking forward (the depth). Rotation matrices act on column vectors; every method broadcasts
over leading batch dimensions.

Bad input (wrong trailing dimensions, NaN, non-rotation matrices, singular intrinsics,
non-positive scales) raises ``ValueError`` naming the argument before any compiled code runs;
value checks are skipped for traced arguments (inside a user's jit/vmap).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, is_concrete
from jaxpose.core import _geometry_checks as chk

__all__ = ["Rays", "OrthographicCamera", "PerspectiveCamera"]


class Rays(NamedTuple):
    """Back-projected viewing rays ``X(lam) = origins + lam * directions`` in world coordinates.

    Attributes:
        origins: ``(..., 3)`` ray origins (the camera centre for a perspective camera, the point
            of depth 0 in the camera frame for an orthographic one), world units.
        directions: ``(..., 3)`` unit directions pointing into the scene (increasing depth).
    """

    origins: Float[Array, "... 3"]
    directions: Float[Array, "... 3"]


# ----------------------------------------------------------------------------- cameras


def _matvec(m: Float[Array, "... i j"], v: Float[Array, "... j"]) -> Float[Array, "... i"]:
    return (m @ v[..., None])[..., 0]


def _mat_t_vec(m: Float[Array, "... i j"], v: Float[Array, "... i"]) -> Float[Array, "... j"]:
    return (jnp.swapaxes(m, -1, -2) @ v[..., None])[..., 0]


class OrthographicCamera(eqx.Module):
    """Scaled orthographic camera ``u = s (R X)[:2] + t`` (papers 000 sec. 5, 001 sec. 2.1).

    Attributes:
        scale: ``(*batch,)`` positive scale ``s``, pixels per world unit.
        R: ``(*batch, 3, 3)`` world-to-camera rotation; camera ``+z`` is the viewing direction.
        t: ``(*batch, 2)`` image translation, pixels.
    """

    scale: Float[Array, "*batch"]
    R: Float[Array, "*batch 3 3"]
    t: Float[Array, "*batch 2"]

    def __init__(self, scale: ArrayLike, R: ArrayLike, t: ArrayLike):
        """Validate: ``scale > 0``, ``R`` a proper rotation, equal leading batch shapes."""
        scale = check_array("scale", scale)
        R = chk.rotation_arg("R", R)
        t = check_array("t", t, (..., 2))
        if is_concrete(scale) and not np.all(chk.host(scale) > 0):
            raise ValueError("scale: expected positive values")
        chk.same_batch(("scale", "R", "t"), (scale.shape, R.shape[:-2], t.shape[:-1]))
        self.scale, self.R, self.t = scale, R, t

    def to_camera(self, points: ArrayLike) -> Float[Array, "... 3"]:
        """Camera-frame coordinates ``R X`` (world units) of world points ``(..., 3)``."""
        return _matvec(self.R, check_array("points", points, (..., 3)))

    def depth(self, points: ArrayLike) -> Float[Array, " ..."]:
        """Depth ``(R X)_z`` along the viewing direction (world units) of points ``(..., 3)``."""
        return self.to_camera(points)[..., 2]

    def project(self, points: ArrayLike) -> Float[Array, "... 2"]:
        """Pixels ``(..., 2)`` of world points ``(..., 3)``."""
        return self.scale[..., None] * self.to_camera(points)[..., :2] + self.t

    def backproject(self, pixels: ArrayLike) -> Rays:
        """Rays (world frame) of pixels ``(..., 2)``: all parallel to the viewing direction,
        starting at depth 0."""
        pixels = check_array("pixels", pixels, (..., 2))
        xy = (pixels - self.t) / self.scale[..., None]
        origins = _mat_t_vec(self.R, jnp.concatenate([xy, jnp.zeros_like(xy[..., :1])], -1))
        return Rays(origins, jnp.broadcast_to(self.R[..., 2, :], origins.shape))


@partial(jax.jit, inline=True)
def _rq(m: Float[Array, "... 3 3"]) -> tuple[Float[Array, "... 3 3"], Float[Array, "... 3 3"]]:
    """``m = K R``: ``K`` upper triangular with positive diagonal, ``R`` orthogonal.

    From the QR decomposition of ``(J m)^T`` with ``J`` the reversal permutation:
    ``(J m)^T = Q U`` gives ``m = (J U^T J)(J Q^T)``.
    """
    flip = jnp.eye(3, dtype=m.dtype)[::-1]
    q, u = jnp.linalg.qr(jnp.swapaxes(flip @ m, -1, -2))
    k = flip @ jnp.swapaxes(u, -1, -2) @ flip
    r = flip @ jnp.swapaxes(q, -1, -2)
    d = jnp.where(jnp.diagonal(k, axis1=-2, axis2=-1) < 0, -1.0, 1.0)
    return k * d[..., None, :], d[..., :, None] * r


@partial(jax.jit, inline=True)
def _decompose_projection(p: Float[Array, "... 3 4"]) -> tuple[Array, Array, Array]:
    """``P ~ K [R | t]`` with ``K[2, 2] = 1``, positive focal lengths and ``det R = +1``.

    ``P`` is homogeneous: its sign is chosen so that ``det P[:, :3] > 0``, then the RQ
    decomposition of the left block gives ``K`` (up to scale) and ``R``, and
    ``t = K^-1 P[:, 3]``.
    """
    sign = jnp.sign(jnp.linalg.det(p[..., :3]))[..., None, None]
    p = sign * p
    k, r = _rq(p[..., :3])
    t = _matvec(jnp.linalg.inv(k), p[..., 3])
    return k / k[..., 2:3, 2:3], r, t


class PerspectiveCamera(eqx.Module):
    """Pinhole camera ``x ~ K (R X + t)`` (the calibrated views of paper 002, sec. 2).

    Attributes:
        K: ``(*batch, 3, 3)`` nonsingular intrinsics (pixels), usually upper triangular.
        R: ``(*batch, 3, 3)`` world-to-camera rotation.
        t: ``(*batch, 3)`` world-to-camera translation (world units); the centre is ``-R^T t``.
    """

    K: Float[Array, "*batch 3 3"]
    R: Float[Array, "*batch 3 3"]
    t: Float[Array, "*batch 3"]

    def __init__(self, K: ArrayLike, R: ArrayLike, t: ArrayLike):
        """Validate: ``K`` nonsingular, ``R`` a proper rotation, equal leading batch shapes."""
        K = check_array("K", K, (..., 3, 3))
        chk.require_nonsingular("K", chk.host(K), "nonsingular intrinsics")
        R = chk.rotation_arg("R", R)
        t = check_array("t", t, (..., 3))
        chk.same_batch(("K", "R", "t"), (K.shape[:-2], R.shape[:-2], t.shape[:-1]))
        self.K, self.R, self.t = K, R, t

    @staticmethod
    def from_projection_matrix(P: ArrayLike) -> PerspectiveCamera:
        """Decompose ``(..., 3, 4)`` projection matrices into ``K`` (``K[2, 2] = 1``, positive
        diagonal), a proper rotation ``R`` and ``t`` by RQ decomposition.

        ``P`` and ``-P`` (any nonzero scale) give the same camera. Raises ``ValueError`` unless
        ``P`` has rank 3 with a nonsingular left 3x3 block (a finite camera).
        """
        P = check_array("P", P, (..., 3, 4))
        chk.require_nonsingular(
            "P",
            chk.host(P)[..., :3],
            "a rank-3 projection matrix with a nonsingular left 3x3 block",
        )
        return PerspectiveCamera(*_decompose_projection(P))

    def projection_matrix(self) -> Float[Array, "... 3 4"]:
        """``P = K [R | t]``, ``(..., 3, 4)``."""
        return self.K @ jnp.concatenate([self.R, self.t[..., None]], axis=-1)

    def center(self) -> Float[Array, "... 3"]:
        """Camera centre ``-R^T t`` in world coordinates."""
        return -_mat_t_vec(self.R, self.t)

    def to_camera(self, points: ArrayLike) -> Float[Array, "... 3"]:
        """Camera-frame coordinates ``R X + t`` of world points ``(..., 3)``."""
        return _matvec(self.R, check_array("points", points, (..., 3))) + self.t

    def depth(self, points: ArrayLike) -> Float[Array, " ..."]:
        """Depth ``(R X + t)_z`` (world units; positive in front of the camera)."""
        return self.to_camera(points)[..., 2]

    def project(self, points: ArrayLike) -> Float[Array, "... 2"]:
        """Pixels ``(..., 2)`` of world points ``(..., 3)`` (inhomogeneous ``K (R X + t)``).

        Points at depth 0 map to inf; check :meth:`depth` for points behind the camera.
        """
        x = _matvec(self.K, self.to_camera(points))
        return x[..., :2] / x[..., 2:]

    def backproject(self, pixels: ArrayLike) -> Rays:
        """Viewing rays (world frame) through pixels ``(..., 2)``: origin the camera centre,
        unit directions ``R^T K^-1 (u, v, 1)`` oriented towards positive depth."""
        pixels = check_array("pixels", pixels, (..., 2))
        homo = jnp.concatenate([pixels, jnp.ones_like(pixels[..., :1])], axis=-1)
        d_cam = _matvec(jnp.linalg.inv(self.K), homo)
        d_cam = d_cam * jnp.where(d_cam[..., 2:] < 0, -1.0, 1.0)
        d = _mat_t_vec(self.R, d_cam)
        d = d / jnp.linalg.norm(d, axis=-1, keepdims=True)
        return Rays(jnp.broadcast_to(self.center(), d.shape), d)
