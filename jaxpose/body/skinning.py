"""Posing the procedural bodies: retargeting mocap joints and linear blend skinning.

Posing (paper 002 section 6, "Skinning 3D Mesh to the Skeleton")
-----------------------------------------------------------------
:func:`pose_body_rotations` is linear blend skinning: each part ``p`` has a world rotation
``R_p`` relative to the rest pose; forward kinematics places each part's proximal joint with its
parent's rigid transform, and a vertex moves to ``sum_p w_vp (R_p x_v + t_p)``. The paper
associates each vertex with its two nearest joints; so do these weights (at most two non-zero
per vertex), with a smooth ramp across the joint in place of the paper's inverse-distance
weights (which never leave a segment rigid). :func:`pose_body` retargets a mocap pose onto the
body: the root goes to the target pelvis and every chain bone (pelvis-spine-neck-head_top,
shoulder-elbow-wrist-hand, hip-knee-ankle-toe) takes the target's direction with this body's
length; pelvis and torso twist follow the target's hip and shoulder lines, elbow and knee
twist the target's bend plane where the joint is bent (else the parent's twist), the foot's
its ankle plane; the lateral bones (neck-shoulder, pelvis-hip) move rigidly with torso and pelvis.

Conventions as :mod:`jaxpose.body.mesher`: metres, Y up, rest pose rotations relative to the
A-pose, parts :data:`jaxpose.body.parts15.PARTS15`.
"""

from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array

from jaxpose._checks import check_array, host_values
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS
from jaxpose.body.mesher import BodyMesh
from jaxpose.body.parts15 import (
    DISTAL,
    FK_ORDER,
    JOINT_OWNER,
    PART_INDEX,
    PART_PARENT,
    PARTS15,
    PROXIMAL,
)
from jaxpose.core.vectors import unit_vectors

__all__ = ["retarget_rotations", "pose_body_rotations", "pose_body", "blend_skin"]


def _swing(a: Array, b: Array) -> Array:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (Rodrigues)."""
    v = jnp.cross(a, b)
    k = jnp.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return jnp.eye(3) + k + k @ k / jnp.maximum(1.0 + jnp.dot(a, b), 1e-6)


def _frame(d: Array, s: Array) -> Array:
    """Orthonormal frame (columns d, s orthogonalised against d, d x s)."""
    e1 = unit_vectors(s - jnp.dot(s, d) * d)
    return jnp.stack([d, e1, jnp.cross(d, e1)], axis=1)


def _hinge(d_upper: Array, d_lower: Array, fallback: Array) -> Array:
    """The bend axis of a two-bone chain: their cross product where the joint is bent
    (|sin| > 0.3), the fallback where straight (|sin| < 0.1), blended in between."""
    n = jnp.cross(d_upper, d_lower)
    s = jnp.linalg.norm(n)
    n = n / jnp.maximum(s, 1e-12)
    n = jnp.where(jnp.dot(n, fallback) < 0, -n, n)
    w = jnp.clip((s - 0.1) / 0.2, 0.0, 1.0)
    w = w * w * (3 - 2 * w)
    return w * n + (1 - w) * fallback


_LIMB_CHAINS = tuple(
    tuple(side + n for n in chain)
    for side in ("l_", "r_")
    for chain in (("upper_arm", "forearm", "hand"), ("thigh", "shin", "foot"))
)


def _limb(parent: Array, dr: Array, dt: Array, bend: Array, is_foot: Array) -> Array:
    """Rotations ``(3, 3, 3)`` of one limb chain (upper, lower, end) from rest directions
    ``dr (3, 3)`` to target directions ``dt``; ``bend`` is the rest direction the lower bone
    bends towards (+Z elbows, -Z knees). The hand follows the forearm's twist, the foot turns
    about its ankle plane."""
    h_rest = unit_vectors(jnp.cross(dr[0], bend))
    h = _hinge(dt[0], dt[1], _swing(parent @ dr[0], dt[0]) @ parent @ h_rest)
    upper = _frame(dt[0], h) @ _frame(dr[0], h_rest).T
    lower = _frame(dt[1], h) @ _frame(dr[1], h_rest).T
    hand = _swing(lower @ dr[2], dt[2]) @ lower
    f_rest = unit_vectors(jnp.cross(dr[1], dr[2]))
    f = _hinge(dt[1], dt[2], lower @ f_rest)
    foot = _frame(dt[2], f) @ _frame(dr[2], f_rest).T
    return jnp.stack([upper, lower, jnp.where(is_foot, foot, hand)])


def _retarget(rest: Array, target: Array) -> Array:
    """Part rotations ``(15, 3, 3)`` that give ``rest`` joints the directions of ``target``."""
    dr = unit_vectors(rest[DISTAL] - rest[PROXIMAL])
    dt = unit_vectors(target[DISTAL] - target[PROXIMAL])
    ji = JOINT_INDEX
    rot: list[Any] = [None] * len(PARTS15)

    def lateral(x: Array, joint: str) -> Array:
        return x[ji["l_" + joint]] - x[ji["r_" + joint]]

    for part, joint in (("pelvis", "hip"), ("torso", "shoulder")):
        k = PART_INDEX[part]
        rot[k] = _frame(dt[k], lateral(target, joint)) @ _frame(dr[k], lateral(rest, joint)).T

    def follow(k: int, parent: int) -> Array:
        return _swing(rot[parent] @ dr[k], dt[k]) @ rot[parent]

    rot[PART_INDEX["head"]] = follow(PART_INDEX["head"], PART_INDEX["torso"])
    limbs = np.array([[PART_INDEX[n] for n in chain] for chain in _LIMB_CHAINS])
    parents = jnp.stack([rot[PART_PARENT[a]] for a in limbs[:, 0]])
    bend = jnp.array([[0.0, 0.0, 1.0 if "arm" in PARTS15[a] else -1.0] for a in limbs[:, 0]])
    is_foot = jnp.array(["foot" in PARTS15[c] for c in limbs[:, 2]])
    limb_rot = jax.vmap(_limb)(parents, dr[limbs], dt[limbs], bend, is_foot)
    for i, chain in enumerate(limbs):
        for k, part in enumerate(chain):
            rot[part] = limb_rot[i, k]
    return jnp.stack(rot)


def _transforms(rest: Array, rot: Array, root: Array) -> tuple[Array, Array]:
    """Forward kinematics: part translations ``(15, 3)`` (x -> R_p x + t_p) and posed joints."""
    trans: list[Any] = [None] * len(PARTS15)
    for k in FK_ORDER:
        joint = rest[PROXIMAL[k]]
        parent = PART_PARENT[k]
        placed = root if parent < 0 else rot[parent] @ joint + trans[parent]
        trans[k] = placed - rot[k] @ joint
    t = jnp.stack(trans)
    joints = jnp.einsum("jab,jb->ja", rot[JOINT_OWNER], rest) + t[JOINT_OWNER]
    return t, joints


def _lbs(points: Array, weights: Array, rot: Array, trans: Array) -> Array:
    """Linear blend skinning: ``sum_p w_vp (R_p x_v + t_p)`` (paper 002 section 6)."""
    blended = jnp.einsum("vp,pab->vab", weights, rot)
    return jnp.einsum("vab,vb->va", blended, points) + weights @ trans


@jax.jit
@functools.partial(jax.vmap, in_axes=(None, None, None, 0, 0))
def _pose_rotations_kernel(points, weights, rest, rot, root):
    """Batched LBS: ``rot (B, 15, 3, 3)``, ``root (B, 3)`` -> points ``(B, N, 3)``, joints."""
    trans, joints = _transforms(rest, rot, root)
    return _lbs(points, weights, rot, trans), joints


@jax.jit
@functools.partial(jax.vmap, in_axes=(None, 0))
def _retarget_kernel(rest, target):
    """Batched retargeting: ``target (B, 21, 3)`` -> rotations ``(B, 15, 3, 3)``, roots."""
    return _retarget(rest, target), target[JOINT_INDEX["pelvis"]]


def _batched(kernel, batch_args, fixed_args, lead: tuple[int, ...]):
    """Run a batched ``kernel(*fixed_args, *batch_args)`` over the leading dims ``lead``."""
    flat = [a.reshape((-1,) + a.shape[len(lead) :]) for a in batch_args]
    out = kernel(*fixed_args, *flat)
    return jax.tree_util.tree_map(lambda o: o.reshape(lead + o.shape[1:]), out)


def retarget_rotations(body: BodyMesh, joints_target: Any) -> tuple[Array, Array]:
    """Part rotations and root position that pose ``body`` like ``joints_target``.

    Args:
        body: the body (its rest joints give the rest bone directions).
        joints_target: ``(..., 21, 3)`` target joints (metres, ``SEMANTIC_JOINTS`` order, Y up),
            e.g. a mocap frame.

    Returns:
        ``(..., 15, 3, 3)`` world rotations of the parts relative to the rest pose and the
        ``(..., 3)`` root (pelvis) position; feed them to :func:`pose_body_rotations`.
    """
    target = check_array("joints_target", joints_target, (..., len(SEMANTIC_JOINTS), 3))
    lead = target.shape[:-2]
    rest = jnp.asarray(body.joints)
    return _batched(_retarget_kernel, (target,), (rest,), lead)


def blend_skin(
    body: BodyMesh, points: Any, weights: Any, part_rotations: Any, root_translation: Any
) -> tuple[Array, Array]:
    """Skin any rest-pose point set (body vertices, clothing layers) with ``body``'s skeleton.

    Args:
        body: the body whose rest joints define the skeleton.
        points: ``(N, 3)`` rest-pose points (metres).
        weights: ``(N, 15)`` skinning weights, rows summing to 1.
        part_rotations: ``(..., 15, 3, 3)`` world part rotations relative to the rest pose.
        root_translation: ``(..., 3)`` posed pelvis position.

    Returns:
        Posed points ``(..., N, 3)`` and posed joints ``(..., 21, 3)``.
    """
    dims: dict[str, int] = {}
    pts = check_array("points", points, ("N", 3), dims=dims)
    w = check_array("weights", weights, ("N", len(PARTS15)), dims=dims, nonnegative=True)
    wv = host_values(w)
    if wv is not None and not np.allclose(wv.sum(-1), 1.0, atol=1e-4):
        raise ValueError("weights: expected rows summing to 1")
    rot = check_array("part_rotations", part_rotations, (..., len(PARTS15), 3, 3))
    lead = rot.shape[:-3]
    root = check_array("root_translation", root_translation, lead + (3,))
    rv = host_values(rot)
    if rv is not None:
        err = np.abs(np.swapaxes(rv, -1, -2) @ rv - np.eye(3)).max(initial=0.0)
        if err > 1e-3 or np.any(np.linalg.det(rv) < 0):
            raise ValueError("part_rotations: expected rotation matrices (orthonormal, det +1)")
    rest = jnp.asarray(body.joints)
    return _batched(_pose_rotations_kernel, (rot, root), (pts, w, rest), lead)


def pose_body_rotations(
    body: BodyMesh, part_rotations: Any, root_translation: Any
) -> tuple[Array, Array]:
    """LBS of the body: ``(..., 15, 3, 3)`` part rotations (world, relative to the rest pose)
    and ``(..., 3)`` pelvis position -> posed vertices ``(..., V, 3)`` and joints
    ``(..., 21, 3)``. Identity rotations with the rest pelvis give the rest mesh."""
    return blend_skin(body, body.vertices, body.skin_weights, part_rotations, root_translation)


def pose_body(body: BodyMesh, joints_target: Any) -> tuple[Array, Array]:
    """Pose ``body`` like the target joints ``(..., 21, 3)`` (retargeted onto its own bone
    lengths, see the module docstring) -> posed vertices ``(..., V, 3)``, joints
    ``(..., 21, 3)``. Jit-able; leading dims (frames) are vmapped."""
    rot, root = retarget_rotations(body, joints_target)
    return pose_body_rotations(body, rot, root)
