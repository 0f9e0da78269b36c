"""Rotations: quaternions, rotation vectors and Euler angles.

Conventions (shared by every system in jaxpose):

* **Quaternions** are ``(..., 4)`` arrays ``(w, x, y, z)`` (scalar first). Any nonzero
  quaternion is read as the rotation of ``q / |q|``; ``q`` and ``-q`` are the same rotation.
  The product ``quat_multiply(p, q)`` applies ``q`` first, then ``p`` (``R(pq) = R(p) R(q)``).
  Paper 000 (sec. 2) stores each part's orientation in the torso frame as such a quaternion.
* **Rotation vectors / tangents** are in radians; rotation matrices act on column vectors,
  ``x' = R x``. All functions broadcast over leading batch dimensions (numpy rules) and are
  jit-, vmap- and grad-friendly (Taylor branches keep gradients finite at zero rotation).
* **Euler angles** (paper 001 sec. 2.1 uses 19 of them; BVH files use orders such as ``ZXY``):
  a 3-letter order from ``EULER_ORDERS``, scipy's convention. Upper case is *intrinsic*
  (rotations about the moving body axes): ``"ZXY"`` with angles ``(a, b, c)`` is
  ``R = Rz(a) Rx(b) Ry(c)``. Lower case is *extrinsic* (fixed world axes, applied in the order
  written): ``"zxy"`` is ``R = Ry(c) Rx(b) Rz(a)``. A BVH channel list
  ``Zrotation Xrotation Yrotation`` is the intrinsic ``"ZXY"`` with the channel values in that
  order, in degrees (pass ``degrees=True``).

Bad input (wrong trailing dimensions, NaN, zero quaternions, non-rotation matrices,
unknown Euler orders) raises ``ValueError`` naming the argument before any compiled code runs;
value checks are skipped for traced arguments (inside a user's jit/vmap).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, check_choice, is_concrete
from jaxpose.core import _geometry_checks as chk
from jaxpose.core import _rotation_math as rm

__all__ = [
    "EULER_ORDERS",
    "AxisAngle",
    "quat_multiply",
    "quat_conjugate",
    "quat_normalize",
    "quat_canonical",
    "quat_rotate",
    "quat_to_matrix",
    "matrix_to_quat",
    "quat_from_axis_angle",
    "quat_to_axis_angle",
    "quat_exp",
    "quat_log",
    "quat_angle",
    "quat_mean",
    "euler_to_quat",
    "quat_to_euler",
    "euler_to_matrix",
    "matrix_to_euler",
]

_TAIT_BRYAN = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
_PROPER = ("xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
#: The 24 accepted Euler orders: 12 axis sequences, upper case intrinsic, lower case extrinsic.
EULER_ORDERS: tuple[str, ...] = (
    tuple(o.upper() for o in _TAIT_BRYAN + _PROPER) + _TAIT_BRYAN + _PROPER
)


class AxisAngle(NamedTuple):
    """A rotation as unit axis and angle.

    Attributes:
        axis: ``(..., 3)`` unit rotation axis; ``(1, 0, 0)`` for the identity.
        angle: ``(...)`` rotation angle about ``axis`` in radians, in ``[0, pi]``.
    """

    axis: Float[Array, "... 3"]
    angle: Float[Array, " ..."]


def _order_arg(order: str) -> str:
    return check_choice("order", order, EULER_ORDERS)


# ----------------------------------------------------------------------------- quaternions


def quat_multiply(p: ArrayLike, q: ArrayLike) -> Float[Array, "... 4"]:
    """Hamilton product ``p q`` of ``(..., 4)`` quaternions: the rotation ``q`` then ``p``."""
    return rm.quat_mul(chk.quat_arg("p", p, nonzero=False), chk.quat_arg("q", q, nonzero=False))


def quat_conjugate(q: ArrayLike) -> Float[Array, "... 4"]:
    """Conjugate ``(w, -x, -y, -z)``: the inverse rotation of a unit quaternion."""
    return rm.quat_conj(chk.quat_arg("q", q, nonzero=False))


def quat_normalize(q: ArrayLike) -> Float[Array, "... 4"]:
    """``q / |q|`` for nonzero ``(..., 4)`` quaternions (e.g. GMM samples in quaternion space)."""
    return rm.quat_normalize(chk.quat_arg("q", q))


def quat_canonical(q: ArrayLike) -> Float[Array, "... 4"]:
    """``q`` or ``-q``, whichever has ``w >= 0`` (same rotation, one hemisphere)."""
    return rm.quat_canonical(chk.quat_arg("q", q, nonzero=False))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Float[Array, "... 3"]:
    """Rotate ``(..., 3)`` vectors ``v`` by the rotations ``q`` (``(..., 4)``, broadcast)."""
    return rm.quat_rotate(chk.quat_arg("q", q), check_array("v", v, (..., 3)))


def quat_to_matrix(q: ArrayLike) -> Float[Array, "... 3 3"]:
    """``(..., 3, 3)`` rotation matrices of nonzero quaternions ``q`` (``(..., 4)``)."""
    return rm.quat_to_matrix(chk.quat_arg("q", q))


def matrix_to_quat(R: ArrayLike) -> Float[Array, "... 4"]:
    """Unit quaternions (``w >= 0``) of ``(..., 3, 3)`` rotation matrices (Shepperd's method).

    ``R`` must be orthonormal within 1e-3 with determinant +1.
    """
    return rm.matrix_to_quat(chk.rotation_arg("R", R))


def quat_from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Float[Array, "... 4"]:
    """Unit quaternion of a rotation by ``angle`` (radians, ``(...)``) about ``axis`` (``(..., 3)``,
    nonzero, normalised here); leading dimensions broadcast."""
    axis = check_array("axis", axis, (..., 3))
    angle = check_array("angle", angle)
    chk.require_nonzero("axis", chk.host(axis), "axes")
    return _from_axis_angle(axis, angle)


@partial(jax.jit, inline=True)
def _from_axis_angle(
    axis: Float[Array, "... 3"], angle: Float[Array, " ..."]
) -> Float[Array, "... 4"]:
    unit = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
    return rm.quat_exp(unit * angle[..., None])


def quat_to_axis_angle(q: ArrayLike) -> AxisAngle:
    """Unit axis and angle in ``[0, pi]`` of nonzero quaternions ``(..., 4)``."""
    return AxisAngle(*_to_axis_angle(chk.quat_arg("q", q)))


@partial(jax.jit, inline=True)
def _to_axis_angle(
    q: Float[Array, "... 4"],
) -> tuple[Float[Array, "... 3"], Float[Array, " ..."]]:
    rotvec = rm.quat_log(q)
    a2 = jnp.sum(rotvec * rotvec, axis=-1)
    pos = a2 > 0
    angle = jnp.where(pos, rm.safe_sqrt(a2, ~pos), 0.0)
    x_axis = jnp.zeros_like(rotvec).at[..., 0].set(1.0)
    axis = jnp.where(pos[..., None], rotvec / jnp.where(pos, angle, 1.0)[..., None], x_axis)
    return axis, angle


def quat_exp(rotvec: ArrayLike) -> Float[Array, "... 4"]:
    """Unit quaternion of rotation vectors ``(..., 3)`` (angle * unit axis, radians): SO(3) exp."""
    return rm.quat_exp(check_array("rotvec", rotvec, (..., 3)))


def quat_log(q: ArrayLike) -> Float[Array, "... 3"]:
    """Rotation vectors (norm in ``[0, pi]``) of nonzero quaternions ``(..., 4)``: SO(3) log."""
    return rm.quat_log(chk.quat_arg("q", q))


def quat_angle(p: ArrayLike, q: ArrayLike) -> Float[Array, " ..."]:
    """Geodesic distance (radians, ``[0, pi]``) between the rotations ``p`` and ``q``.

    The angle of ``p^-1 q``; invariant to the signs and scales of ``p`` and ``q``.
    """
    return rm.quat_angle(chk.quat_arg("p", p), chk.quat_arg("q", q))


def quat_mean(q: ArrayLike, weights: ArrayLike | None = None) -> Float[Array, "... 4"]:
    """Weighted mean rotation of ``(..., N, 4)`` quaternions (Markley et al. 2007).

    The principal eigenvector of ``sum_i w_i q_i q_i^T`` (``q_i`` normalised), returned with
    ``w >= 0``; insensitive to the sign of each ``q_i``. Equals scipy's ``Rotation.mean``.

    Args:
        q: ``(..., N, 4)`` nonzero quaternions.
        weights: ``(..., N)`` non-negative weights, not all zero (default: all ones).
    """
    q = chk.quat_arg("q", q)
    if q.ndim < 2:
        raise ValueError(f"q: expected shape (..., N, 4), got {tuple(q.shape)}")
    if weights is None:
        weights = jnp.ones(q.shape[:-1], q.dtype)
    weights = check_array("weights", weights, (..., q.shape[-2]))
    w = chk.host(weights)
    if is_concrete(w):
        if not np.all(w >= 0):
            raise ValueError("weights: expected non-negative values")
        if not np.all(np.sum(w, axis=-1) > 0):
            raise ValueError("weights: expected a positive sum over the N axis")
    return rm.quat_mean(q, weights)


# ----------------------------------------------------------------------------- Euler angles


def _to_radians(angles: Array, degrees: bool) -> Array:
    return jnp.deg2rad(angles) if degrees else angles


def euler_to_quat(angles: ArrayLike, order: str, *, degrees: bool = False) -> Float[Array, "... 4"]:
    """Unit quaternions (``w >= 0``) of ``(..., 3)`` Euler angles listed in ``order``.

    ``order`` is one of ``EULER_ORDERS`` (upper case intrinsic, lower case extrinsic; see the
    module docstring). Angles in radians, or degrees with ``degrees=True``.
    """
    order = _order_arg(order)
    angles = check_array("angles", angles, (..., 3))
    return rm.euler_to_quat(_to_radians(angles, degrees), *rm.euler_code(order))


def quat_to_euler(q: ArrayLike, order: str, *, degrees: bool = False) -> Float[Array, "... 3"]:
    """Euler angles ``(..., 3)`` in ``order`` of nonzero quaternions ``(..., 4)``.

    Ranges as scipy: first and third angle in ``[-pi, pi)``, the middle one in
    ``[-pi/2, pi/2]`` (Tait-Bryan orders) or ``[0, pi]`` (proper orders such as ``"ZYZ"``). In
    gimbal lock the third angle is set to 0. Radians, or degrees with ``degrees=True``.
    """
    order = _order_arg(order)
    angles = rm.quat_to_euler(rm.quat_normalize(chk.quat_arg("q", q)), *rm.euler_code(order))
    return jnp.rad2deg(angles) if degrees else angles


def euler_to_matrix(
    angles: ArrayLike, order: str, *, degrees: bool = False
) -> Float[Array, "... 3 3"]:
    """``(..., 3, 3)`` rotation matrices of ``(..., 3)`` Euler angles (see :func:`euler_to_quat`).

    Paper 001 sec. 2.1 chains such per-joint rotations down the kinematic tree.
    """
    return rm.quat_to_matrix(euler_to_quat(angles, order, degrees=degrees))


def matrix_to_euler(R: ArrayLike, order: str, *, degrees: bool = False) -> Float[Array, "... 3"]:
    """Euler angles in ``order`` of ``(..., 3, 3)`` rotations (see :func:`quat_to_euler`)."""
    order = _order_arg(order)
    angles = rm.quat_to_euler(rm.matrix_to_quat(chk.rotation_arg("R", R)), *rm.euler_code(order))
    return jnp.rad2deg(angles) if degrees else angles
