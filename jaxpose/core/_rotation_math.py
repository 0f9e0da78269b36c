"""Rotation kernels on raw arrays, used by :mod:`jaxpose.core.rotations` and :mod:`~.rigid`.

Pure, jitted functions without argument validation (the public wrappers in ``rotations`` validate
first). Quaternions are ``(..., 4)`` arrays in ``(w, x, y, z)`` order, rotation vectors are
``(..., 3)`` arrays ``angle * unit_axis`` in radians. Every function broadcasts over leading
dimensions with numpy rules. Kernels are jitted with ``inline=True``: traced inside another jit
(as they are by the SE(3) kernels and by users) they inline into the caller, which keeps the
compiled graphs flat and compilation fast.

Differentiability: closed forms that divide by an angle (``sin(t)/t``, ``(1 - cos t)/t^2``, ...)
switch to Taylor series below ``TAYLOR_SQ`` (a squared angle in rad^2) with the "double where"
pattern, so that neither value nor gradient is NaN at zero rotation.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
from jaxtyping import Array, Bool, Float, Int

# Below this squared angle (rad^2) the closed forms are replaced by their Taylor series
# (truncation error < 2e-9 relative, below float32 resolution; just above it the closed forms
# lose at most ~5e-5 relative to cancellation in float32, on terms that are O(angle^2) small).
TAYLOR_SQ = 1e-2

_AXES = {"x": 0, "y": 1, "z": 2}


def safe_sqrt(sq: Float[Array, " ..."], small: Array) -> Float[Array, " ..."]:
    """``sqrt(sq)`` where not ``small``, 1 where ``small`` (keeps gradients finite at 0)."""
    return jnp.sqrt(jnp.where(small, 1.0, sq))


@partial(jax.jit, inline=True)
def quat_mul(p: Float[Array, "... 4"], q: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    """Hamilton product ``p q``: rotation ``q`` first, then ``p`` (R(pq) = R(p) R(q))."""
    pw, pv = p[..., :1], p[..., 1:]
    qw, qv = q[..., :1], q[..., 1:]
    w = pw * qw - jnp.sum(pv * qv, axis=-1, keepdims=True)
    v = pw * qv + qw * pv + jnp.cross(pv, qv)
    return jnp.concatenate([w, v], axis=-1)


@partial(jax.jit, inline=True)
def quat_conj(q: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    """Conjugate ``(w, -x, -y, -z)``; the inverse rotation for a unit quaternion."""
    return q * jnp.array([1.0, -1.0, -1.0, -1.0], dtype=q.dtype)


@partial(jax.jit, inline=True)
def quat_normalize(q: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    """``q / |q|`` (``q`` must be nonzero)."""
    return q / jnp.linalg.norm(q, axis=-1, keepdims=True)


@partial(jax.jit, inline=True)
def quat_canonical(q: Float[Array, "... 4"]) -> Float[Array, "... 4"]:
    """``q`` or ``-q``, whichever has ``w >= 0`` (the same rotation)."""
    return jnp.where(q[..., :1] < 0, -q, q)


@partial(jax.jit, inline=True)
def quat_rotate(q: Float[Array, "... 4"], v: Float[Array, "... 3"]) -> Float[Array, "... 3"]:
    """``R(q) v`` for any nonzero ``q``: ``v + w t + u x t`` with ``t = 2 u x v``."""
    q = quat_normalize(q)
    w, u = q[..., :1], q[..., 1:]
    t = 2.0 * jnp.cross(u, v)
    return v + w * t + jnp.cross(u, t)


@partial(jax.jit, inline=True)
def quat_to_matrix(q: Float[Array, "... 4"]) -> Float[Array, "... 3 3"]:
    """Rotation matrix of ``q / |q|`` (the ``2 / |q|^2`` form needs no prior normalisation)."""
    w, x, y, z = jnp.moveaxis(q, -1, 0)
    s = 2.0 / jnp.sum(q * q, axis=-1)
    rows = [
        [1 - s * (y * y + z * z), s * (x * y - w * z), s * (x * z + w * y)],
        [s * (x * y + w * z), 1 - s * (x * x + z * z), s * (y * z - w * x)],
        [s * (x * z - w * y), s * (y * z + w * x), 1 - s * (x * x + y * y)],
    ]
    return jnp.stack([jnp.stack(r, axis=-1) for r in rows], axis=-2)


@partial(jax.jit, inline=True)
def matrix_to_quat(m: Float[Array, "... 3 3"]) -> Float[Array, "... 4"]:
    """Unit quaternion (``w >= 0``) of a rotation matrix by Shepperd's method (1978).

    For an exact rotation the symmetric matrix ``K`` below equals ``4 q q^T``; its diagonal is
    ``4 (w^2, x^2, y^2, z^2)``, which sums to 4, so its largest entry is >= 1. The row of that
    entry is ``4 q_m q`` and, normalised, gives ``q`` up to sign without any division by a small
    number. The branch choice is piecewise constant, so gradients are those of the chosen row.
    """
    r = [[m[..., i, j] for j in range(3)] for i in range(3)]
    tr = r[0][0] + r[1][1] + r[2][2]
    k = [
        [1 + tr, r[2][1] - r[1][2], r[0][2] - r[2][0], r[1][0] - r[0][1]],
        [r[2][1] - r[1][2], 1 + 2 * r[0][0] - tr, r[0][1] + r[1][0], r[0][2] + r[2][0]],
        [r[0][2] - r[2][0], r[0][1] + r[1][0], 1 + 2 * r[1][1] - tr, r[1][2] + r[2][1]],
        [r[1][0] - r[0][1], r[0][2] + r[2][0], r[1][2] + r[2][1], 1 + 2 * r[2][2] - tr],
    ]
    kmat = jnp.stack([jnp.stack(row, axis=-1) for row in k], axis=-2)
    best = jnp.argmax(jnp.diagonal(kmat, axis1=-2, axis2=-1), axis=-1)
    row = jnp.take_along_axis(kmat, best[..., None, None], axis=-2)[..., 0, :]
    return quat_canonical(quat_normalize(row))


@partial(jax.jit, inline=True)
def quat_exp(rotvec: Float[Array, "... 3"]) -> Float[Array, "... 4"]:
    """Unit quaternion ``(cos(t/2), sin(t/2) v/t)`` of the rotation vector ``v``, ``t = |v|``."""
    t2 = jnp.sum(rotvec * rotvec, axis=-1, keepdims=True)
    small = t2 < TAYLOR_SQ
    t = safe_sqrt(t2, small)
    w = jnp.where(small, 1 - t2 / 8 + t2 * t2 / 384, jnp.cos(t / 2))
    k = jnp.where(small, 0.5 - t2 / 48 + t2 * t2 / 3840, jnp.sin(t / 2) / t)
    return jnp.concatenate([w, k * rotvec], axis=-1)


@partial(jax.jit, inline=True)
def quat_log(q: Float[Array, "... 4"]) -> Float[Array, "... 3"]:
    """Rotation vector (angle in ``[0, pi]`` times unit axis) of the rotation of ``q``."""
    q = quat_canonical(quat_normalize(q))
    w, u = q[..., :1], q[..., 1:]
    n2 = jnp.sum(u * u, axis=-1, keepdims=True)
    small = n2 < TAYLOR_SQ
    n = safe_sqrt(n2, small)
    ws = jnp.where(small, w, 1.0)  # w > 0.99 in the Taylor branch
    r = n2 / (ws * ws)
    series = 2 / ws * (1 - r / 3 + r * r / 5 - r * r * r / 7)
    return jnp.where(small, series, 2 * jnp.arctan2(n, w) / n) * u


@partial(jax.jit, inline=True)
def quat_angle(p: Float[Array, "... 4"], q: Float[Array, "... 4"]) -> Float[Array, " ..."]:
    """Geodesic angle in ``[0, pi]`` of ``p^-1 q``; the same for ``q`` and ``-q``.

    ``2 atan2(|vec(d)|, |w(d)|)`` with ``d = conj(p) q`` is invariant to the scale of ``p`` and
    ``q``; at ``d`` = identity the (sub)gradient is taken as 0 instead of NaN.
    """
    d = quat_mul(quat_conj(p), q)
    n2 = jnp.sum(d[..., 1:] ** 2, axis=-1)
    pos = n2 > 0
    n = jnp.where(pos, safe_sqrt(n2, ~pos), 0.0)
    return 2 * jnp.arctan2(n, jnp.abs(d[..., 0]))


@partial(jax.jit, inline=True)
def quat_mean(q: Float[Array, "... n 4"], w: Float[Array, "... n"]) -> Float[Array, "... 4"]:
    """Weighted mean rotation: principal eigenvector of ``sum_i w_i q_i q_i^T`` (Markley 2007).

    The eigenvector minimises the weighted sum of squared chordal distances of the rotation
    matrices and is blind to the sign of each ``q_i``. Returned with ``w >= 0``.
    """
    qn = quat_normalize(q)
    m = jnp.einsum("...n,...ni,...nj->...ij", w, qn, qn)
    _, vecs = jnp.linalg.eigh(m)
    return quat_canonical(vecs[..., :, -1])


def euler_code(order: str) -> tuple[Int[Array, " 3"], Bool[Array, ""]]:
    """Encode a validated order string as (axis indices, intrinsic flag).

    Passed to the kernels as data rather than as a static argument, so that one compiled
    kernel serves all 24 orders.
    """
    return jnp.array([_AXES[c] for c in order.lower()]), jnp.array(order.isupper())


def _axis_quat(axis: Int[Array, ""], angle: Float[Array, " ..."]) -> Float[Array, "... 4"]:
    """Quaternion of a rotation by ``angle`` about coordinate axis ``axis`` (0, 1, 2)."""
    half = angle[..., None] / 2
    return jnp.concatenate([jnp.cos(half), jnp.sin(half) * jax.nn.one_hot(axis, 3)], axis=-1)


@partial(jax.jit, inline=True)
def euler_to_quat(
    angles: Float[Array, "... 3"], axes: Int[Array, " 3"], intrinsic: Bool[Array, ""]
) -> Float[Array, "... 4"]:
    """Quaternion (``w >= 0``) of Euler angles (radians) about ``axes`` (see :func:`euler_code`).

    Intrinsic: ``R = R_a1(t1) R_a2(t2) R_a3(t3)``; extrinsic: ``R = R_a3(t3) R_a2(t2) R_a1(t1)``
    (scipy's convention).
    """
    q1, q2, q3 = (_axis_quat(axes[n], angles[..., n]) for n in range(3))
    q = jnp.where(intrinsic, quat_mul(quat_mul(q1, q2), q3), quat_mul(quat_mul(q3, q2), q1))
    return quat_canonical(q)


def _wrap(angle: Float[Array, " ..."]) -> Float[Array, " ..."]:
    """Wrap to ``[-pi, pi)``."""
    return jnp.mod(angle + jnp.pi, 2 * jnp.pi) - jnp.pi


def _safe_atan2(y: Float[Array, " ..."], x: Float[Array, " ..."], zero: Array) -> Array:
    """``atan2(y, x)`` with finite gradients where ``zero`` marks ``(y, x) ~ (0, 0)``."""
    return jnp.arctan2(jnp.where(zero, 0.0, y), jnp.where(zero, 1.0, x))


@partial(jax.jit, inline=True)
def quat_to_euler(
    q: Float[Array, "... 4"], axes: Int[Array, " 3"], intrinsic: Bool[Array, ""]
) -> Float[Array, "... 3"]:
    """Euler angles about ``axes`` of the rotation of the unit quaternion ``q``.

    Direct quaternion method (Bernardes & Viollet 2022), derived here for an extrinsic sequence
    ``(i, j, k)``: for a proper sequence (``k == i``) write ``q = q_i(t3) q_j(t2) q_i(t1)``;
    with ``e`` the parity of ``(i, j, l)`` (``l`` the third axis) its components are
    ``(w, q_i, q_j, e q_l) = (c cos(s), c sin(s), s2 cos(d), s2 sin(d))`` with
    ``c = cos(t2/2)``, ``s2 = sin(t2/2)``, ``s = (t1 + t3)/2``, ``d = (t3 - t1)/2``, which
    atan2 inverts. A Tait-Bryan sequence ``(i, j, k)`` becomes the proper ``(i, j, i)`` by
    ``R_k(t) = R_j(-pi/2) R_i(e t) R_j(pi/2)``: premultiply by ``q_j(pi/2)``, then shift the
    middle angle by ``-pi/2`` and scale the last by ``e``. An intrinsic order is the extrinsic
    reversed order with the angles reversed. Ranges: first and third angle in ``[-pi, pi)``,
    middle in ``[0, pi]`` (proper) or ``[-pi/2, pi/2]`` (Tait-Bryan). In gimbal lock (middle angle
    within ~1e-6 rad of its limits) the third angle of the order is set to 0.
    """
    i, j, k = jnp.where(intrinsic, axes[::-1], axes)
    proper = i == k
    k = jnp.where(proper, 3 - i - j, k)
    e = ((i - j) * (j - k) * (k - i) // 2).astype(q.dtype)
    w, qi, qj, qk = q[..., 0], q[..., i + 1], q[..., j + 1], q[..., k + 1]
    a = jnp.where(proper, w, w - qj)
    b = jnp.where(proper, qi, qi + e * qk)
    c = jnp.where(proper, qj, qj + w)
    d = jnp.where(proper, e * qk, e * qk - qi)
    hab, hcd = jnp.hypot(a, b), jnp.hypot(c, d)
    scale = jnp.hypot(hab, hcd)
    lock_lo = hcd < 1e-6 * scale  # middle proper angle ~ 0
    lock_hi = hab < 1e-6 * scale  # middle proper angle ~ pi
    mid = 2 * jnp.arctan2(hcd, hab) - jnp.where(proper, 0.0, jnp.pi / 2)
    s = _safe_atan2(b, a, lock_hi)
    dd = _safe_atan2(d, c, lock_lo)
    # In lock one of (s, dd) is free: choose it so that the order's third angle is 0
    # (extrinsic: t3 = s + dd; intrinsic: t1 = s - dd).
    sign = jnp.where(intrinsic, 1.0, -1.0)
    dd = jnp.where(lock_lo, sign * s, dd)
    s = jnp.where(lock_hi & ~lock_lo, sign * dd, s)
    t1, t3 = s - dd, jnp.where(proper, 1.0, e) * (s + dd)
    angles = jnp.stack([_wrap(t1), mid, _wrap(t3)], axis=-1)
    return jnp.where(intrinsic, angles[..., ::-1], angles)
