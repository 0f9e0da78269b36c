"""Paper 002's skeleton and coarse shape: tapered cylinders on a tree of revolute joints.

Paper 002 sec. 3 models "the space of human skeletons" by the lengths of the skeletal links and
the coarse body by "parameters L = [l r1 r2]", "the length and the two radii of the tapered
cylindrical human parts"; sec. 5 poses it by joint angles kept within ``theta_min <= theta <=
theta_max`` (eq. 7, solved by Levenberg-Marquardt on end-effector positions, which needs the
Jacobian of the joints with respect to the angles) and penalises self-intersection by a cost
"proportional to (R1 + R2 - D)" where ``D`` is "the shortest distance between the two axes of
the cylindrical body parts of radii R1 and R2".

Parts (:data:`PARTS`; 16, so that all 21 ``SEMANTIC_JOINTS`` are part ends), each running from
its proximal joint (the part frame's origin) to its distal joint:

==============  ====================  ===========  =============================
part            from -> to            parent       revolutes (applied in order)
==============  ====================  ===========  =============================
abdomen (root)  pelvis -> spine       --           none: moved by ``root_pose``
thorax          spine -> neck         abdomen      spine flexion, rotation, lateral flexion
neck            neck -> head          thorax       neck flexion, rotation, lateral flexion
head            head -> head_top      neck         none (rigid on the neck)
upper_arm       shoulder -> elbow     thorax       shoulder flexion, internal rotation, abduction
forearm         elbow -> wrist        upper_arm    elbow flexion
hand            wrist -> hand         forearm      wrist flexion, radial deviation
thigh           hip -> knee           abdomen      hip flexion, internal rotation, abduction
shin            knee -> ankle         thigh        knee flexion
foot            ankle -> toe          shin         ankle dorsiflexion, foot inversion
==============  ====================  ===========  =============================

(arms and legs once per side, ``l_`` then ``r_``): 30 angles (:data:`ANGLE_NAMES`), radians.
The shoulders are offset from the neck joint (``shoulder``, in the thorax frame) and the hips
from the pelvis (``hip``, in the abdomen frame); the right side mirrors the left (``x -> -x``).

Frames: ``x`` the subject's left, ``y`` up, ``z`` forward, metres. The rest pose (all angles
zero, identity ``root_pose``) stands upright facing ``+z``: trunk, neck and head along ``+y``,
arms and legs hanging along ``-y`` (palms facing the thighs), feet pointing along ``+z``. Each
revolute turns its part about an axis of the part's moving frame; the signs make every positive
angle the anatomical motion it is named after on both sides (flexion forward, abduction away
from the midline, lateral flexion to the subject's left, rotation of the trunk and neck to the
left). Three-angle joints are intrinsic Euler ``"XYZ"`` (up to signs), singular only at a long-axis
rotation of +-90 degrees. Limits (:data:`ANGLE_LOWER`, :data:`ANGLE_UPPER`) are the AAOS normal
ranges of motion of :data:`jaxpose.body.kinematic_tree.RANGE_OF_MOTION_DEG`.

``root_pose`` is an :class:`jaxpose.core.rigid.SE3` or its ``(..., 7)`` ``wxyz_xyz`` vector:
the abdomen frame in the world (the pelvis at its translation).
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, host_values
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS
from jaxpose.body.kinematic_tree import (
    KinematicTree,
    anatomical,
    chain,
    frame_from_axes,
    limb_revolutes,
    local_rotations,
)
from jaxpose.core.rigid import SE3
from jaxpose.core.rotations import quat_to_matrix

__all__ = [
    "PARTS",
    "ANGLE_NAMES",
    "ANGLE_LOWER",
    "ANGLE_UPPER",
    "PENETRATION_PAIRS",
    "TREE",
    "TaperedSkeleton",
    "TaperedPose",
    "SegmentClosest",
    "forward_kinematics",
    "jacobian",
    "clip_to_limits",
    "segment_distance",
    "self_penetration",
]

PARTS: tuple[str, ...] = (
    "abdomen",
    "thorax",
    "neck",
    "head",
    "l_upper_arm",
    "l_forearm",
    "l_hand",
    "r_upper_arm",
    "r_forearm",
    "r_hand",
    "l_thigh",
    "l_shin",
    "l_foot",
    "r_thigh",
    "r_shin",
    "r_foot",
)
_P = {name: i for i, name in enumerate(PARTS)}
_PARENTS = (-1, 0, 1, 2, 1, 4, 5, 1, 7, 8, 0, 10, 11, 0, 13, 14)
_UP, _DOWN, _FORWARD = (0.0, 1.0, 0.0), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)
_REST_DIR = np.array([_UP] * 4 + [_DOWN] * 12, np.float32)
_REST_DIR[[_P["l_foot"], _P["r_foot"]]] = _FORWARD
_MIRROR = np.array([-1.0, 1.0, 1.0], np.float32)


def _spine(prefix: str, motion: str, part: int):
    return (
        anatomical(f"{prefix}_flexion", f"{motion}_flexion", part, (1.0, 0.0, 0.0)),
        anatomical(f"{prefix}_rotation", f"{motion}_rotation", part, (0.0, 1.0, 0.0)),
        anatomical(
            f"{prefix}_lateral_flexion", f"{motion}_lateral_flexion", part, (0.0, 0.0, -1.0)
        ),
    )


def _distal(side: str, part: int, first: tuple[str, str], second: tuple[str, str], axes):
    """Two revolutes of a hand or foot; ``axes`` for the left side, mirrored for the right."""
    m = np.array([1.0, 1.0, 1.0] if side == "l" else [1.0, -1.0, -1.0])
    return tuple(
        anatomical(
            f"{side}_{name}", motion, part, tuple(float(v) + 0.0 for v in m * np.array(axis))
        )
        for (name, motion), axis in zip((first, second), axes, strict=True)
    )


def _side(side: str):
    p = {k: _P[f"{side}_{k}"] for k in ("upper_arm", "forearm", "hand", "thigh", "shin", "foot")}
    return {
        "arm": limb_revolutes(side, p["upper_arm"], p["forearm"], "shoulder", "elbow", -1.0),
        "wrist": _distal(
            side,
            p["hand"],
            ("wrist_flexion", "wrist_flexion"),
            ("wrist_radial_deviation", "wrist_radial_deviation"),
            ((0.0, 0.0, -1.0), (-1.0, 0.0, 0.0)),
        ),
        "leg": limb_revolutes(side, p["thigh"], p["shin"], "hip", "knee", 1.0),
        "ankle": _distal(
            side,
            p["foot"],
            ("ankle_dorsiflexion", "ankle_dorsiflexion"),
            ("foot_inversion", "foot_inversion"),
            ((-1.0, 0.0, 0.0), (0.0, 0.0, -1.0)),
        ),
    }


_LEFT, _RIGHT = _side("l"), _side("r")
TREE = KinematicTree(
    parts=PARTS,
    parents=_PARENTS,
    dofs=(
        *_spine("spine", "trunk", _P["thorax"]),
        *_spine("neck", "neck", _P["neck"]),
        *_LEFT["arm"],
        *_LEFT["wrist"],
        *_RIGHT["arm"],
        *_RIGHT["wrist"],
        *_LEFT["leg"],
        *_LEFT["ankle"],
        *_RIGHT["leg"],
        *_RIGHT["ankle"],
    ),
)
"""The static part tree and its 30 revolutes."""

ANGLE_NAMES: tuple[str, ...] = TREE.dof_names
ANGLE_LOWER: np.ndarray = TREE.lower
"""``(30,)`` lower joint limits, radians."""
ANGLE_UPPER: np.ndarray = TREE.upper
"""``(30,)`` upper joint limits, radians."""

PENETRATION_PAIRS: np.ndarray = np.array(
    [
        (i, j)
        for i in range(len(PARTS))
        for j in range(i + 1, len(PARTS))
        if _PARENTS[j] != i and _PARENTS[i] != j
    ],
    np.int32,
)
"""``(K, 2)`` the part pairs checked for self-penetration: all pairs but parent and child."""

_PART_JOINTS: tuple[tuple[str, str], ...] = (
    ("pelvis", "spine"),
    ("spine", "neck"),
    ("neck", "head"),
    ("head", "head_top"),
    *[
        (f"{s}_{a}", f"{s}_{b}")
        for s in ("l", "r")
        for a, b in (("shoulder", "elbow"), ("elbow", "wrist"), ("wrist", "hand"))
    ],
    *[
        (f"{s}_{a}", f"{s}_{b}")
        for s in ("l", "r")
        for a, b in (("hip", "knee"), ("knee", "ankle"), ("ankle", "toe"))
    ],
)
"""The (proximal, distal) semantic joints of each part."""


def _joint_source(name: str) -> int:
    """Index of ``name`` in ``concat(start, end)`` of the parts: a part start if it is one."""
    starts = [a for a, _ in _PART_JOINTS]
    if name in starts:
        return starts.index(name)
    return len(PARTS) + [b for _, b in _PART_JOINTS].index(name)


_JOINT_SOURCE = np.array([_joint_source(n) for n in SEMANTIC_JOINTS])


class TaperedSkeleton(eqx.Module):
    """Link lengths and coarse shape of paper 002 (metres).

    Attributes:
        parts: ``(16, 3)`` per part ``[l, r1, r2]`` (:data:`PARTS` order): length, radius at
            the proximal joint, radius at the distal joint.
        shoulder: ``(3,)`` left shoulder relative to the neck joint, thorax frame; right mirrored.
        hip: ``(3,)`` left hip relative to the pelvis, abdomen frame; right mirrored.
    """

    parts: Float[Array, "16 3"]
    shoulder: Float[Array, " 3"]
    hip: Float[Array, " 3"]

    def __init__(
        self,
        parts: ArrayLike | None = None,
        shoulder: ArrayLike | None = None,
        hip: ArrayLike | None = None,
    ):
        """Sizes, each defaulting to an adult of about 1.75 m stature whose rest pose is free
        of self-penetration."""
        self.parts = check_array(
            "parts", _DEFAULT["parts"] if parts is None else parts, (len(PARTS), 3), positive=True
        )
        self.shoulder = check_array(
            "shoulder", _DEFAULT["shoulder"] if shoulder is None else shoulder, (3,)
        )
        self.hip = check_array("hip", _DEFAULT["hip"] if hip is None else hip, (3,))

    @staticmethod
    def from_joints(joints: ArrayLike) -> TaperedSkeleton:
        """Size the skeleton from a mocap subject's joints ``(F, 21, 3)`` (metres, Y up).

        Lengths are the medians over frames (and both sides) of the joint-to-joint distances;
        the shoulder (hip) offset is the median, in the thorax (abdomen) frame of each frame, of
        the shoulder relative to the neck (hip relative to the pelvis), symmetrised. Joints do
        not show girth: the radii are the defaults scaled by the ratio of pelvis-to-head-top
        plus leg length to the default's.
        """
        joints = check_array("joints", joints, (None, len(SEMANTIC_JOINTS), 3))
        j = np.asarray(joints, np.float64)
        idx = JOINT_INDEX

        def at(name: str) -> np.ndarray:
            return j[:, idx[name]]

        def bone(k: int) -> np.ndarray:
            a, b = _PART_JOINTS[k]
            return np.linalg.norm(at(b) - at(a), axis=-1)

        # both sides pooled: the skeleton is symmetric
        twin = {
            k: PARTS.index("r_" + p[2:] if p[0] == "l" else "l_" + p[2:])
            for k, p in enumerate(PARTS)
            if p[:2] in ("l_", "r_")
        }
        lengths = np.array(
            [np.median(np.concatenate([bone(k), bone(twin.get(k, k))])) for k in range(len(PARTS))]
        )

        def offset(origin, up_from, up_to, side_joint):
            frame = np.asarray(
                frame_from_axes(
                    jnp.asarray(at(up_to) - at(up_from), jnp.float32),
                    jnp.asarray(at("l_" + side_joint) - at("r_" + side_joint), jnp.float32),
                )
            )
            local = [
                np.einsum("fji,fj->fi", frame, at(s + side_joint) - at(origin))
                for s in ("l_", "r_")
            ]
            return 0.5 * (np.median(local[0], axis=0) + _MIRROR * np.median(local[1], axis=0))

        shoulder = offset("neck", "spine", "neck", "shoulder")
        hip = offset("pelvis", "pelvis", "spine", "hip")
        default = _DEFAULT["parts"][:, 0]
        legs = [_P["l_thigh"], _P["l_shin"]]
        trunk = [_P["abdomen"], _P["thorax"], _P["neck"], _P["head"]]
        scale = (lengths[trunk].sum() + lengths[legs].sum() - hip[1]) / (
            default[trunk].sum() + default[legs].sum() - _DEFAULT["hip"][1]
        )
        parts = np.concatenate([lengths[:, None], _DEFAULT["parts"][:, 1:] * scale], axis=1)
        return TaperedSkeleton(parts=parts, shoulder=shoulder, hip=hip)


_DEFAULT = {
    "parts": np.array(
        [
            [0.22, 0.12, 0.125],  # abdomen
            [0.26, 0.13, 0.06],  # thorax
            [0.12, 0.05, 0.05],  # neck
            [0.17, 0.05, 0.09],  # head
        ]
        + [[0.29, 0.045, 0.035], [0.26, 0.035, 0.028], [0.09, 0.025, 0.02]] * 2  # arms
        + [[0.42, 0.06, 0.045], [0.41, 0.045, 0.035], [0.14, 0.035, 0.03]] * 2,  # legs
        np.float32,
    ),
    "shoulder": np.array([0.19, -0.06, 0.0], np.float32),
    "hip": np.array([0.09, -0.07, 0.0], np.float32),
}


class TaperedPose(NamedTuple):
    """Joints and part axes of a posed skeleton (leading batch axes ``...``), metres.

    Attributes:
        joints: ``(..., 21, 3)`` all ``SEMANTIC_JOINTS``.
        start: ``(..., 16, 3)`` each part's proximal joint (the axis start).
        end: ``(..., 16, 3)`` each part's distal joint (the axis end).
        radii: ``(..., 16, 2)`` ``(r1, r2)`` at ``start`` and ``end``.
    """

    joints: Float[Array, "... 21 3"]
    start: Float[Array, "... 16 3"]
    end: Float[Array, "... 16 3"]
    radii: Float[Array, "... 16 2"]


class SegmentClosest(NamedTuple):
    """Closest points of segments ``p(s) = p0 + s (p1 - p0)`` and ``q(t) = q0 + t (q1 - q0)``.

    Attributes:
        distance: ``(...)`` the shortest distance between the two segments.
        s, t: ``(...)`` parameters in ``[0, 1]`` of a closest pair of points.
    """

    distance: Float[Array, " ..."]
    s: Float[Array, " ..."]
    t: Float[Array, " ..."]


# ----------------------------------------------------------------------------- kernels


def _local_offsets(skel: TaperedSkeleton) -> tuple[Float[Array, "16 3"], Float[Array, "16 3"]]:
    """Each part's origin in its parent's frame (the root's is set from the root pose), and
    each part's axis ``l * rest direction`` in its own frame."""
    tip = skel.parts[:, :1] * jnp.asarray(_REST_DIR)  # (16, 3) part axis in its own frame
    rows = []
    for i, p in enumerate(_PARENTS):
        name = PARTS[i]
        if p < 0 or name.endswith("thigh"):
            rows.append(jnp.zeros(3, skel.parts.dtype))
        else:
            rows.append(tip[p])
        if name.endswith("upper_arm"):
            rows[-1] = rows[-1] + skel.shoulder * (_MIRROR if name[0] == "r" else 1.0)
        elif name.endswith("thigh"):
            rows[-1] = rows[-1] + skel.hip * (_MIRROR if name[0] == "r" else 1.0)
    return jnp.stack(rows), tip


def _fk(skel: TaperedSkeleton, root: Float[Array, "... 7"], angles: Float[Array, "... A"]):
    batch = jnp.broadcast_shapes(root.shape[:-1], angles.shape[:-1])
    root = jnp.broadcast_to(root, batch + (7,))
    angles = jnp.broadcast_to(angles, batch + (angles.shape[-1],))
    offsets, tip = _local_offsets(skel)
    local_R = local_rotations(TREE, angles)
    local_R = local_R.at[..., 0, :, :].set(quat_to_matrix(root[..., :4]))
    local_t = offsets + jnp.zeros(batch + (1, 3), offsets.dtype)
    R, start = chain(TREE.parents, local_R, local_t.at[..., 0, :].set(root[..., 4:]))
    end = start + jnp.einsum("...pij,pj->...pi", R, tip)
    joints = jnp.concatenate([start, end], axis=-2)[..., _JOINT_SOURCE, :]
    radii = jnp.broadcast_to(skel.parts[:, 1:], batch + (len(PARTS), 2))
    return TaperedPose(joints, start, end, radii)


def _closest(p0, p1, q0, q1) -> SegmentClosest:
    """Closest points of two segments of nonzero length.

    Minimises ``|p0 + s d1 - q0 - t d2|^2`` over the unit square: the unconstrained minimiser
    in ``s`` (0 for parallel segments), clamped; then ``t`` for that ``s``, clamped, and ``s``
    recomputed for a clamped ``t``; each step is the exact minimiser of the convex quadratic on
    the active edge, which gives the constrained minimum.
    """
    d1, d2, r = p1 - p0, q1 - q0, p0 - q0
    a = jnp.sum(d1 * d1, axis=-1)
    e = jnp.sum(d2 * d2, axis=-1)
    b = jnp.sum(d1 * d2, axis=-1)
    c = jnp.sum(d1 * r, axis=-1)
    f = jnp.sum(d2 * r, axis=-1)
    denom = a * e - b * b
    parallel = denom <= 1e-7 * a * e
    s = jnp.where(parallel, 0.0, jnp.clip((b * f - c * e) / jnp.where(parallel, 1.0, denom), 0, 1))
    t = (b * s + f) / e
    s = jnp.where(t < 0, jnp.clip(-c / a, 0, 1), jnp.where(t > 1, jnp.clip((b - c) / a, 0, 1), s))
    t = jnp.clip(t, 0, 1)
    gap = p0 + s[..., None] * d1 - q0 - t[..., None] * d2
    sq = jnp.sum(gap * gap, axis=-1)
    # sqrt with a finite gradient at touching axes
    distance = jnp.where(sq > 0, jnp.sqrt(jnp.where(sq > 0, sq, 1.0)), 0.0)
    return SegmentClosest(distance, s, t)


def _penetration(pose: TaperedPose) -> Float[Array, " ..."]:
    i, j = PENETRATION_PAIRS[:, 0], PENETRATION_PAIRS[:, 1]
    hit = _closest(
        pose.start[..., i, :], pose.end[..., i, :], pose.start[..., j, :], pose.end[..., j, :]
    )
    r_i = pose.radii[..., i, 0] + hit.s * (pose.radii[..., i, 1] - pose.radii[..., i, 0])
    r_j = pose.radii[..., j, 0] + hit.t * (pose.radii[..., j, 1] - pose.radii[..., j, 0])
    return jnp.sum(jnp.maximum(r_i + r_j - hit.distance, 0.0), axis=-1)


def _joints_single(skel, root, angles):
    return _fk(skel, root, angles).joints


def _jac(skel, root, angles):
    batch = jnp.broadcast_shapes(root.shape[:-1], angles.shape[:-1])
    flat_root = jnp.broadcast_to(root, batch + (7,)).reshape(-1, 7)
    flat_angles = jnp.broadcast_to(angles, batch + angles.shape[-1:]).reshape(-1, angles.shape[-1])
    each = jax.vmap(jax.jacfwd(_joints_single, argnums=2), in_axes=(None, 0, 0))
    return each(skel, flat_root, flat_angles).reshape(batch + (21, 3, angles.shape[-1]))


_fk_jit = jax.jit(lambda skel, root, angles: _fk(skel, root, angles))
_jac_jit = jax.jit(lambda skel, root, angles: _jac(skel, root, angles))
_penetration_jit = jax.jit(lambda skel, root, angles: _penetration(_fk(skel, root, angles)))
_closest_jit = jax.jit(lambda p0, p1, q0, q1: _closest(p0, p1, q0, q1))


# ----------------------------------------------------------------------------- public API


def _args(skel, root_pose, angles) -> tuple[TaperedSkeleton, Array, Array]:
    if not isinstance(skel, TaperedSkeleton):
        raise ValueError(f"skel: expected a TaperedSkeleton, got {type(skel).__name__}")
    if isinstance(root_pose, SE3):
        root_pose = root_pose.wxyz_xyz
    root = check_array("root_pose", root_pose, (..., 7))
    values = host_values(root)
    if values is not None and not np.all(
        np.abs(np.linalg.norm(values[..., :4], axis=-1) - 1) < 1e-3
    ):
        raise ValueError("root_pose: expected a unit quaternion part (wxyz_xyz, norm within 1e-3)")
    angles = check_array("angles", angles, (..., len(ANGLE_NAMES)))
    try:
        jnp.broadcast_shapes(root.shape[:-1], angles.shape[:-1])
    except ValueError:
        raise ValueError(
            f"root_pose, angles: leading batch shapes {root.shape[:-1]} and "
            f"{angles.shape[:-1]} do not broadcast"
        ) from None
    return skel, root, angles


def forward_kinematics(skel: TaperedSkeleton, root_pose, angles: ArrayLike) -> TaperedPose:
    """Joints and part axes for ``angles`` (``(..., 30)``, radians) and ``root_pose``.

    ``root_pose``: :class:`SE3` or ``(..., 7)`` ``wxyz_xyz`` (unit quaternion), the abdomen
    frame in the world; leading batch shapes broadcast. Returns a :class:`TaperedPose`.
    """
    return _fk_jit(*_args(skel, root_pose, angles))


def jacobian(skel: TaperedSkeleton, root_pose, angles: ArrayLike) -> Float[Array, "... 21 3 30"]:
    """``d joints / d angles`` (``(..., 21, 3, 30)``, metres per radian) by forward-mode AD.

    The Jacobian of paper 002 sec. 5 (the spatial prior's covariance ``J Sigma J^T`` and the
    Levenberg-Marquardt solve of eq. 7). Arguments as :func:`forward_kinematics`.
    """
    return _jac_jit(*_args(skel, root_pose, angles))


def clip_to_limits(angles: ArrayLike) -> Float[Array, "... 30"]:
    """``angles`` (``(..., 30)``) clipped into ``[ANGLE_LOWER, ANGLE_UPPER]`` (eq. 7's box)."""
    angles = check_array("angles", angles, (..., len(ANGLE_NAMES)))
    return jnp.clip(angles, jnp.asarray(ANGLE_LOWER), jnp.asarray(ANGLE_UPPER))


def segment_distance(p0: ArrayLike, p1: ArrayLike, q0: ArrayLike, q1: ArrayLike) -> SegmentClosest:
    """Shortest distance between segments ``[p0, p1]`` and ``[q0, q1]`` (``(..., 3)`` each,
    broadcast; nonzero lengths) and the parameters of a closest pair of points."""
    dims: dict[str, int] = {}
    pts = [
        check_array(n, v, (..., 3), dims=dims)
        for n, v in zip(("p0", "p1", "q0", "q1"), (p0, p1, q0, q1), strict=True)
    ]
    for name, a, b in (("p1", pts[0], pts[1]), ("q1", pts[2], pts[3])):
        a, b = host_values(a), host_values(b)
        if a is not None and b is not None and not np.all(np.linalg.norm(b - a, axis=-1) > 0):
            raise ValueError(f"{name}: expected a segment of nonzero length")
    return _closest_jit(*pts)


def self_penetration(skel: TaperedSkeleton, root_pose, angles: ArrayLike) -> Float[Array, " ..."]:
    """Paper 002 sec. 5's self-intersection cost: ``sum max(0, R_i + R_j - D_ij)`` (metres).

    Over :data:`PENETRATION_PAIRS` (every pair of parts but parent and child); ``D_ij`` is the
    shortest distance between the two part axes, and ``R_i``, ``R_j`` are the tapered radii at
    the closest points (interpolated between ``r1`` and ``r2``). Zero in the default rest pose.
    Arguments as :func:`forward_kinematics`; returns ``(...)``.
    """
    return _penetration_jit(*_args(skel, root_pose, angles))
