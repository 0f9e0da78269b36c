"""Paper 000's 10-part body: fixed part lengths, fixed joints on the torso, one quaternion a part.

Paper 000 (Daubney & Xie, sec. 2) represents the body by ten rigid parts of fixed length joined at
fixed locations; the state ``x_i`` of every part is a unit quaternion giving its orientation in
the frame of the torso, which is the root of the tree (sec. 3) and whose own pose is known.

**Parts and tree.** ``PART_NAMES`` (index: parent): torso (0: root), head (1: torso), left upper
arm (2: torso), left lower arm (3: 2), right upper arm (4: torso), right lower arm (5: 4), left
upper leg (6: torso), left lower leg (7: 6), right upper leg (8: torso), right lower leg (9: 8).
``PART_JOINTS`` gives each part's start and end joint in ``SEMANTIC_JOINTS``: torso
pelvis -> neck, head neck -> head_top, upper arm shoulder -> elbow, lower arm elbow -> wrist, upper
leg hip -> knee, lower leg knee -> ankle. The head attaches at the torso's end (the neck), the
arms and legs at four fixed points of the torso (``ATTACHMENT_JOINTS``), the lower limbs at the
end of their upper limbs.

**Torso frame** (origin at the pelvis): ``y`` along pelvis -> neck; ``x`` towards the subject's
left, the hip vector ``l_hip - r_hip`` orthogonalised against ``y``; ``z = x cross y``, which
points forward. ``R_torso = [x y z]`` (columns, world coordinates) maps torso-frame vectors to
the world: ``v_world = R_torso v_torso``.

**Part states.** Part ``i`` has a rest direction ``r_i`` in the torso frame (``REST_DIRECTIONS``:
head +y; upper arms the T-pose, +x for the left and -x for the right; lower arms forward, +z;
legs down, -y). Its state is the *swing* (minimal) rotation taking ``r_i`` to the part's
direction ``d_i`` in the torso frame, ``q_i = normalise(1 + r_i . d_i, r_i x d_i)`` (wxyz). It
lies in the canonical hemisphere ``w = cos(angle / 2) >= 0`` by construction, and its vector
part is orthogonal to ``r_i`` (the component of ``q_i`` along ``(0, r_i)`` is always 0).
Why no twist: the parts of paper 000 are axially symmetric segments (rectangles in the image,
sec. 4), so neither the joint positions nor the likelihood see a twist about the part's axis;
the twist that the joints would define (e.g. the upper arm's from the elbow's bend plane) is
undefined for a straight limb, frequent in standing and walking, and jumps there by up to pi,
which would create spurious modes in the mixture priors; and what it would tell (where the
child points) is the child's own state, which the joint mixtures ``p(x_child, x_parent)``
already model. The rest directions are chosen so that the one singular direction of the swing
map, ``d_i = -r_i``, is anatomically rare (arm pointing into the chest, head or thigh pointing
up the spine, forearm straight backwards, shank straight up); there a fixed rotation by pi is
used. Round trips are exact: ``to_joints(to_quaternions(j))`` reproduces every part's direction,
and a body that *is* a 10-part body (``conform``) is reproduced to float precision.

**Torso state.** Inside the torso frame the torso's direction is ``+y`` by definition, so its
row of the state holds instead the torso's orientation relative to a heading-free world frame:
the world rotation ``R_torso`` is split into a yaw about the world vertical (Y up) and a lean,
``R_torso = R_y(yaw) R(q_torso)``, where ``q_torso`` is a rotation about a horizontal axis (its
y-component is 0): the swing taking world up to the torso axis, measured in the subject's own
heading frame (forward lean, side lean; not which way the subject faces). Paper 000 assumes the
torso's global pose known (sec. 3); :func:`to_joints` therefore takes the torso's world pose
as arguments and does not read row 0 of the state, and the priors condition the head, arms
and legs on the lean so that the torso edges of the tree are informative.

**Defined joints.** The 10-part body places the 15 joints of ``PART10_JOINTS`` (pelvis, neck,
head_top, shoulders, elbows, wrists, hips, knees, ankles). The others (spine, head, hands,
toes) are not part of the model: :func:`to_joints` sets them to NaN. ``JOINTS_3D`` and
``JOINTS_2D``, the joints scored in 3D and in the image (sec. 5, with left and right swapped
where that scores lower), are these 15, with ``*_SWAP`` the left/right permutation.

Arrays of joints are ``(..., 21, 3)`` in ``SEMANTIC_JOINTS`` order, metres, Y up.
"""

from __future__ import annotations

from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, host_values
from jaxpose.body.joints import SEMANTIC_JOINTS, joint_indices, swap_left_right
from jaxpose.body.kinematic_tree import torso_axes
from jaxpose.core.rotations import (
    matrix_to_quat,
    quat_canonical,
    quat_conjugate,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_matrix,
)
from jaxpose.core.vectors import unit_vectors

__all__ = [
    "PART_NAMES",
    "PART_PARENTS",
    "PART_JOINTS",
    "EDGES",
    "REST_DIRECTIONS",
    "ATTACHMENT_JOINTS",
    "PART10_JOINTS",
    "JOINTS_3D",
    "JOINTS_3D_SWAP",
    "JOINTS_2D",
    "JOINTS_2D_SWAP",
    "TenPartModel",
    "TorsoFrame",
    "Heading",
    "torso_frame",
    "split_heading",
    "torso_rotation",
    "to_quaternions",
    "to_joints",
    "conform",
]

PART_NAMES: tuple[str, ...] = (
    "torso",
    "head",
    "l_upper_arm",
    "l_lower_arm",
    "r_upper_arm",
    "r_lower_arm",
    "l_upper_leg",
    "l_lower_leg",
    "r_upper_leg",
    "r_lower_leg",
)
PART_PARENTS: tuple[int, ...] = (-1, 0, 0, 2, 0, 4, 0, 6, 0, 8)
"""Index of each part's parent in ``PART_NAMES`` (-1 for the root, the torso)."""

PART_JOINTS: tuple[tuple[str, str], ...] = (
    ("pelvis", "neck"),
    ("neck", "head_top"),
    ("l_shoulder", "l_elbow"),
    ("l_elbow", "l_wrist"),
    ("r_shoulder", "r_elbow"),
    ("r_elbow", "r_wrist"),
    ("l_hip", "l_knee"),
    ("l_knee", "l_ankle"),
    ("r_hip", "r_knee"),
    ("r_knee", "r_ankle"),
)
"""(start joint, end joint) of each part, names from ``SEMANTIC_JOINTS``."""

EDGES: tuple[tuple[int, int], ...] = tuple(
    (child, parent) for child, parent in enumerate(PART_PARENTS) if parent >= 0
)
"""The 9 tree edges ``(child, parent)`` in part indices, parents before children."""

REST_DIRECTIONS: np.ndarray = np.array(
    [
        [0.0, 1.0, 0.0],  # torso: up (the lean's reference, world up)
        [0.0, 1.0, 0.0],  # head: up
        [1.0, 0.0, 0.0],  # left upper arm: T-pose, towards the subject's left
        [0.0, 0.0, 1.0],  # left lower arm: forward
        [-1.0, 0.0, 0.0],  # right upper arm: T-pose, towards the subject's right
        [0.0, 0.0, 1.0],  # right lower arm: forward
        [0.0, -1.0, 0.0],  # legs: down
        [0.0, -1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, -1.0, 0.0],
    ],
    dtype=np.float32,
)
"""``(10, 3)`` unit rest direction ``r_i`` of each part in the torso frame (x left, y up, z
forward); the state ``q_i`` is the swing rotation from ``r_i`` to the part's direction."""

ATTACHMENT_JOINTS: tuple[str, ...] = ("l_shoulder", "r_shoulder", "l_hip", "r_hip")
"""The fixed points of the torso where the upper arms and upper legs start (the head starts
at the torso's end, the neck)."""

PART10_JOINTS: tuple[str, ...] = tuple(
    n for n in SEMANTIC_JOINTS if n in {j for pair in PART_JOINTS for j in pair}
)
"""The 15 joints the 10-part body defines, in ``SEMANTIC_JOINTS`` order."""

JOINTS_3D: tuple[str, ...] = PART10_JOINTS
JOINTS_3D_SWAP: tuple[int, ...] = swap_left_right(JOINTS_3D)
JOINTS_2D: tuple[str, ...] = PART10_JOINTS
JOINTS_2D_SWAP: tuple[int, ...] = swap_left_right(JOINTS_2D)

_NUM_JOINTS = len(SEMANTIC_JOINTS)
_START = np.array(joint_indices([s for s, _ in PART_JOINTS]))
_END = np.array(joint_indices([e for _, e in PART_JOINTS]))
_ATTACH = np.array(joint_indices(ATTACHMENT_JOINTS))
_UPPER = np.array([2, 4, 6, 8])  # the parts that start at ATTACHMENT_JOINTS, in that order
_LOWER = _UPPER + 1  # their children, which start at their ends
_PELVIS, _NECK, _L_HIP, _R_HIP = joint_indices(("pelvis", "neck", "l_hip", "r_hip"))
_DEFINED = np.array(joint_indices(PART10_JOINTS))
_UNDEFINED = np.array(joint_indices([n for n in SEMANTIC_JOINTS if n not in PART10_JOINTS]))
_MIN_LENGTH = 1e-6  # metres: shorter bones (or hip vectors along the torso axis) are degenerate
_ANTIPODAL = 1e-6  # |(1 + r.d, r x d)| below this: d = -r, use the fixed rotation by pi


def _flips(rest: np.ndarray) -> np.ndarray:
    """Per part, the rotation by pi (wxyz) about a fixed axis orthogonal to the rest direction."""
    other = np.where(np.abs(rest[:, 2:]) < 0.9, np.eye(3)[2], np.eye(3)[0])
    axis = np.cross(rest, other)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    return np.concatenate([np.zeros((len(rest), 1)), axis], -1).astype(np.float32)


_FLIP = _flips(REST_DIRECTIONS)


class TorsoFrame(NamedTuple):
    """The torso's world pose.

    Attributes:
        position: ``(..., 3)`` the pelvis (frame origin), metres, world.
        rotation: ``(..., 3, 3)`` ``R_torso = [x y z]``: columns are the torso axes (x left,
            y pelvis -> neck, z forward) in world coordinates.
    """

    position: Float[Array, "... 3"]
    rotation: Float[Array, "... 3 3"]


class Heading(NamedTuple):
    """A torso rotation split as ``R_torso = R_y(yaw) R(lean)`` (see the module docstring).

    Attributes:
        yaw: ``(...)`` rotation about the world vertical (+Y), radians in ``(-2 pi, 2 pi)``.
        lean: ``(..., 4)`` unit quaternion (wxyz, ``w >= 0``, y-component 0): the heading-free
            torso state ``x_torso``.
    """

    yaw: Float[Array, " ..."]
    lean: Float[Array, "... 4"]


class TenPartModel(eqx.Module):
    """Fixed dimensions of the 10-part body (paper 000 sec. 2).

    Attributes:
        lengths: ``(10,)`` part lengths in metres, in ``PART_NAMES`` order (torso = pelvis to
            neck).
        attachments: ``(4, 3)`` positions of ``ATTACHMENT_JOINTS`` (shoulders, hips) in the
            torso frame, metres. The head attaches at ``(0, lengths[0], 0)``, the neck.
    """

    lengths: Float[Array, " 10"]
    attachments: Float[Array, "4 3"]

    @classmethod
    def create(cls, lengths: ArrayLike, attachments: ArrayLike) -> TenPartModel:
        """Validate and build a model; ``ValueError`` naming the argument on bad input."""
        lengths = check_array("lengths", lengths, (10,), positive=True)
        attachments = check_array("attachments", attachments, (4, 3))
        return cls(lengths, attachments)

    @classmethod
    def default(cls) -> TenPartModel:
        """An adult of about 1.75 m in the proportions of Winter's segment table (stature
        fractions: upper arm 0.186, forearm 0.146, thigh 0.245, shank 0.246, neck base at
        0.85 and hip joints at 0.53 of the stature), with shoulders 0.36 m and hip joints
        0.18 m apart. Used when no motion capture is at hand."""
        lengths = np.array([0.56, 0.26, 0.325, 0.255, 0.325, 0.255, 0.43, 0.43, 0.43, 0.43])
        attachments = np.array(
            [[0.18, 0.50, 0.0], [-0.18, 0.50, 0.0], [0.09, 0.0, 0.0], [-0.09, 0.0, 0.0]]
        )
        return cls.create(lengths.astype(np.float32), attachments.astype(np.float32))

    @classmethod
    def from_joints(cls, joints: Float[ArrayLike, "*frames 21 3"]) -> TenPartModel:
        """The model of a skeleton: per-part lengths and torso-frame attachment points, each the
        median over the frames ``joints`` (``(21, 3)`` or ``(..., 21, 3)``, metres)."""
        joints = _check_joints("joints", joints)
        lengths, attachments = _dimensions(joints.reshape(-1, _NUM_JOINTS, 3))
        return cls.create(lengths, attachments)


def _check_joints(name: str, joints: ArrayLike) -> Array:
    """``(..., 21, 3)`` joints, finite in ``PART10_JOINTS`` (others are not read), whose parts
    and hip vectors are not degenerate."""
    joints = check_array(name, joints, (..., _NUM_JOINTS, 3), finite=False)
    values = host_values(joints)
    if values is not None:
        if not np.all(np.isfinite(values[..., _DEFINED, :])):
            raise ValueError(f"{name}: contains NaN or infinite values in PART10_JOINTS")
        bones = np.linalg.norm(values[..., _END, :] - values[..., _START, :], axis=-1)
        if not np.all(bones > _MIN_LENGTH):
            part = PART_NAMES[int(np.argmin(bones.reshape(-1, 10).min(axis=0)))]
            raise ValueError(f"{name}: the {part} has zero length (coincident joints)")
        axis = values[..., _NECK, :] - values[..., _PELVIS, :]
        hips = values[..., _L_HIP, :] - values[..., _R_HIP, :]
        if not np.all(np.linalg.norm(np.cross(axis, hips), axis=-1) > _MIN_LENGTH**2):
            raise ValueError(f"{name}: the hips are coincident or aligned with the torso axis")
    return joints


def _check_with(name: str, check, x: Array) -> None:
    """Run a :mod:`jaxpose.core.rotations` function for its value checks, naming ``name``."""
    try:
        check(x)
    except ValueError as err:
        raise ValueError(f"{name}: {str(err).split(': ', 1)[-1]}") from None


def _torso_frame(joints: Array) -> TorsoFrame:
    return TorsoFrame(joints[..., _PELVIS, :], torso_axes(joints))


def _to_torso(frame: TorsoFrame, v: Array) -> Array:
    """World vectors ``v`` (..., n, 3) in the torso frame: ``R^T v``."""
    return jnp.einsum("...ji,...nj->...ni", frame.rotation, v)


@jax.jit
def _dimensions(joints: Array) -> tuple[Array, Array]:
    frame = _torso_frame(joints)
    lengths = jnp.linalg.norm(joints[:, _END] - joints[:, _START], axis=-1)
    attach = _to_torso(frame, joints[:, _ATTACH] - frame.position[:, None])
    return jnp.median(lengths, axis=0), jnp.median(attach, axis=0)


def torso_frame(joints: Float[ArrayLike, "*batch 21 3"]) -> TorsoFrame:
    """The torso's world pose from pelvis, neck and hips (module docstring, "Torso frame")."""
    return jax.jit(_torso_frame)(_check_joints("joints", joints))


def _swing(d: Array) -> Array:
    """The minimal rotations (wxyz, ``w >= 0``) taking ``REST_DIRECTIONS`` to unit ``d``
    (..., 10, 3); ``_FLIP`` where ``d`` is opposite to the rest direction."""
    rest = jnp.asarray(REST_DIRECTIONS)
    q = jnp.concatenate([1.0 + jnp.sum(rest * d, axis=-1, keepdims=True), jnp.cross(rest, d)], -1)
    norm = jnp.linalg.norm(q, axis=-1, keepdims=True)
    ok = norm > _ANTIPODAL
    return jnp.where(ok, q / jnp.where(ok, norm, 1.0), jnp.asarray(_FLIP))


def _split_heading(rotation: Array) -> Heading:
    q = matrix_to_quat(rotation)
    twist = q * jnp.array([1.0, 0.0, 1.0, 0.0], q.dtype)  # the rotation about world Y
    norm = jnp.linalg.norm(twist, axis=-1, keepdims=True)
    ok = norm > _ANTIPODAL  # else the torso is upside down about a horizontal axis: yaw 0
    twist = jnp.where(ok, twist / jnp.where(ok, norm, 1.0), jnp.eye(4)[0])
    lean = quat_canonical(quat_multiply(quat_conjugate(twist), q))
    lean = lean.at[..., 2].set(0.0)  # exactly 0 in exact arithmetic; remove the rounding
    return Heading(2.0 * jnp.arctan2(twist[..., 2], twist[..., 0]), quat_normalize(lean))


def split_heading(rotation: Float[ArrayLike, "*batch 3 3"]) -> Heading:
    """Split torso rotations ``(..., 3, 3)`` into yaw about world Y and the heading-free lean.

    ``R = R_y(yaw) R(lean)`` with ``lean`` a rotation about a horizontal axis. When the torso is
    upside down (a half turn about a horizontal axis) the split is not unique; yaw is then 0.
    """
    rotation = check_array("rotation", rotation, (..., 3, 3))
    _check_with("rotation", matrix_to_quat, rotation)  # orthonormal, det +1
    return jax.jit(_split_heading)(rotation)


def _torso_rotation(lean: Array, yaw: Array) -> Array:
    half = 0.5 * yaw[..., None]
    twist = jnp.concatenate([jnp.cos(half), 0 * half, jnp.sin(half), 0 * half], axis=-1)
    return quat_to_matrix(quat_multiply(twist, lean))


def torso_rotation(
    lean: Float[ArrayLike, "*batch 4"], yaw: Float[ArrayLike, " *batch"] = 0.0
) -> Float[Array, "*batch 3 3"]:
    """``R_torso = R_y(yaw) R(lean)`` (the inverse of :func:`split_heading`).

    Args:
        lean: ``(..., 4)`` nonzero quaternions (normalised here), e.g. a sampled ``x_torso``.
        yaw: ``(...)`` radians about the world vertical, broadcast against ``lean``.
    """
    lean = check_array("lean", lean, (..., 4))
    yaw = check_array("yaw", yaw)
    _check_with("lean", quat_normalize, lean)
    return jax.jit(_torso_rotation)(lean, yaw)


@jax.jit
def _to_quaternions(joints: Array) -> Array:
    frame = _torso_frame(joints)
    d = _to_torso(frame, joints[..., _END, :] - joints[..., _START, :])
    quats = _swing(unit_vectors(d))
    return quats.at[..., 0, :].set(_split_heading(frame.rotation).lean)


def to_quaternions(joints: Float[ArrayLike, "*batch 21 3"]) -> Float[Array, "*batch 10 4"]:
    """The 10-part state of skeletons: one unit quaternion (wxyz, ``w >= 0``) per part.

    Row 0 is the torso's heading-free lean, rows 1-9 each part's swing from its rest direction
    to its direction in the torso frame (module docstring). Only the joints of
    ``PART10_JOINTS`` are read. Scale-free: the lengths do not enter.

    Args:
        joints: ``(..., 21, 3)`` metres, ``SEMANTIC_JOINTS`` order, Y up.

    Raises:
        ValueError: wrong shape, non-finite values, a zero-length part or hips aligned with the
            torso axis.
    """
    return _to_quaternions(_check_joints("joints", joints))


@jax.jit
def _to_joints(model: TenPartModel, quats: Array, position: Array, rotation: Array) -> Array:
    # Torso-frame offset of every part's end from its start (the torso's is +y by definition).
    bones = quat_rotate(quats, jnp.asarray(REST_DIRECTIONS)) * model.lengths[:, None]
    neck = jnp.zeros_like(bones[..., 0, :]).at[..., 1].set(model.lengths[0])
    upper_end = model.attachments + bones[..., _UPPER, :]
    local = jnp.zeros(quats.shape[:-2] + (_NUM_JOINTS, 3), quats.dtype)
    local = local.at[..., _NECK, :].set(neck)
    local = local.at[..., _END[1], :].set(neck + bones[..., 1, :])
    local = local.at[..., _ATTACH, :].set(jnp.broadcast_to(model.attachments, upper_end.shape))
    local = local.at[..., _END[_UPPER], :].set(upper_end)
    local = local.at[..., _END[_LOWER], :].set(upper_end + bones[..., _LOWER, :])
    world = jnp.einsum("...ij,...nj->...ni", rotation, local) + position[..., None, :]
    return world.at[..., _UNDEFINED, :].set(jnp.nan)


def to_joints(
    model: TenPartModel,
    quats: Float[ArrayLike, "*batch 10 4"],
    torso_position: Float[ArrayLike, "*batch 3"],
    torso_rotation: Float[ArrayLike, "*batch 3 3"],
) -> Float[Array, "*batch 21 3"]:
    """World joints of 10-part bodies: the forward kinematics of paper 000's model.

    Each part starts at its attachment (the neck for the head, ``model.attachments`` for the
    upper limbs, the end of the upper limb for the lower ones) and ends ``lengths[i]`` along
    ``R(q_i) r_i`` in the torso frame, which ``torso_rotation`` and ``torso_position`` place in
    the world. Row 0 of ``quats`` (the torso's lean) is not read: the torso's world pose is
    given. Quaternions need not be unit (GMM samples are not): they are normalised.

    Args:
        model: the part lengths and attachment points.
        quats: ``(..., 10, 4)`` nonzero quaternions, wxyz.
        torso_position: ``(..., 3)`` world position of the pelvis, metres.
        torso_rotation: ``(..., 3, 3)`` ``R_torso`` (see :class:`TorsoFrame`), e.g. from
            :func:`torso_frame` or :func:`torso_rotation`.

    Returns:
        ``(..., 21, 3)`` joints in ``SEMANTIC_JOINTS`` order; those outside ``PART10_JOINTS``
        (spine, head, hands, toes) are NaN. Leading dimensions broadcast.
    """
    lengths = check_array("model.lengths", model.lengths, (10,), positive=True)
    attachments = check_array("model.attachments", model.attachments, (4, 3))
    quats = check_array("quats", quats, (..., 10, 4))
    torso_position = check_array("torso_position", torso_position, (..., 3))
    torso_rotation = check_array("torso_rotation", torso_rotation, (..., 3, 3))
    _check_with("quats", quat_normalize, quats)
    _check_with("torso_rotation", matrix_to_quat, torso_rotation)
    try:
        batch = jnp.broadcast_shapes(
            quats.shape[:-2], torso_position.shape[:-1], torso_rotation.shape[:-2]
        )
    except ValueError:
        raise ValueError(
            f"torso_rotation: batch shapes do not broadcast: quats {quats.shape[:-2]}, "
            f"torso_position {torso_position.shape[:-1]}, torso_rotation "
            f"{torso_rotation.shape[:-2]}"
        ) from None
    return _to_joints(
        TenPartModel(lengths, attachments),
        jnp.broadcast_to(quats, batch + (10, 4)),
        jnp.broadcast_to(torso_position, batch + (3,)),
        jnp.broadcast_to(torso_rotation, batch + (3, 3)),
    )


def conform(
    model: TenPartModel, joints: Float[ArrayLike, "*batch 21 3"]
) -> Float[Array, "*batch 21 3"]:
    """A skeleton mapped onto the 10-part body: the skeleton's torso pose and part directions
    with the model's lengths and attachments (``to_joints`` of ``to_quaternions``), e.g. the
    ground truth of a mocap frame for paper 000's model; NaN outside ``PART10_JOINTS``."""
    joints = _check_joints("joints", joints)
    frame = jax.jit(_torso_frame)(joints)
    return to_joints(model, _to_quaternions(joints), frame.position, frame.rotation)
