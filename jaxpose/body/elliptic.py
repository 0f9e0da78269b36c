"""Paper 001's body: truncated elliptic cylinders on a 22-DOF kinematic tree.

Paper 001 sec. 2.1 represents the body "using truncated, elliptic cross-section cylinders with
constant, known size and shape", allows "no independent head, hand or foot motion", and
encodes the pose in 22 degrees of freedom, "3 root translations and 19 Euler angles (four for
each limb and three for the trunk)"; a surface point is a pair ``(b, omega_b)`` of a part and
its surface coordinates (length and angle for a cylinder), and "homogeneous, relative
transformations are chained together" to bring it into world co-ordinates. Joint angles carry a
ramp prior at their boundaries.

Parts (:data:`PARTS`, parents in brackets): ``trunk`` (root), ``head`` (rigidly on the trunk),
``l_upper_arm`` / ``r_upper_arm`` (trunk), ``l_lower_arm`` / ``r_lower_arm`` (upper arm),
``l_upper_leg`` / ``r_upper_leg`` (trunk), ``l_lower_leg`` / ``r_lower_leg`` (upper leg): the
10 parts of paper 000's body. Each part's frame has its origin at the proximal joint (the trunk's
at the pelvis, the head's at the neck); the cylinder axis runs along ``+y`` (trunk, head) or
``-y`` (limbs) for ``length`` metres; the elliptic cross-section has semi-axes ``a`` along the
frame's ``x`` (the subject's left in the rest pose) and ``b`` along ``z`` (forward). World and
rest-pose frames: ``x`` left, ``y`` up, ``z`` forward, metres; the rest pose (all DOF zero)
stands upright at the origin facing ``+z`` with the arms and legs hanging straight down.

The state vector ``dof`` (22,), index by index (:data:`DOF_NAMES`), angles in radians:

====  ===========================  ==========================================================
0-2   ``root_x/y/z``               pelvis position in the world (m), unbounded
3-5   ``trunk_yaw/pitch/roll``     trunk orientation, intrinsic Euler ``"YXZ"``: about the
                                   vertical ``y``, then the lateral ``x`` (+: lean forward),
                                   then ``z`` (+: lean to the right); not a joint: no limits
6-8   ``l_shoulder_*``             flexion (arm forward), internal rotation, abduction (arm
                                   out to the side) of the left upper arm
9     ``l_elbow_flexion``          hinge of the left lower arm
10-13 ``r_shoulder_*``, elbow      the same for the right arm
14-16 ``l_hip_*``                  flexion (thigh forward), internal rotation, abduction
17    ``l_knee_flexion``           hinge of the left lower leg (+: shank backward)
18-21 ``r_hip_*``, knee            the same for the right leg
====  ===========================  ==========================================================

Each three-angle joint rotates its part by ``Rx(+-q_flex) Ry(+-q_rot) Rz(+-q_abd)`` relative to
its parent (intrinsic Euler ``"XYZ"``, scipy's convention, with signs that make the positive
direction the same anatomical motion on both sides; the right side is the mirror image of the
left, so mirrored bodies have equal angles). This order is singular only at a long-axis rotation
of +-90 degrees, at or beyond the joint limits, and not in the T-pose or with the arm raised
forward. Joint limits (:data:`DOF_LOWER`, :data:`DOF_UPPER`) are the AAOS normal ranges of motion
of :data:`jaxpose.body.kinematic_tree.RANGE_OF_MOTION_DEG`; the trunk orientation and the root
translation are unlimited (the trunk angles are bounded by +-2 pi only to keep the solver's box
finite).

Joints (:data:`DEFINED_JOINTS`): the model places 17 of the 21 ``SEMANTIC_JOINTS``. Pelvis,
spine, neck, head and head top are points fixed on the rigid trunk; shoulders and hips are the
limbs' attachment points; elbows, wrists, knees and ankles are the limb ends. Hands and feet are
not modelled: ``l_hand`` / ``r_hand`` are placed at the wrists and ``l_toe`` / ``r_toe`` at the
ankles, and are excluded from fits.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from jaxpose._checks import check_array, check_int, host_values
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS, joint_indices
from jaxpose.body.kinematic_tree import (
    KinematicTree,
    Revolute,
    chain,
    limb_revolutes,
    limit_ramp,
    local_rotations,
    points_on_parts,
    torso_axes,
)
from jaxpose.body.parts10 import PART_NAMES, PART_PARENTS
from jaxpose.core.lsq import multistart_least_squares
from jaxpose.core.rotations import matrix_to_euler
from jaxpose.core.vectors import unit_vectors

__all__ = [
    "PARTS",
    "DOF_NAMES",
    "DOF_LOWER",
    "DOF_UPPER",
    "DEFINED_JOINTS",
    "TREE",
    "EllipticBody",
    "SurfaceCoords",
    "JointFit",
    "limit_penalty",
    "part_transforms",
    "joint_positions",
    "surface_points",
    "sample_surface",
    "fit_to_joints",
]

PARTS: tuple[str, ...] = ("trunk",) + PART_NAMES[1:]
"""Paper 000's ten parts (:data:`jaxpose.body.parts10.PART_NAMES`), the root called the trunk."""
_PARENTS = PART_PARENTS
_AXIS_DIR = np.array([1, 1, -1, -1, -1, -1, -1, -1, -1, -1], np.float32)  # cylinder axis: +-y
_TWO_PI = float(2 * np.pi)


TREE = KinematicTree(
    parts=PARTS,
    parents=_PARENTS,
    dofs=(
        Revolute("trunk_yaw", 0, (0.0, 1.0, 0.0), -_TWO_PI, _TWO_PI),
        Revolute("trunk_pitch", 0, (1.0, 0.0, 0.0), -_TWO_PI, _TWO_PI),
        Revolute("trunk_roll", 0, (0.0, 0.0, 1.0), -_TWO_PI, _TWO_PI),
        *limb_revolutes("l", 2, 3, "shoulder", "elbow", -1.0),
        *limb_revolutes("r", 4, 5, "shoulder", "elbow", -1.0),
        *limb_revolutes("l", 6, 7, "hip", "knee", 1.0),
        *limb_revolutes("r", 8, 9, "hip", "knee", 1.0),
    ),
)
"""The static part tree and its 19 Euler angles (``dof[3:]``)."""

DOF_NAMES: tuple[str, ...] = ("root_x", "root_y", "root_z") + TREE.dof_names
DOF_LOWER: np.ndarray = np.concatenate([np.full(3, -np.inf, np.float32), TREE.lower])
"""``(22,)`` lower bounds (m for the root translation, radians for the angles)."""
DOF_UPPER: np.ndarray = np.concatenate([np.full(3, np.inf, np.float32), TREE.upper])
"""``(22,)`` upper bounds."""

DEFINED_JOINTS: tuple[str, ...] = tuple(
    n for n in SEMANTIC_JOINTS if n not in ("l_hand", "r_hand", "l_toe", "r_toe")
)
_DEFINED = np.array(joint_indices(DEFINED_JOINTS))
_MIRROR = np.array([-1.0, 1.0, 1.0], np.float32)

# Which part each semantic joint is fixed to; its offset there is built by ``_joint_offsets``.
_JOINT_PART = np.array(
    [0, 0, 0, 0, 0]  # pelvis, spine, neck, head, head_top
    + [0, 3, 3, 3]
    + [0, 5, 5, 5]  # shoulder, elbow, wrist, hand (left, right)
    + [0, 7, 7, 7]
    + [0, 9, 9, 9]  # hip, knee, ankle, toe
)


class EllipticBody(eqx.Module):
    """Sizes of paper 001's body (constant per subject), metres.

    Attributes:
        length: ``(10,)`` length of each part's cylinder (:data:`PARTS` order); the trunk's is
            the pelvis-to-neck distance, the limbs' are their bone lengths.
        semi_axes: ``(10, 2)`` elliptic cross-section semi-axes ``(a, b)`` along the part
            frame's ``x`` (lateral) and ``z`` (forward).
        shoulder: ``(3,)`` left shoulder joint in the trunk frame (origin at the pelvis); the
            right one is its mirror image ``(-x, y, z)``.
        hip: ``(3,)`` left hip joint in the trunk frame; the right one mirrored.
        spine, head, head_top: ``(3,)`` those joints in the trunk frame (the neck is at
            ``(0, length[0], 0)``).
    """

    length: Float[Array, " 10"]
    semi_axes: Float[Array, "10 2"]
    shoulder: Float[Array, " 3"]
    hip: Float[Array, " 3"]
    spine: Float[Array, " 3"]
    head: Float[Array, " 3"]
    head_top: Float[Array, " 3"]

    def __init__(
        self,
        length: ArrayLike | None = None,
        semi_axes: ArrayLike | None = None,
        shoulder: ArrayLike | None = None,
        hip: ArrayLike | None = None,
        spine: ArrayLike | None = None,
        head: ArrayLike | None = None,
        head_top: ArrayLike | None = None,
    ):
        """Sizes, each defaulting to an adult of about 1.75 m stature (``_DEFAULT``)."""
        given = dict(
            length=length,
            semi_axes=semi_axes,
            shoulder=shoulder,
            hip=hip,
            spine=spine,
            head=head,
            head_top=head_top,
        )
        values = {k: _DEFAULT[k] if v is None else v for k, v in given.items()}
        self.length = check_array("length", values["length"], (10,), positive=True)
        self.semi_axes = check_array("semi_axes", values["semi_axes"], (10, 2), positive=True)
        for name in ("shoulder", "hip", "spine", "head", "head_top"):
            setattr(self, name, check_array(name, values[name], (3,)))

    @staticmethod
    def from_joints(joints: ArrayLike) -> EllipticBody:
        """Size the body from a mocap subject's joints ``(F, 21, 3)`` (metres, Y up).

        Part lengths are the medians over frames (and over both sides, the body is symmetric) of
        the bone lengths; the trunk landmarks are medians in the trunk frame of each frame
        (origin at the pelvis, ``y`` towards the neck, ``x`` towards the left hip), symmetrised.
        Joints do not show girth: the semi-axes are the defaults scaled by the ratio of the
        subject's pelvis-to-ankle-plus-trunk height to the default's.
        """
        joints = check_array("joints", joints, (None, len(SEMANTIC_JOINTS), 3))
        j = np.asarray(joints, np.float64)
        idx = JOINT_INDEX

        def bone(a: str, b: str) -> float:
            lengths = [
                np.linalg.norm(j[:, idx[s + b]] - j[:, idx[s + a]], axis=-1) for s in ("l_", "r_")
            ]
            return float(np.median(np.concatenate(lengths)))

        rot = np.asarray(torso_axes(jnp.asarray(j, jnp.float32)), np.float64)
        local = np.einsum("fji,fkj->fki", rot, j - j[:, idx["pelvis"]][:, None])
        med = np.median(local, axis=0)
        trunk = float(np.median(np.linalg.norm(local[:, idx["neck"]], axis=-1)))
        length = np.array(
            [
                trunk,
                float(
                    np.median(
                        np.linalg.norm(local[:, idx["head_top"]] - local[:, idx["neck"]], axis=-1)
                    )
                ),
                bone("shoulder", "elbow"),
                bone("elbow", "wrist"),
                bone("shoulder", "elbow"),
                bone("elbow", "wrist"),
                bone("hip", "knee"),
                bone("knee", "ankle"),
                bone("hip", "knee"),
                bone("knee", "ankle"),
            ]
        )

        def pair(name: str) -> np.ndarray:
            return 0.5 * (med[idx["l_" + name]] + _MIRROR * med[idx["r_" + name]])

        def central(name: str) -> np.ndarray:
            return med[idx[name]] * np.array([0.0, 1.0, 1.0])

        hip = pair("hip")
        default = _DEFAULT["length"]
        scale = (trunk - hip[1] + length[6] + length[7]) / (
            default[0] - _DEFAULT["hip"][1] + default[6] + default[7]
        )
        return EllipticBody(
            length=length,
            semi_axes=_DEFAULT["semi_axes"] * scale,
            shoulder=pair("shoulder"),
            hip=hip,
            spine=central("spine"),
            head=central("head"),
            head_top=central("head_top"),
        )


_DEFAULT = {
    # trunk, head, upper arm, lower arm (x2), upper leg, lower leg (x2)
    "length": np.array([0.48, 0.29, 0.29, 0.26, 0.29, 0.26, 0.42, 0.41, 0.42, 0.41], np.float32),
    "semi_axes": np.array(
        [[0.15, 0.10], [0.075, 0.095]]
        + [[0.045, 0.045], [0.035, 0.03]] * 2
        + [[0.07, 0.07], [0.05, 0.05]] * 2,
        np.float32,
    ),
    "shoulder": np.array([0.19, 0.42, 0.0], np.float32),
    "hip": np.array([0.09, -0.07, 0.0], np.float32),
    "spine": np.array([0.0, 0.22, 0.0], np.float32),
    "head": np.array([0.0, 0.60, 0.0], np.float32),
    "head_top": np.array([0.0, 0.77, 0.0], np.float32),
}


class SurfaceCoords(NamedTuple):
    """Surface coordinates ``(b, omega_b)`` of paper 001 sec. 2.1 for ``N`` points.

    Attributes:
        part: ``(N,)`` part index ``b`` (:data:`PARTS` order).
        u: ``(N,)`` position along the cylinder axis, 0 at the proximal end, 1 at the distal.
        theta: ``(N,)`` angle around the axis (radians), 0 towards the part frame's ``+x``,
            ``pi/2`` towards ``+z``.
    """

    part: Int[Array, " N"]
    u: Float[Array, " N"]
    theta: Float[Array, " N"]


class JointFit(NamedTuple):
    """Result of :func:`fit_to_joints`.

    Attributes:
        dof: ``(F, 22)`` the fitted state of each frame, within :data:`DOF_LOWER` /
            :data:`DOF_UPPER`.
        rms: ``(F,)`` root-mean-square distance (m) between the model's and the mocap
            :data:`DEFINED_JOINTS`.
    """

    dof: Float[Array, "F 22"]
    rms: Float[Array, " F"]


# ----------------------------------------------------------------------------- kernels


def _joint_offsets(body: EllipticBody) -> Float[Array, "21 3"]:
    """Each semantic joint in the frame of its ``_JOINT_PART``."""
    zero = jnp.zeros(3, body.length.dtype)

    def down(k: int) -> Array:
        return jnp.array([0.0, -1.0, 0.0]) * body.length[k]

    neck = jnp.array([0.0, 1.0, 0.0]) * body.length[0]
    rows = [zero, body.spine, neck, body.head, body.head_top]
    for sign, lower in ((1.0, 3), (-1.0, 5)):
        mirror = jnp.array([sign, 1.0, 1.0])
        rows += [mirror * body.shoulder, zero, down(lower), down(lower)]
    for sign, lower in ((1.0, 7), (-1.0, 9)):
        mirror = jnp.array([sign, 1.0, 1.0])
        rows += [mirror * body.hip, zero, down(lower), down(lower)]
    return jnp.stack(rows)


def _local_offsets(body: EllipticBody) -> Float[Array, "10 3"]:
    """Each part's origin (proximal joint) in its parent's frame; the trunk's is the root."""
    mirror = jnp.asarray(_MIRROR)

    def down(k: int) -> Array:
        return jnp.array([0.0, -1.0, 0.0]) * body.length[k]

    return jnp.stack(
        [
            jnp.zeros(3, body.length.dtype),
            jnp.array([0.0, 1.0, 0.0]) * body.length[0],
            body.shoulder,
            down(2),
            mirror * body.shoulder,
            down(4),
            body.hip,
            down(6),
            mirror * body.hip,
            down(8),
        ]
    )


def _transforms(body: EllipticBody, dof: Float[Array, "... 22"]):
    """World rotations ``(..., 10, 3, 3)`` and origins ``(..., 10, 3)`` of the parts."""
    local_R = local_rotations(TREE, dof[..., 3:])
    local_t = _local_offsets(body) + jnp.zeros(dof.shape[:-1] + (1, 3), dof.dtype)
    return chain(TREE.parents, local_R, local_t.at[..., 0, :].set(dof[..., :3]))


def _joints(body: EllipticBody, dof: Float[Array, "... 22"]) -> Float[Array, "... 21 3"]:
    R, t = _transforms(body, dof)
    offsets = jnp.broadcast_to(_joint_offsets(body), dof.shape[:-1] + (21, 3))
    return points_on_parts(R, t, _JOINT_PART, offsets)


def _surface(body: EllipticBody, dof, part, u, theta):
    """Points and outward unit normals ``(..., N, 3)`` of the cylinders' lateral surfaces."""
    R, t = _transforms(body, dof)
    a, b = body.semi_axes[part, 0], body.semi_axes[part, 1]
    c, s = jnp.cos(theta), jnp.sin(theta)
    along = jnp.asarray(_AXIS_DIR)[part] * u * body.length[part]
    local = jnp.stack([a * c, along, b * s], axis=-1)
    normal = jnp.stack([c / a, jnp.zeros_like(c), s / b], axis=-1)
    normal = unit_vectors(normal)
    batch = dof.shape[:-1] + local.shape
    points = points_on_parts(R, t, part, jnp.broadcast_to(local, batch))
    normals = jnp.einsum("...nij,...nj->...ni", R[..., part, :, :], normal)
    return points, normals


_part_transforms_jit = jax.jit(lambda body, dof: _transforms(body, dof))
_joint_positions_jit = jax.jit(lambda body, dof: _joints(body, dof))
_surface_jit = jax.jit(lambda body, dof, part, u, theta: _surface(body, dof, part, u, theta))


# ----------------------------------------------------------------------------- public API


def _body_arg(body) -> EllipticBody:
    if not isinstance(body, EllipticBody):
        raise ValueError(f"body: expected an EllipticBody, got {type(body).__name__}")
    return body


def _dof_arg(dof: ArrayLike) -> Array:
    return check_array("dof", dof, (..., len(DOF_NAMES)))


def limit_penalty(dof: ArrayLike) -> Float[Array, " ..."]:
    """Ramp prior energy of paper 001 sec. 2.1 for states ``(..., 22)``: radians outside limits.

    ``sum_k max(0, lower_k - q_k) + max(0, q_k - upper_k)`` over the 19 angles; zero inside the
    joint limits. Differentiable (subgradient at the boundaries).
    """
    dof = _dof_arg(dof)
    return limit_ramp(dof[..., 3:], jnp.asarray(TREE.lower), jnp.asarray(TREE.upper))


def part_transforms(
    body: EllipticBody, dof: ArrayLike
) -> tuple[Float[Array, "... 10 3 3"], Float[Array, "... 10 3"]]:
    """World rotation ``R`` (``(..., 10, 3, 3)``) and origin ``t`` (``(..., 10, 3)``, m) of
    each part for states ``dof`` (``(..., 22)``), by chained homogeneous transforms."""
    return _part_transforms_jit(_body_arg(body), _dof_arg(dof))


def joint_positions(body: EllipticBody, dof: ArrayLike) -> Float[Array, "... 21 3"]:
    """``SEMANTIC_JOINTS`` ``(..., 21, 3)`` (m) for states ``(..., 22)``; hands sit at the
    wrists and toes at the ankles (not modelled; see :data:`DEFINED_JOINTS`)."""
    return _joint_positions_jit(_body_arg(body), _dof_arg(dof))


def surface_points(
    body: EllipticBody, dof: ArrayLike, part: ArrayLike, u: ArrayLike, theta: ArrayLike
) -> tuple[Float[Array, "... N 3"], Float[Array, "... N 3"]]:
    """World points and outward unit normals of surface coordinates (paper 001 sec. 2.1).

    Args:
        body: the sizes.
        dof: ``(..., 22)`` states.
        part: ``(N,)`` integer part indices in ``[0, 10)``.
        u: ``(N,)`` positions along the axis in ``[0, 1]`` (0 at the proximal joint).
        theta: ``(N,)`` angles around the axis, radians.

    Returns:
        ``(points, normals)``, each ``(..., N, 3)``: ``R (a cos theta, +-u l, b sin theta) + t``
        and ``R`` times the normalised ``(cos theta / a, 0, sin theta / b)``.
    """
    body, dof = _body_arg(body), _dof_arg(dof)
    dims: dict[str, int] = {}
    part = check_array("part", part, ("N",), dims=dims, dtype="int")
    u = check_array("u", u, ("N",), dims=dims)
    theta = check_array("theta", theta, ("N",), dims=dims)
    p, uu = host_values(part), host_values(u)
    if p is not None and not np.all((p >= 0) & (p < len(PARTS))):
        raise ValueError(f"part: expected indices in [0, {len(PARTS)}), got {np.unique(p)}")
    if uu is not None and not np.all((uu >= 0) & (uu <= 1)):
        raise ValueError("u: expected positions along the axis in [0, 1]")
    return _surface_jit(body, dof, part, u, theta)


def sample_surface(body: EllipticBody, n_len: int, n_ang: int) -> SurfaceCoords:
    """A regular grid of surface coordinates on every part: ``N = 10 * n_len * n_ang`` points.

    ``u`` at the centres ``(i + 0.5) / n_len`` of ``n_len`` equal slices, ``theta`` at
    ``2 pi k / n_ang``; ordered part-major, then ``u``, then ``theta``.
    """
    body = _body_arg(body)
    n_len = check_int("n_len", n_len, minimum=1)
    n_ang = check_int("n_ang", n_ang, minimum=1)
    part, i, k = np.meshgrid(
        np.arange(len(PARTS)), np.arange(n_len), np.arange(n_ang), indexing="ij"
    )
    return SurfaceCoords(
        part=jnp.asarray(part.ravel(), jnp.int32),
        u=jnp.asarray((i.ravel() + 0.5) / n_len, body.length.dtype),
        theta=jnp.asarray(2 * np.pi * k.ravel() / n_ang, body.length.dtype),
    )


# ----------------------------------------------------------------------------- mocap fit


_LIMBS = (  # (proximal, middle, distal joint, first DOF index, hinge axis sign)
    ("l_shoulder", "l_elbow", "l_wrist", 6, -1.0),
    ("r_shoulder", "r_elbow", "r_wrist", 10, -1.0),
    ("l_hip", "l_knee", "l_ankle", 14, 1.0),
    ("r_hip", "r_knee", "r_ankle", 18, 1.0),
)
_START_ROTATIONS = (None, 0.0, -0.6, 0.6)  # radians; see fit_to_joints
_STRAIGHT = float(np.sin(np.deg2rad(2.0)))  # below this bend the hinge axis is not trusted


def _aimed(d: Float[Array, "F 3"], first: int, rotation: float) -> Float[Array, "F 3"]:
    """Ball-joint angles with long-axis rotation ``rotation`` (radians) that point the bone along
    unit ``d`` (parent frame).

    With Euler angles ``(ax, ay, az)``, ``R (0, -1, 0) = Rx(ax) (sin az cos ay, -cos az,
    -sin az sin ay)``: ``az`` matches ``d_x`` (two solutions, ``cos az`` of either sign) and
    ``ax`` turns the remaining ``(y, z)`` pair onto ``d``'s. Of the two, the one inside the
    joint limits is returned, else the first. ``first``: index of the flexion angle in ``dof``.
    """
    signs = np.array([sum(TREE.dofs[first - 3 + k].axis) for k in range(3)], np.float32)
    lower, upper = DOF_LOWER[first : first + 3], DOF_UPPER[first : first + 3]
    ay = signs[1] * rotation
    sin_az = jnp.clip(d[:, 0] / np.cos(ay), -1.0, 1.0)
    near_az = jnp.arcsin(sin_az)
    far_az = jnp.where(near_az >= 0, np.pi - near_az, -np.pi - near_az)

    def solve(az):
        ax = jnp.arctan2(d[:, 2], d[:, 1]) - jnp.arctan2(-jnp.sin(az) * np.sin(ay), -jnp.cos(az))
        ax = (ax + np.pi) % (2 * np.pi) - np.pi
        return jnp.stack([ax, jnp.full_like(az, ay), az], -1) * signs

    def inside(q):
        return jnp.all((q >= lower) & (q <= upper), axis=-1, keepdims=True)

    near, far = solve(near_az), solve(far_az)
    return jnp.where(inside(near) | ~inside(far), near, far)


def _initial_dof(joints: Float[Array, "F 21 3"], rotation: float | None) -> Float[Array, "F 22"]:
    """Closed-form start: the trunk frame from the pelvis, neck and hips; each limb's ball-joint
    angles from its bone direction, and its hinge angle from the bend.

    For a limb bent by more than 2 degrees the ball-joint rotation (in the trunk frame) also
    puts the hinge axis along the normal of the mocap hinge plane, read as the joint's Euler
    angles: exact for a rigid-trunk pose. Nearly straight limbs (whose long-axis rotation is not
    observable) take zero long-axis rotation instead, and every limb takes ``rotation``
    (radians) unless it is ``None``.
    """
    j = JOINT_INDEX
    trunk = torso_axes(joints)
    columns = [joints[:, j["pelvis"]], matrix_to_euler(trunk, "YXZ")]
    for prox, mid, dist, first, hinge in _LIMBS:
        upper = joints[:, j[mid]] - joints[:, j[prox]]
        lower = joints[:, j[dist]] - joints[:, j[mid]]
        upper = upper / jnp.linalg.norm(upper, axis=-1, keepdims=True)
        lower = lower / jnp.linalg.norm(lower, axis=-1, keepdims=True)
        normal = jnp.cross(upper, lower)
        sin_bend = jnp.linalg.norm(normal, axis=-1, keepdims=True)
        x_axis = hinge * normal / jnp.maximum(sin_bend, 1e-12)
        world = jnp.stack([x_axis, -upper, jnp.cross(x_axis, -upper)], axis=-1)
        euler = matrix_to_euler(jnp.einsum("fji,fjk->fik", trunk, world), "XYZ")
        signs = np.array([sum(TREE.dofs[first - 3 + k].axis) for k in range(3)], np.float32)
        d = jnp.einsum("fji,fj->fi", trunk, upper)
        if rotation is None:
            ball = jnp.where(sin_bend <= _STRAIGHT, _aimed(d, first, 0.0), euler * signs)
        else:
            ball = _aimed(d, first, rotation)
        bend = jnp.arctan2(sin_bend[:, 0], jnp.sum(upper * lower, axis=-1))
        columns += [ball, bend[:, None]]
    return jnp.concatenate(columns, axis=-1)


def _residual(dof: Float[Array, " 22"], args) -> Float[Array, " 51"]:
    body, target = args
    return (_joints(body, dof)[_DEFINED] - target).ravel()


_FIT_BLOCK = 16


@partial(jax.jit, static_argnames="max_steps")
def _fit(body: EllipticBody, joints: Float[Array, "F 21 3"], max_steps: int) -> JointFit:
    lower, upper = jnp.asarray(DOF_LOWER), jnp.asarray(DOF_UPPER)
    starts = jnp.stack(
        [jnp.clip(_initial_dof(joints, r), lower, upper) for r in _START_ROTATIONS], axis=1
    )
    targets = joints[:, _DEFINED]

    def one(s, target):
        return multistart_least_squares(
            _residual, s, (body, target), lower=DOF_LOWER, upper=DOF_UPPER, max_steps=max_steps
        ).best_value

    dof = jax.vmap(one)(starts, targets)
    err = _joints(body, dof)[:, _DEFINED] - targets
    return JointFit(dof, jnp.sqrt(jnp.mean(jnp.sum(err**2, axis=-1), axis=-1)))


def fit_to_joints(body: EllipticBody, joints: ArrayLike, *, max_steps: int = 200) -> JointFit:
    """Convert mocap frames to the 22-DOF state by bounded least squares (ground truth and
    initialisation for paper 001's tracker).

    Per frame, minimises ``0.5 * sum ||model_joint - mocap_joint||^2`` over the 17
    :data:`DEFINED_JOINTS` within :data:`DOF_LOWER` / :data:`DOF_UPPER`, with
    :func:`jaxpose.core.lsq.multistart_least_squares` (projected Levenberg-Marquardt) from four
    closed-form starts, clipped into the limits: the trunk frame from the pelvis, neck and hips,
    and limb rotations from the bone directions and either the hinge planes or a fixed
    long-axis rotation of 0 or +-0.6 rad (for nearly straight or hyperextended limbs, whose
    hinge plane is unknown or flipped). Exact, up to rounding, for
    joints of this model; frames are solved at once (vmap).

    Args:
        body: the subject's sizes (e.g. :meth:`EllipticBody.from_joints` of the same clip).
        joints: ``(F, 21, 3)`` mocap joints in metres, Y up (hands and toes are ignored).
        max_steps: step budget per start.

    Returns:
        :class:`JointFit` with the states and the per-frame residual RMS (m).
    """
    body = _body_arg(body)
    joints = check_array("joints", joints, (None, len(SEMANTIC_JOINTS), 3))
    max_steps = check_int("max_steps", max_steps, minimum=1)
    # Pad the frames to a multiple of _FIT_BLOCK by repeating the last one, so that clips of
    # any length share one compiled solve (repeats converge exactly like the frame they copy).
    n_frames = joints.shape[0]
    padded = jnp.concatenate(
        [joints, jnp.repeat(joints[-1:], -n_frames % _FIT_BLOCK, axis=0)], axis=0
    )
    fit = _fit(body, padded, max_steps)
    return JointFit(fit.dof[:n_frames], fit.rms[:n_frames])
