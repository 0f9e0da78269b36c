"""Trees of rigid parts moved by revolute joints: chained homogeneous transforms.

Paper 001 (sec. 2.1) and paper 002 (secs. 3, 5) both pose a body as a fixed tree of rigid parts:
each part's frame is its parent's frame, translated to the joint where it attaches and rotated
by that joint's angles; "homogeneous, relative transformations are chained together to project
up the kinematic tree into world co-ordinates" (paper 001). This module holds that shared piece
for :mod:`jaxpose.body.elliptic` (paper 001) and :mod:`jaxpose.body.tapered` (paper 002):

* a :class:`KinematicTree` is static (hashable): part names, parents, and the ordered list of
  revolute degrees of freedom with their limits;
* :func:`local_rotations` turns the angle vector into per-part rotations: the revolutes of one
  part are applied in the listed order about axes of the *moving* frame, so three revolutes about
  the frame's x, y and z axes are the intrinsic Euler angles ``"XYZ"`` of
  :mod:`jaxpose.core.rotations` (scipy's convention; signed axes negate an angle);
* :func:`chain` composes local transforms down the tree into world transforms, part by part
  by stacking (the level-wise scatter of :func:`jaxpose.body.kinematics.forward_kinematics`
  crashes the XLA 0.10 CPU compiler inside the vmapped bounded least squares of
  :func:`jaxpose.body.elliptic.fit_to_joints`).

Frames: every part frame coincides with the root frame in the rest pose (all angles zero),
``x`` the subject's left, ``y`` up, ``z`` forward (the direction the subject faces), metres.

Anatomical limits: :data:`RANGE_OF_MOTION_DEG` lists the normal active ranges of motion of the
American Academy of Orthopaedic Surgeons (AAOS, *Joint Motion: Method of Measuring and
Recording*, 1965) as tabulated in C. C. Norkin and D. J. White, *Measurement of Joint Motion: A
Guide to Goniometry* (F. A. Davis); both body models take their joint limits from it.
"""

from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxpose.body.joints import JOINT_INDEX
from jaxpose.core.vectors import unit_vectors

__all__ = [
    "RANGE_OF_MOTION_DEG",
    "Revolute",
    "KinematicTree",
    "anatomical",
    "limb_revolutes",
    "frame_from_axes",
    "torso_axes",
    "local_rotations",
    "chain",
    "points_on_parts",
    "limit_ramp",
]

RANGE_OF_MOTION_DEG: dict[str, tuple[float, float]] = {
    # (negative motion, positive motion) in degrees; the positive direction is named first.
    "shoulder_flexion": (-60.0, 180.0),  # extension 60, flexion 180
    "shoulder_internal_rotation": (-90.0, 70.0),  # external 90, internal 70
    # AAOS gives abduction 180 and no adduction from the neutral position (the trunk blocks it);
    # 30 degrees of adduction (a modelling choice) lets the arm cross in front of the body.
    "shoulder_abduction": (-30.0, 180.0),
    "elbow_flexion": (0.0, 150.0),
    "wrist_flexion": (-70.0, 80.0),  # extension 70, flexion 80
    "wrist_radial_deviation": (-30.0, 20.0),  # ulnar 30, radial 20
    "hip_flexion": (-30.0, 120.0),  # extension 30, flexion 120
    "hip_internal_rotation": (-45.0, 45.0),  # external 45, internal 45
    "hip_abduction": (-30.0, 45.0),  # adduction 30, abduction 45
    "knee_flexion": (0.0, 135.0),
    "ankle_dorsiflexion": (-50.0, 20.0),  # plantarflexion 50, dorsiflexion 20
    "foot_inversion": (-15.0, 35.0),  # eversion 15, inversion 35
    "trunk_flexion": (-25.0, 80.0),  # thoracolumbar extension 25, flexion 80
    "trunk_lateral_flexion": (-35.0, 35.0),
    "trunk_rotation": (-45.0, 45.0),
    "neck_flexion": (-45.0, 45.0),  # cervical extension 45, flexion 45
    "neck_lateral_flexion": (-45.0, 45.0),
    "neck_rotation": (-60.0, 60.0),
}
"""Normal active ranges of motion (AAOS 1965, as tabulated by Norkin & White), degrees."""


class Revolute(NamedTuple):
    """One rotational degree of freedom.

    Attributes:
        name: e.g. ``"l_shoulder_flexion"``.
        part: index of the part it rotates (relative to the part's parent).
        axis: unit rotation axis in the part's moving frame (rest-pose axes, right-hand rule).
        lower, upper: limits in radians.
    """

    name: str
    part: int
    axis: tuple[float, float, float]
    lower: float
    upper: float


class KinematicTree(NamedTuple):
    """A static tree of parts and the revolutes that move them (hashable: a static jit argument).

    Attributes:
        parts: part names; part 0 is the root.
        parents: parent index of each part, ``-1`` for the root, ``parents[i] < i``.
        dofs: the revolutes in angle-vector order; a part's revolutes are applied in this order.
    """

    parts: tuple[str, ...]
    parents: tuple[int, ...]
    dofs: tuple[Revolute, ...]

    @property
    def lower(self) -> np.ndarray:
        """``(A,)`` lower limits, radians."""
        return np.array([d.lower for d in self.dofs], np.float32)

    @property
    def upper(self) -> np.ndarray:
        """``(A,)`` upper limits, radians."""
        return np.array([d.upper for d in self.dofs], np.float32)

    @property
    def dof_names(self) -> tuple[str, ...]:
        return tuple(d.name for d in self.dofs)


def anatomical(name: str, motion: str, part: int, axis: tuple[float, float, float]) -> Revolute:
    """A :class:`Revolute` whose limits are :data:`RANGE_OF_MOTION_DEG` ``[motion]``."""
    lo, hi = RANGE_OF_MOTION_DEG[motion]
    return Revolute(name, part, axis, float(np.deg2rad(lo)), float(np.deg2rad(hi)))


def limb_revolutes(
    side: str, upper: int, lower: int, joint: str, hinge: str, hinge_axis: float
) -> tuple[Revolute, ...]:
    """The four revolutes of a limb: a ball joint and a hinge (paper 001: "four for each limb").

    The ball ``joint`` (``"shoulder"`` or ``"hip"``) rotates part ``upper`` by flexion (about
    ``-x``: a bone hanging down along ``-y`` swings forward), internal rotation (about the bone,
    ``-y`` on the left) and abduction (about ``z`` on the left: away from the midline), applied in
    that order: the intrinsic Euler angles ``"XYZ"`` up to signs. The ``hinge`` (``"elbow"``,
    ``"knee"``) rotates part ``lower`` about ``(hinge_axis, 0, 0)``: ``-1`` bends forward, ``+1``
    backward. ``side`` ``"r"`` mirrors the axes through the sagittal plane (``x -> -x``: the y
    and z axes flip), so that each positive angle is the same anatomical motion on both sides.
    """
    m = 1.0 if side == "l" else -1.0
    return (
        anatomical(f"{side}_{joint}_flexion", f"{joint}_flexion", upper, (-1.0, 0.0, 0.0)),
        anatomical(
            f"{side}_{joint}_internal_rotation", f"{joint}_internal_rotation", upper, (0.0, -m, 0.0)
        ),
        anatomical(f"{side}_{joint}_abduction", f"{joint}_abduction", upper, (0.0, 0.0, m)),
        anatomical(f"{side}_{hinge}_flexion", f"{hinge}_flexion", lower, (hinge_axis, 0.0, 0.0)),
    )


def frame_from_axes(
    up: Float[Array, "... 3"], left: Float[Array, "... 3"]
) -> Float[Array, "... 3 3"]:
    """Rotation whose columns are the part frame's axes ``(x, y, z)`` in the world: ``y`` along
    ``up``, ``x`` along ``left`` made orthogonal to it, ``z = x cross y`` (forward)."""
    up = unit_vectors(up)
    left = unit_vectors(left - jnp.sum(left * up, axis=-1, keepdims=True) * up)
    return jnp.stack([left, up, jnp.cross(left, up)], axis=-1)


def torso_axes(joints: Float[Array, "... 21 3"]) -> Float[Array, "... 3 3"]:
    """The torso's world rotation from mocap semantic joints (``SEMANTIC_JOINTS`` order).

    :func:`frame_from_axes` with ``y`` from the pelvis to the neck and ``x`` towards the left
    hip (the hip line made orthogonal to ``y``), ``z = x cross y`` forward: the root frame of
    paper 000's ten-part body (:mod:`jaxpose.body.parts10`) and of paper 001's trunk
    (:mod:`jaxpose.body.elliptic`), read off the same three joints the mocap always has.
    """
    return frame_from_axes(
        joints[..., JOINT_INDEX["neck"], :] - joints[..., JOINT_INDEX["pelvis"], :],
        joints[..., JOINT_INDEX["l_hip"], :] - joints[..., JOINT_INDEX["r_hip"], :],
    )


def _axis_rotations(axes: np.ndarray, angles: Float[Array, "... A"]) -> Float[Array, "... A 3 3"]:
    """Rodrigues: ``I + sin(q) K + (1 - cos(q)) K^2`` for unit ``axes`` (A, 3), angles radians."""
    k = np.zeros((len(axes), 3, 3), np.float32)
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    k = k - np.swapaxes(k, 1, 2)
    s, c = jnp.sin(angles)[..., None, None], jnp.cos(angles)[..., None, None]
    return jnp.eye(3, dtype=angles.dtype) + s * k + (1.0 - c) * (k @ k)


def local_rotations(
    tree: KinematicTree, angles: Float[Array, "... A"]
) -> Float[Array, "... P 3 3"]:
    """Each part's rotation relative to its parent: the product of its revolutes, in order.

    Args:
        tree: the static tree.
        angles: ``(..., A)`` radians, in ``tree.dofs`` order (unchecked: a kernel).

    Returns:
        ``(..., P, 3, 3)``; the identity for parts without revolutes.
    """
    axes = np.array([d.axis for d in tree.dofs], np.float32).reshape(-1, 3)
    each = _axis_rotations(axes, angles)
    eye = jnp.broadcast_to(jnp.eye(3, dtype=angles.dtype), angles.shape[:-1] + (3, 3))
    out = []
    for p in range(len(tree.parts)):
        rot = eye
        for i, dof in enumerate(tree.dofs):
            if dof.part == p:
                rot = rot @ each[..., i, :, :]
        out.append(rot)
    return jnp.stack(out, axis=-3)


def chain(
    parents: tuple[int, ...],
    local_R: Float[Array, "... P 3 3"],
    local_t: Float[Array, "... P 3"],
) -> tuple[Float[Array, "... P 3 3"], Float[Array, "... P 3"]]:
    """World transforms ``T_i = T_parent(i) [local_R_i | local_t_i]`` down a tree.

    ``local_t[i]`` is part ``i``'s origin (its proximal joint) in its parent's frame (metres);
    for the root (``parents[0] == -1``) the local transform is the world transform. Returns world
    rotations ``(..., P, 3, 3)`` and origins ``(..., P, 3)``: a point ``x`` of part ``i``'s frame
    lies at ``R[i] x + t[i]``. Leading dimensions of ``local_R`` and ``local_t`` broadcast.
    """
    rots: list[Array] = []
    origins: list[Array] = []
    for i, p in enumerate(parents):
        if p < 0:
            rots.append(local_R[..., i, :, :])
            origins.append(local_t[..., i, :])
        else:
            rots.append(rots[p] @ local_R[..., i, :, :])
            origins.append(origins[p] + jnp.einsum("...ij,...j->...i", rots[p], local_t[..., i, :]))
    batch = jnp.broadcast_shapes(local_R.shape[:-3], local_t.shape[:-2])
    rots = [jnp.broadcast_to(r, batch + (3, 3)) for r in rots]
    origins = [jnp.broadcast_to(o, batch + (3,)) for o in origins]
    return jnp.stack(rots, axis=-3), jnp.stack(origins, axis=-2)


def points_on_parts(
    R: Float[Array, "... P 3 3"],
    t: Float[Array, "... P 3"],
    part: np.ndarray,
    local: Float[Array, "... N 3"],
) -> Float[Array, "... N 3"]:
    """World positions ``R[part_n] local_n + t[part_n]`` of points fixed in part frames.

    ``part`` is ``(N,)`` integer part indices; ``local`` the points in those frames (metres).
    """
    return jnp.einsum("...nij,...nj->...ni", R[..., part, :, :], local) + t[..., part, :]


def limit_ramp(
    angles: Float[Array, "... A"], lower: Float[Array, " A"], upper: Float[Array, " A"]
) -> Float[Array, " ..."]:
    """Ramp energy ``sum_k max(0, lower_k - q_k) + max(0, q_k - upper_k)`` (radians).

    Zero inside the limits and rising linearly beyond them: paper 001 sec. 2.1 encodes prior
    knowledge on joint angles "using a ramp function at boundaries" (a negative log prior).
    """
    return jnp.sum(jnp.maximum(lower - angles, 0.0) + jnp.maximum(angles - upper, 0.0), axis=-1)
