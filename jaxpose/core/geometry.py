"""Rotations, rigid motions and cameras: quaternions, Euler angles, SE(2), SE(3), projections.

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
* **SE(3)** is stored as one flat ``wxyz_xyz`` (7,) vector and **SE(2)** as ``(cos, sin, x, y)``
  (4,), jaxlie style; a module whose parameter has leading dimensions is a batch. Tangent
  vectors put the translational part first: SE(3) ``(v_x, v_y, v_z, w_x, w_y, w_z)``, SE(2)
  ``(v_x, v_y, w)``. Paper 003 labels assembly-graph edges with SE(3) relative poses (sec. 3.1)
  and registers templates with planar rigid motions in pixel coordinates (eq. 7).
* **Cameras** map world points (scene units, e.g. mm) to pixels. Orthographic (papers 000 sec.
  5, 001 sec. 2.1): ``u = s (R X)[:2] + t``. Perspective (the calibrated views of paper 002):
  ``x ~ K (R X + t)``, i.e. ``P = K [R | t]``; camera frame ``X_c = R X + t`` with ``+z``
  looking forward (the depth).

Bad input (wrong trailing dimensions, NaN, zero quaternions, non-rotation matrices, unknown
Euler orders, singular intrinsics, ...) raises ``ValueError`` naming the argument before any
compiled code runs; value checks are skipped for traced arguments (inside a user's jit/vmap).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, check_choice, host_values, is_concrete
from jaxpose.core import _rotation_math as rm

__all__ = [
    "EULER_ORDERS",
    "AxisAngle",
    "Rays",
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
    "SE2",
    "SE3",
    "OrthographicCamera",
    "PerspectiveCamera",
]

_TAIT_BRYAN = ("xyz", "xzy", "yxz", "yzx", "zxy", "zyx")
_PROPER = ("xyx", "xzx", "yxy", "yzy", "zxz", "zyz")
#: The 24 accepted Euler orders: 12 axis sequences, upper case intrinsic, lower case extrinsic.
EULER_ORDERS: tuple[str, ...] = (
    tuple(o.upper() for o in _TAIT_BRYAN + _PROPER) + _TAIT_BRYAN + _PROPER
)

_MIN_NORM = 1e-6  # quaternions (and axes) shorter than this are rejected as zero
_ORTHO_TOL = 1e-3  # max |R^T R - I| entry accepted for a rotation matrix
_UNIT_TOL = 1e-3  # max | |q| - 1 | accepted for the rotation part of an SE(2)/SE(3) vector
_MIN_HADAMARD = 1e-6  # |det A| / prod(row norms of A) below this: A is called singular


class AxisAngle(NamedTuple):
    """A rotation as unit axis and angle.

    Attributes:
        axis: ``(..., 3)`` unit rotation axis; ``(1, 0, 0)`` for the identity.
        angle: ``(...)`` rotation angle about ``axis`` in radians, in ``[0, pi]``.
    """

    axis: Float[Array, "... 3"]
    angle: Float[Array, " ..."]


class Rays(NamedTuple):
    """Back-projected viewing rays ``X(lam) = origins + lam * directions`` in world coordinates.

    Attributes:
        origins: ``(..., 3)`` ray origins (the camera centre for a perspective camera, the point
            of depth 0 in the camera frame for an orthographic one), world units.
        directions: ``(..., 3)`` unit directions pointing into the scene (increasing depth).
    """

    origins: Float[Array, "... 3"]
    directions: Float[Array, "... 3"]


# ----------------------------------------------------------------------------- validation


def _host(x: Array) -> np.ndarray | Array:
    """Concrete values as numpy (see ``host_values``); tracers unchanged, so that slicing still
    works and the ``is_concrete`` guards below skip them."""
    values = host_values(x)
    return x if values is None else values


def _quat_arg(name: str, q: ArrayLike, *, nonzero: bool = True) -> Array:
    """``(..., 4)`` finite quaternions; with ``nonzero``, every norm must exceed ``_MIN_NORM``."""
    q = check_array(name, q, (..., 4))
    if nonzero:
        _require_nonzero(name, _host(q), "quaternions")
    return q


def _require_nonzero(name: str, v: ArrayLike, what: str) -> None:
    if is_concrete(v) and not np.all(np.linalg.norm(v, axis=-1) > _MIN_NORM):
        raise ValueError(f"{name}: expected nonzero {what} (norm > {_MIN_NORM})")


def _rotation_arg(name: str, r: ArrayLike) -> Array:
    """``(..., 3, 3)`` proper rotation matrices (orthonormal within ``_ORTHO_TOL``, det > 0)."""
    r = check_array(name, r, (..., 3, 3))
    _require_rotation(name, _host(r))
    return r


def _require_rotation(name: str, r: ArrayLike) -> None:
    if not is_concrete(r):
        return
    err = float(np.max(np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(r.shape[-1]))))
    if not err <= _ORTHO_TOL:
        raise ValueError(
            f"{name}: expected orthonormal rotation matrices (max |R^T R - I| <= {_ORTHO_TOL}), "
            f"got an error of {err:.3g}"
        )
    if not np.all(np.linalg.det(r) > 0):
        raise ValueError(f"{name}: expected proper rotations (det = +1), got a reflection")


def _require_nonsingular(name: str, a: ArrayLike, what: str) -> None:
    """Reject (near-)singular square matrices by the Hadamard ratio, which is scale free."""
    if not is_concrete(a):
        return
    a = np.asarray(a, np.float64)
    norms = np.prod(np.linalg.norm(a, axis=-1), axis=-1)
    ratio = np.abs(np.linalg.det(a)) / np.where(norms > 0, norms, 1.0)
    if not np.all(ratio > _MIN_HADAMARD):
        raise ValueError(f"{name}: expected {what}, got a (numerically) singular matrix")


def _order_arg(order: str) -> str:
    return check_choice("order", order, EULER_ORDERS)


def _require_unit(name: str, part: ArrayLike, what: str) -> None:
    if is_concrete(part):
        err = float(np.max(np.abs(np.linalg.norm(part, axis=-1) - 1.0)))
        if not err <= _UNIT_TOL:
            raise ValueError(
                f"{name}: expected a unit-norm {what} (within {_UNIT_TOL}), off by {err:.3g}"
            )


def _require_homogeneous_row(name: str, m: ArrayLike) -> None:
    if is_concrete(m):
        want = np.zeros(m.shape[-1])
        want[-1] = 1.0
        if not np.all(np.abs(m[..., -1, :] - want) <= _ORTHO_TOL):
            raise ValueError(f"{name}: expected the last row to be (0, ..., 0, 1)")


def _same_batch(names: tuple[str, ...], shapes: tuple[tuple[int, ...], ...]) -> None:
    if len(set(shapes)) > 1:
        listed = ", ".join(f"{n} {s}" for n, s in zip(names, shapes, strict=True))
        raise ValueError(f"{names[-1]}: expected equal leading batch shapes, got {listed}")


# ----------------------------------------------------------------------------- quaternions


def quat_multiply(p: ArrayLike, q: ArrayLike) -> Float[Array, "... 4"]:
    """Hamilton product ``p q`` of ``(..., 4)`` quaternions: the rotation ``q`` then ``p``."""
    return rm.quat_mul(_quat_arg("p", p, nonzero=False), _quat_arg("q", q, nonzero=False))


def quat_conjugate(q: ArrayLike) -> Float[Array, "... 4"]:
    """Conjugate ``(w, -x, -y, -z)``: the inverse rotation of a unit quaternion."""
    return rm.quat_conj(_quat_arg("q", q, nonzero=False))


def quat_normalize(q: ArrayLike) -> Float[Array, "... 4"]:
    """``q / |q|`` for nonzero ``(..., 4)`` quaternions (e.g. GMM samples in quaternion space)."""
    return rm.quat_normalize(_quat_arg("q", q))


def quat_canonical(q: ArrayLike) -> Float[Array, "... 4"]:
    """``q`` or ``-q``, whichever has ``w >= 0`` (same rotation, one hemisphere)."""
    return rm.quat_canonical(_quat_arg("q", q, nonzero=False))


def quat_rotate(q: ArrayLike, v: ArrayLike) -> Float[Array, "... 3"]:
    """Rotate ``(..., 3)`` vectors ``v`` by the rotations ``q`` (``(..., 4)``, broadcast)."""
    return rm.quat_rotate(_quat_arg("q", q), check_array("v", v, (..., 3)))


def quat_to_matrix(q: ArrayLike) -> Float[Array, "... 3 3"]:
    """``(..., 3, 3)`` rotation matrices of nonzero quaternions ``q`` (``(..., 4)``)."""
    return rm.quat_to_matrix(_quat_arg("q", q))


def matrix_to_quat(R: ArrayLike) -> Float[Array, "... 4"]:
    """Unit quaternions (``w >= 0``) of ``(..., 3, 3)`` rotation matrices (Shepperd's method).

    ``R`` must be orthonormal within 1e-3 with determinant +1.
    """
    return rm.matrix_to_quat(_rotation_arg("R", R))


def quat_from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> Float[Array, "... 4"]:
    """Unit quaternion of a rotation by ``angle`` (radians, ``(...)``) about ``axis`` (``(..., 3)``,
    nonzero, normalised here); leading dimensions broadcast."""
    axis = check_array("axis", axis, (..., 3))
    angle = check_array("angle", angle)
    _require_nonzero("axis", _host(axis), "axes")
    return _from_axis_angle(axis, angle)


@partial(jax.jit, inline=True)
def _from_axis_angle(
    axis: Float[Array, "... 3"], angle: Float[Array, " ..."]
) -> Float[Array, "... 4"]:
    unit = axis / jnp.linalg.norm(axis, axis=-1, keepdims=True)
    return rm.quat_exp(unit * angle[..., None])


def quat_to_axis_angle(q: ArrayLike) -> AxisAngle:
    """Unit axis and angle in ``[0, pi]`` of nonzero quaternions ``(..., 4)``."""
    return AxisAngle(*_to_axis_angle(_quat_arg("q", q)))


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
    return rm.quat_log(_quat_arg("q", q))


def quat_angle(p: ArrayLike, q: ArrayLike) -> Float[Array, " ..."]:
    """Geodesic distance (radians, ``[0, pi]``) between the rotations ``p`` and ``q``.

    The angle of ``p^-1 q``; invariant to the signs and scales of ``p`` and ``q``.
    """
    return rm.quat_angle(_quat_arg("p", p), _quat_arg("q", q))


def quat_mean(q: ArrayLike, weights: ArrayLike | None = None) -> Float[Array, "... 4"]:
    """Weighted mean rotation of ``(..., N, 4)`` quaternions (Markley et al. 2007).

    The principal eigenvector of ``sum_i w_i q_i q_i^T`` (``q_i`` normalised), returned with
    ``w >= 0``; insensitive to the sign of each ``q_i``. Equals scipy's ``Rotation.mean``.

    Args:
        q: ``(..., N, 4)`` nonzero quaternions.
        weights: ``(..., N)`` non-negative weights, not all zero (default: all ones).
    """
    q = _quat_arg("q", q)
    if q.ndim < 2:
        raise ValueError(f"q: expected shape (..., N, 4), got {tuple(q.shape)}")
    if weights is None:
        weights = jnp.ones(q.shape[:-1], q.dtype)
    weights = check_array("weights", weights, (..., q.shape[-2]))
    w = _host(weights)
    if is_concrete(w):
        if not np.all(w >= 0):
            raise ValueError("weights: expected non-negative values")
        if not np.all(np.sum(w, axis=-1) > 0):
            raise ValueError("weights: expected a positive sum over the N axis")
    return rm.quat_mean(q, weights)


# ----------------------------------------------------------------------------- Euler angles


def _to_radians(angles: Array, degrees: bool) -> Array:
    return jnp.deg2rad(angles) if degrees else angles


def euler_to_quat(
    angles: ArrayLike, order: str, *, degrees: bool = False
) -> Float[Array, "... 4"]:
    """Unit quaternions (``w >= 0``) of ``(..., 3)`` Euler angles listed in ``order``.

    ``order`` is one of ``EULER_ORDERS`` (upper case intrinsic, lower case extrinsic; see the
    module docstring). Angles in radians, or degrees with ``degrees=True``.
    """
    order = _order_arg(order)
    angles = check_array("angles", angles, (..., 3))
    return rm.euler_to_quat(_to_radians(angles, degrees), *rm.euler_code(order))


def quat_to_euler(
    q: ArrayLike, order: str, *, degrees: bool = False
) -> Float[Array, "... 3"]:
    """Euler angles ``(..., 3)`` in ``order`` of nonzero quaternions ``(..., 4)``.

    Ranges as scipy: first and third angle in ``[-pi, pi)``, the middle one in
    ``[-pi/2, pi/2]`` (Tait-Bryan orders) or ``[0, pi]`` (proper orders such as ``"ZYZ"``). In
    gimbal lock the third angle is set to 0. Radians, or degrees with ``degrees=True``.
    """
    order = _order_arg(order)
    angles = rm.quat_to_euler(rm.quat_normalize(_quat_arg("q", q)), *rm.euler_code(order))
    return jnp.rad2deg(angles) if degrees else angles


def euler_to_matrix(
    angles: ArrayLike, order: str, *, degrees: bool = False
) -> Float[Array, "... 3 3"]:
    """``(..., 3, 3)`` rotation matrices of ``(..., 3)`` Euler angles (see :func:`euler_to_quat`).

    Paper 001 sec. 2.1 chains such per-joint rotations down the kinematic tree.
    """
    return rm.quat_to_matrix(euler_to_quat(angles, order, degrees=degrees))


def matrix_to_euler(
    R: ArrayLike, order: str, *, degrees: bool = False
) -> Float[Array, "... 3"]:
    """Euler angles in ``order`` of ``(..., 3, 3)`` rotations (see :func:`quat_to_euler`)."""
    order = _order_arg(order)
    angles = rm.quat_to_euler(rm.matrix_to_quat(_rotation_arg("R", R)), *rm.euler_code(order))
    return jnp.rad2deg(angles) if degrees else angles


# ----------------------------------------------------------------------------- SE(3)


def _taylor_split(t2: Array) -> tuple[Array, Array, Array]:
    """``(small, t, t2)`` for squared angles ``t2``: the Taylor mask, and ``sqrt(t2)`` and
    ``t2`` replaced by 1 where ``small`` so that the unused closed forms stay finite."""
    small = t2 < rm.TAYLOR_SQ
    return small, rm.safe_sqrt(t2, small), jnp.where(small, 1.0, t2)


@partial(jax.jit, inline=True)
def _se3_compose(a: Float[Array, "... 7"], b: Float[Array, "... 7"]) -> Float[Array, "... 7"]:
    qa, ta, qb, tb = a[..., :4], a[..., 4:], b[..., :4], b[..., 4:]
    return jnp.concatenate([rm.quat_mul(qa, qb), rm.quat_rotate(qa, tb) + ta], axis=-1)


@partial(jax.jit, inline=True)
def _se3_inverse(a: Float[Array, "... 7"]) -> Float[Array, "... 7"]:
    qi = rm.quat_conj(a[..., :4])
    return jnp.concatenate([qi, -rm.quat_rotate(qi, a[..., 4:])], axis=-1)


@partial(jax.jit, inline=True)
def _se3_apply(a: Float[Array, "... 7"], p: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    return rm.quat_rotate(a[..., :4], p) + a[..., 4:]


@partial(jax.jit, inline=True)
def _se3_exp(xi: Float[Array, "... 6"]) -> Float[Array, "... 7"]:
    """``exp`` of ``(rho, phi)``: ``q = exp(phi)``, ``t = V(phi) rho`` with
    ``V = I + (1 - cos t)/t^2 [phi]x + (t - sin t)/t^3 [phi]x^2``."""
    rho, phi = xi[..., :3], xi[..., 3:]
    t2 = jnp.sum(phi * phi, axis=-1, keepdims=True)
    small, t, t2s = _taylor_split(t2)
    b = jnp.where(small, 0.5 - t2 / 24 + t2 * t2 / 720, (1 - jnp.cos(t)) / t2s)
    c = jnp.where(small, 1 / 6 - t2 / 120 + t2 * t2 / 5040, (t - jnp.sin(t)) / (t2s * t))
    pxr = jnp.cross(phi, rho)
    trans = rho + b * pxr + c * jnp.cross(phi, pxr)
    return jnp.concatenate([rm.quat_exp(phi), trans], axis=-1)


def _half_cot_half(t: Array, t2: Array, small: Array) -> Array:
    """``(t/2) cot(t/2)`` with its Taylor series ``1 - t^2/12 - t^4/720`` where ``small``."""
    half = t / 2
    return jnp.where(small, 1 - t2 / 12 - t2 * t2 / 720, half * jnp.cos(half) / jnp.sin(half))


@partial(jax.jit, inline=True)
def _se3_log(a: Float[Array, "... 7"]) -> Float[Array, "... 6"]:
    """``log``: ``phi = log(q)``, ``rho = V^-1 t`` with
    ``V^-1 = I - [phi]x / 2 + (1 - (t/2) cot(t/2)) / t^2 [phi]x^2``."""
    phi = rm.quat_log(a[..., :4])
    trans = a[..., 4:]
    t2 = jnp.sum(phi * phi, axis=-1, keepdims=True)
    small, t, t2s = _taylor_split(t2)
    d = jnp.where(
        small, 1 / 12 + t2 / 720 + t2 * t2 / 30240, (1 - _half_cot_half(t, t2, small)) / t2s
    )
    pxt = jnp.cross(phi, trans)
    rho = trans - 0.5 * pxt + d * jnp.cross(phi, pxt)
    return jnp.concatenate([rho, phi], axis=-1)


@partial(jax.jit, inline=True)
def _se3_matrix(a: Float[Array, "... 7"]) -> Float[Array, "... 4 4"]:
    top = jnp.concatenate([rm.quat_to_matrix(a[..., :4]), a[..., 4:, None]], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], a.dtype), a.shape[:-1] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


class SE3(eqx.Module):
    """Rigid motions of 3D space ``x -> R x + t``, stored as one ``wxyz_xyz`` vector.

    Attributes:
        wxyz_xyz: ``(*batch, 7)``: unit rotation quaternion ``(w, x, y, z)`` then translation
            ``(x, y, z)`` (scene units). Leading dimensions make a batch; ``jax.vmap`` over a
            batched SE3 maps over them.

    ``a @ b`` composes (``b`` first, then ``a``); batches broadcast with numpy rules. Paper 003
    sec. 3.1 labels each assembly edge with such a relative pose.
    """

    wxyz_xyz: Float[Array, "*batch 7"]

    def __init__(self, wxyz_xyz: ArrayLike):
        """Wrap a ``(*batch, 7)`` vector whose quaternion part has unit norm (within 1e-3)."""
        wxyz_xyz = check_array("wxyz_xyz", wxyz_xyz, (..., 7))
        _require_unit("wxyz_xyz", _host(wxyz_xyz)[..., :4], "quaternion part")
        self.wxyz_xyz = wxyz_xyz

    @staticmethod
    def identity(batch_shape: tuple[int, ...] = ()) -> SE3:
        """The identity, optionally repeated to ``batch_shape``."""
        one = jnp.array([1.0, 0, 0, 0, 0, 0, 0])
        return SE3(jnp.broadcast_to(one, tuple(batch_shape) + (7,)))

    @staticmethod
    def from_rotation_and_translation(rotation: ArrayLike, translation: ArrayLike) -> SE3:
        """From nonzero quaternions ``(..., 4)`` (normalised here) and translations ``(..., 3)``."""
        q = rm.quat_normalize(_quat_arg("rotation", rotation))
        t = check_array("translation", translation, (..., 3))
        shape = jnp.broadcast_shapes(q.shape[:-1], t.shape[:-1])
        q, t = jnp.broadcast_to(q, shape + (4,)), jnp.broadcast_to(t, shape + (3,))
        return SE3(jnp.concatenate([q, t], axis=-1))

    @staticmethod
    def from_matrix(matrix: ArrayLike) -> SE3:
        """From ``(..., 4, 4)`` homogeneous matrices ``[[R, t], [0, 1]]`` (R a proper rotation)."""
        m = check_array("matrix", matrix, (..., 4, 4))
        _require_rotation("matrix", _host(m)[..., :3, :3])
        _require_homogeneous_row("matrix", _host(m))
        return SE3(jnp.concatenate([rm.matrix_to_quat(m[..., :3, :3]), m[..., :3, 3]], axis=-1))

    @staticmethod
    def exp(tangent: ArrayLike) -> SE3:
        """Exponential map of ``(..., 6)`` twists ``(v, w)``: translational part first, radians."""
        return SE3(_se3_exp(check_array("tangent", tangent, (..., 6))))

    def log(self) -> Float[Array, "... 6"]:
        """Twist ``(v, w)`` with ``|w|`` in ``[0, pi]``; ``SE3.exp(T.log())`` recovers ``T``."""
        return _se3_log(self.wxyz_xyz)

    def rotation(self) -> Float[Array, "... 4"]:
        """Unit quaternions ``(..., 4)`` of the rotation part."""
        return self.wxyz_xyz[..., :4]

    def rotation_matrix(self) -> Float[Array, "... 3 3"]:
        """Rotation matrices ``(..., 3, 3)``."""
        return rm.quat_to_matrix(self.wxyz_xyz[..., :4])

    def translation(self) -> Float[Array, "... 3"]:
        """Translations ``(..., 3)``."""
        return self.wxyz_xyz[..., 4:]

    def as_matrix(self) -> Float[Array, "... 4 4"]:
        """Homogeneous matrices ``(..., 4, 4)``."""
        return _se3_matrix(self.wxyz_xyz)

    def inverse(self) -> SE3:
        """The inverse motion ``x -> R^T (x - t)``."""
        return SE3(_se3_inverse(self.wxyz_xyz))

    def apply(self, points: ArrayLike) -> Float[Array, "... 3"]:
        """``R p + t`` for points ``(..., 3)``; leading dimensions broadcast with the batch."""
        return _se3_apply(self.wxyz_xyz, check_array("points", points, (..., 3)))

    def __matmul__(self, other: SE3) -> SE3:
        return SE3(_se3_compose(self.wxyz_xyz, other.wxyz_xyz))


# ----------------------------------------------------------------------------- SE(2)


def _rot2(c: Array, s: Array, v: Float[Array, "... 2"]) -> Float[Array, "... 2"]:
    return jnp.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], axis=-1)


@partial(jax.jit, inline=True)
def _se2_compose(a: Float[Array, "... 4"], b: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    rot = _rot2(a[..., 0], a[..., 1], b[..., :2])  # complex product of (cos, sin) parts
    return jnp.concatenate([rot, _rot2(a[..., 0], a[..., 1], b[..., 2:]) + a[..., 2:]], axis=-1)


@partial(jax.jit, inline=True)
def _se2_inverse(a: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    c, s = a[..., 0], -a[..., 1]
    return jnp.concatenate([jnp.stack([c, s], -1), -_rot2(c, s, a[..., 2:])], axis=-1)


@partial(jax.jit, inline=True)
def _se2_apply(a: Float[Array, "... 4"], p: Float[Array, "... 2"]) -> Float[Array, "... 2"]:
    return _rot2(a[..., 0], a[..., 1], p) + a[..., 2:]


@partial(jax.jit, inline=True)
def _se2_exp(xi: Float[Array, "... 3"]) -> Float[Array, "... 4"]:
    """``R = R(w)``, ``t = V v``, ``V = [[a, -b], [b, a]]``, ``a = sin w / w``,
    ``b = (1 - cos w) / w``."""
    w = xi[..., 2]
    w2 = w * w
    small = w2 < rm.TAYLOR_SQ
    ws = jnp.where(small, 1.0, w)
    a = jnp.where(small, 1 - w2 / 6 + w2 * w2 / 120, jnp.sin(ws) / ws)
    b = jnp.where(small, w * (0.5 - w2 / 24 + w2 * w2 / 720), (1 - jnp.cos(ws)) / ws)
    trans = _rot2(a, b, xi[..., :2])
    return jnp.concatenate([jnp.stack([jnp.cos(w), jnp.sin(w)], -1), trans], axis=-1)


@partial(jax.jit, inline=True)
def _se2_log(a: Float[Array, "... 4"]) -> Float[Array, "... 3"]:
    """``w = atan2(sin, cos)``, ``v = V^-1 t = [[A, w/2], [-w/2, A]] t``, ``A = (w/2) cot(w/2)``."""
    w = jnp.arctan2(a[..., 1], a[..., 0])
    w2 = w * w
    small = w2 < rm.TAYLOR_SQ
    big_a = _half_cot_half(jnp.where(small, 1.0, w), w2, small)
    v = _rot2(big_a, -w / 2, a[..., 2:])
    return jnp.concatenate([v, w[..., None]], axis=-1)


@partial(jax.jit, inline=True)
def _se2_matrix(a: Float[Array, "... 4"]) -> Float[Array, "... 3 3"]:
    c, s = a[..., 0], a[..., 1]
    zero, one = jnp.zeros_like(c), jnp.ones_like(c)
    rows = [[c, -s, a[..., 2]], [s, c, a[..., 3]], [zero, zero, one]]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


class SE2(eqx.Module):
    """Planar rigid motions ``x -> R(theta) x + t``, stored as one ``(cos, sin, x, y)`` vector.

    Attributes:
        unit_complex_xy: ``(*batch, 4)``: ``(cos theta, sin theta)`` (unit norm) then the
            translation ``(x, y)`` (e.g. pixels). Leading dimensions make a batch.

    ``a @ b`` composes (``b`` first). Paper 003 eq. 7 registers templates under such a rigid
    motion ``(R, tau)`` in pixel coordinates.
    """

    unit_complex_xy: Float[Array, "*batch 4"]

    def __init__(self, unit_complex_xy: ArrayLike):
        """Wrap a ``(*batch, 4)`` vector whose ``(cos, sin)`` part has unit norm (within 1e-3)."""
        unit_complex_xy = check_array("unit_complex_xy", unit_complex_xy, (..., 4))
        _require_unit("unit_complex_xy", _host(unit_complex_xy)[..., :2], "(cos, sin) part")
        self.unit_complex_xy = unit_complex_xy

    @staticmethod
    def identity(batch_shape: tuple[int, ...] = ()) -> SE2:
        """The identity, optionally repeated to ``batch_shape``."""
        return SE2(jnp.broadcast_to(jnp.array([1.0, 0, 0, 0]), tuple(batch_shape) + (4,)))

    @staticmethod
    def from_rotation_and_translation(theta: ArrayLike, translation: ArrayLike) -> SE2:
        """From counter-clockwise angles ``theta`` (radians, ``(...)``) and translations
        ``(..., 2)``."""
        theta = check_array("theta", theta)
        t = check_array("translation", translation, (..., 2))
        shape = jnp.broadcast_shapes(theta.shape, t.shape[:-1])
        cs = jnp.stack([jnp.cos(theta), jnp.sin(theta)], axis=-1)
        cs, t = jnp.broadcast_to(cs, shape + (2,)), jnp.broadcast_to(t, shape + (2,))
        return SE2(jnp.concatenate([cs, t], axis=-1))

    @staticmethod
    def from_matrix(matrix: ArrayLike) -> SE2:
        """From ``(..., 3, 3)`` homogeneous matrices ``[[R, t], [0, 1]]`` (R a proper rotation)."""
        m = check_array("matrix", matrix, (..., 3, 3))
        _require_rotation("matrix", _host(m)[..., :2, :2])
        _require_homogeneous_row("matrix", _host(m))
        return SE2(jnp.concatenate([m[..., :2, 0], m[..., :2, 2]], axis=-1))

    @staticmethod
    def exp(tangent: ArrayLike) -> SE2:
        """Exponential map of ``(..., 3)`` tangents ``(v_x, v_y, w)``, ``w`` in radians."""
        return SE2(_se2_exp(check_array("tangent", tangent, (..., 3))))

    def log(self) -> Float[Array, "... 3"]:
        """Tangent ``(v_x, v_y, w)``, ``w`` in ``(-pi, pi]``; ``SE2.exp(T.log())`` gives ``T``."""
        return _se2_log(self.unit_complex_xy)

    def rotation(self) -> Float[Array, " ..."]:
        """Rotation angles ``theta`` in ``(-pi, pi]`` (radians)."""
        return jnp.arctan2(self.unit_complex_xy[..., 1], self.unit_complex_xy[..., 0])

    def rotation_matrix(self) -> Float[Array, "... 2 2"]:
        """Rotation matrices ``(..., 2, 2)``."""
        return self.as_matrix()[..., :2, :2]

    def translation(self) -> Float[Array, "... 2"]:
        """Translations ``(..., 2)``."""
        return self.unit_complex_xy[..., 2:]

    def as_matrix(self) -> Float[Array, "... 3 3"]:
        """Homogeneous matrices ``(..., 3, 3)``."""
        return _se2_matrix(self.unit_complex_xy)

    def inverse(self) -> SE2:
        """The inverse motion ``x -> R^T (x - t)``."""
        return SE2(_se2_inverse(self.unit_complex_xy))

    def apply(self, points: ArrayLike) -> Float[Array, "... 2"]:
        """``R p + t`` for points ``(..., 2)``; leading dimensions broadcast with the batch."""
        return _se2_apply(self.unit_complex_xy, check_array("points", points, (..., 2)))

    def __matmul__(self, other: SE2) -> SE2:
        return SE2(_se2_compose(self.unit_complex_xy, other.unit_complex_xy))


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
        R = _rotation_arg("R", R)
        t = check_array("t", t, (..., 2))
        if is_concrete(scale) and not np.all(_host(scale) > 0):
            raise ValueError("scale: expected positive values")
        _same_batch(("scale", "R", "t"), (scale.shape, R.shape[:-2], t.shape[:-1]))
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
        _require_nonsingular("K", _host(K), "nonsingular intrinsics")
        R = _rotation_arg("R", R)
        t = check_array("t", t, (..., 3))
        _same_batch(("K", "R", "t"), (K.shape[:-2], R.shape[:-2], t.shape[:-1]))
        self.K, self.R, self.t = K, R, t

    @staticmethod
    def from_projection_matrix(P: ArrayLike) -> PerspectiveCamera:
        """Decompose ``(..., 3, 4)`` projection matrices into ``K`` (``K[2, 2] = 1``, positive
        diagonal), a proper rotation ``R`` and ``t`` by RQ decomposition.

        ``P`` and ``-P`` (any nonzero scale) give the same camera. Raises ``ValueError`` unless
        ``P`` has rank 3 with a nonsingular left 3x3 block (a finite camera).
        """
        P = check_array("P", P, (..., 3, 4))
        _require_nonsingular(
            "P", _host(P)[..., :3], "a rank-3 projection matrix with a nonsingular left 3x3 block"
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

