"""Rigid motions: SE(3) and SE(2) as flat parameter vectors (jaxlie style).

**SE(3)** is stored as one flat ``wxyz_xyz`` (7,) vector and **SE(2)** as ``(cos, sin, x, y)``
(4,); a module whose parameter has leading dimensions is a batch. Tangent vectors put the
translational part first: SE(3) ``(v_x, v_y, v_z, w_x, w_y, w_z)``, SE(2) ``(v_x, v_y, w)``,
angles in radians; quaternions follow :mod:`jaxpose.core.rotations`. Paper 003 labels
assembly-graph edges with SE(3) relative poses (sec. 3.1) and registers templates with planar
rigid motions in pixel coordinates (eq. 7). All methods broadcast over leading batch dimensions
and are jit-, vmap- and grad-friendly (Taylor branches keep gradients finite at zero rotation).

Bad input (wrong trailing dimensions, NaN, a rotation part that is not unit norm,
non-rotation matrices) raises ``ValueError`` naming the argument before any compiled code runs;
value checks are skipped for traced arguments (inside a user's jit/vmap).
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array
from jaxpose.core import _geometry_checks as chk
from jaxpose.core import _rotation_math as rm

__all__ = ["SE2", "SE3"]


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
        chk.require_unit("wxyz_xyz", chk.host(wxyz_xyz)[..., :4], "quaternion part")
        self.wxyz_xyz = wxyz_xyz

    @staticmethod
    def identity(batch_shape: tuple[int, ...] = ()) -> SE3:
        """The identity, optionally repeated to ``batch_shape``."""
        one = jnp.array([1.0, 0, 0, 0, 0, 0, 0])
        return SE3(jnp.broadcast_to(one, tuple(batch_shape) + (7,)))

    @staticmethod
    def from_rotation_and_translation(rotation: ArrayLike, translation: ArrayLike) -> SE3:
        """From nonzero quaternions ``(..., 4)`` (normalised here) and translations ``(..., 3)``."""
        q = rm.quat_normalize(chk.quat_arg("rotation", rotation))
        t = check_array("translation", translation, (..., 3))
        shape = jnp.broadcast_shapes(q.shape[:-1], t.shape[:-1])
        q, t = jnp.broadcast_to(q, shape + (4,)), jnp.broadcast_to(t, shape + (3,))
        return SE3(jnp.concatenate([q, t], axis=-1))

    @staticmethod
    def from_matrix(matrix: ArrayLike) -> SE3:
        """From ``(..., 4, 4)`` homogeneous matrices ``[[R, t], [0, 1]]`` (R a proper rotation)."""
        m = check_array("matrix", matrix, (..., 4, 4))
        chk.require_rotation("matrix", chk.host(m)[..., :3, :3])
        chk.require_homogeneous_row("matrix", chk.host(m))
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
        chk.require_unit("unit_complex_xy", chk.host(unit_complex_xy)[..., :2], "(cos, sin) part")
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
        chk.require_rotation("matrix", chk.host(m)[..., :2, :2])
        chk.require_homogeneous_row("matrix", chk.host(m))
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
