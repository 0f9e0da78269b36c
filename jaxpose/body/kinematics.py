"""Forward kinematics of a joint tree and per-joint Euler rotations.

A skeleton is a tuple ``parents`` (``parents[j] < j``, ``-1`` for a root), fixed ``offsets`` of
each joint from its parent expressed in the parent's frame, and per-frame ``local_rotations`` of
each joint frame relative to its parent's. With column vectors, the world frames are

    R_j = R_parent(j) @ L_j,        p_j = p_parent(j) + R_parent(j) @ o_j,

and a root is placed at ``root_translation + o_root`` with ``R_root = L_root``. This is the BVH
convention (a joint's offset is rotated by its parent, its own rotation moves its children) and,
with the joints placed at the start of each bone, the Acclaim one (see
:mod:`jaxpose.body.asf_amc`).

Everything here is pure JAX: it compiles with ``jax.jit`` (``parents`` static), batches over any
leading dimensions (frames, hypotheses) and is differentiable in the rotations and offsets.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, check_choice, check_int
from jaxpose.body.kinematic_tree import chain
from jaxpose.core.rotations import EULER_ORDERS, euler_to_matrix

__all__ = [
    "JointFrames",
    "check_parents",
    "euler_channels_to_matrix",
    "joint_euler_matrices",
    "forward_kinematics",
    "map_frame_blocks",
]

# Frame-batched kernels run on blocks of this many frames (the last one zero-padded), so that
# clips of any length share one compiled shape instead of compiling once per length.
FRAME_BLOCK = 1024


class JointFrames(NamedTuple):
    """World placement of every joint of a tree (unpacks as ``positions, rotations``).

    Attributes:
        positions: ``(..., J, 3)`` joint positions, in the units of the offsets.
        rotations: ``(..., J, 3, 3)`` world orientation of each joint frame (maps the joint's
            local axes to world axes; the identity in the rest pose).
    """

    positions: Float[Array, "... J 3"]
    rotations: Float[Array, "... J 3 3"]


def check_parents(parents: tuple[int, ...] | list[int]) -> tuple[int, ...]:
    """Validate a topologically ordered parent list and return it as a tuple of ints.

    Raises:
        ValueError: unless ``parents`` is a non-empty sequence of integers with
            ``-1 <= parents[j] < j`` (every parent listed before its children).
    """
    if isinstance(parents, str | bytes) or not hasattr(parents, "__len__") or len(parents) == 0:
        raise ValueError(f"parents: expected a non-empty sequence of ints, got {parents!r}")
    out = tuple(check_int(f"parents[{j}]", p, minimum=-1) for j, p in enumerate(parents))
    late = [j for j, p in enumerate(out) if p >= j]
    if late:
        raise ValueError(
            f"parents: expected parents[j] < j (topological order), violated at joints {late}"
        )
    return out


def euler_channels_to_matrix(angles_deg: ArrayLike, order: str) -> Float[Array, "... 3 3"]:
    """Rotation matrices ``(..., 3, 3)`` of BVH rotation channels ``(..., 3)`` in degrees.

    ``order`` is the channel order as written, e.g. ``"ZXY"`` for ``Zrotation Xrotation
    Yrotation``: BVH composes the channel rotations about the joint's moving axes,
    ``R = R_Z(a) R_X(b) R_Y(c)``, which is the intrinsic (upper-case) convention of
    :func:`jaxpose.core.rotations.euler_to_matrix` and scipy's ``Rotation.from_euler``. Lower-case
    (extrinsic) orders are accepted too: ``"xyz"`` is ``R = R_Z(c) R_Y(b) R_X(a)``.
    """
    check_choice("order", order, EULER_ORDERS)
    angles_deg = check_array("angles_deg", angles_deg, (..., 3))
    return euler_to_matrix(angles_deg, order, degrees=True)


def joint_euler_matrices(
    angles_deg: ArrayLike, orders: tuple[str, ...] | list[str]
) -> Float[Array, "... J 3 3"]:
    """Per-joint rotation matrices ``(..., J, 3, 3)`` from angles ``(..., J, 3)`` in degrees.

    Joint ``j`` uses its own Euler order ``orders[j]`` (see :func:`euler_channels_to_matrix`);
    joints sharing an order are converted in one batched call, so a skeleton costs one call per
    distinct order, not per joint.
    """
    orders = tuple(orders)
    for j, order in enumerate(orders):
        check_choice(f"orders[{j}]", order, EULER_ORDERS)
    angles_deg = check_array("angles_deg", angles_deg, (..., len(orders), 3))
    batch = angles_deg.shape[:-2]
    out = jnp.zeros((*batch, len(orders), 3, 3), angles_deg.dtype)
    for order in sorted(set(orders)):
        idx = np.array([j for j, o in enumerate(orders) if o == order])
        out = out.at[..., idx, :, :].set(
            euler_to_matrix(angles_deg[..., idx, :], order, degrees=True)
        )
    return out


def forward_kinematics(
    parents: tuple[int, ...] | list[int],
    offsets: ArrayLike,
    local_rotations: ArrayLike,
    root_translation: ArrayLike,
) -> JointFrames:
    """World joint positions and orientations of a joint tree (equations in the module doc).

    Args:
        parents: ``J`` parent indices, topologically ordered (``parents[j] < j``, roots ``-1``).
        offsets: ``(J, 3)`` (or ``(..., J, 3)``, e.g. with per-frame translation channels)
            offset of each joint from its parent, in the parent's frame; any length unit.
        local_rotations: ``(..., J, 3, 3)`` rotation of each joint frame relative to its parent.
        root_translation: ``(..., 3)`` translation added to every root's offset (same unit).

    Returns:
        :class:`JointFrames` with positions ``(..., J, 3)`` and rotations ``(..., J, 3, 3)``;
        the leading dimensions are the broadcast of those of the three arrays.

    The chaining itself is :func:`jaxpose.body.kinematic_tree.chain` (shared with the body
    models). jit-able with ``parents`` static; vmappable over frames.
    """
    parents = check_parents(parents)
    dims = {"J": len(parents)}
    offsets = check_array("offsets", offsets, (..., "J", 3), dims=dims)
    local_rotations = check_array("local_rotations", local_rotations, (..., "J", 3, 3), dims=dims)
    root_translation = check_array("root_translation", root_translation, (..., 3))
    return _forward_kinematics(parents, offsets, local_rotations, root_translation)


@partial(jax.jit, static_argnums=0)
def _forward_kinematics(
    parents: tuple[int, ...],
    offsets: Float[Array, "... J 3"],
    local_rotations: Float[Array, "... J 3 3"],
    root_translation: Float[Array, "... 3"],
) -> JointFrames:
    roots = np.asarray(parents) < 0
    local_t = offsets + jnp.where(roots[:, None], root_translation[..., None, :], 0.0)
    rotations, positions = chain(parents, local_rotations, local_t)
    return JointFrames(positions, rotations)


def map_frame_blocks(fn: Callable[..., Any], *frame_arrays: np.ndarray, block: int = FRAME_BLOCK):
    """``fn(*frame_arrays)`` evaluated on blocks of ``block`` frames, results concatenated.

    Every array in ``frame_arrays`` has the frames on axis 0 (same length ``F``); it is
    zero-padded to a multiple of ``block`` and cut into blocks, ``fn`` (typically jitted) runs on
    each block, and every leaf of its pytree result is concatenated along axis 0 and cut back
    to ``F``. A jitted ``fn`` thus compiles once for all clip lengths.
    """
    block = check_int("block", block, minimum=1)
    num = {int(np.shape(a)[0]) for a in frame_arrays}
    if len(num) != 1:
        raise ValueError(f"frame_arrays: expected equal frame counts on axis 0, got {sorted(num)}")
    (num,) = num
    count = max(1, -(-num // block))
    padded = [
        np.concatenate([a, np.zeros((count * block - num, *np.shape(a)[1:]), np.asarray(a).dtype)])
        for a in map(np.asarray, frame_arrays)
    ]
    parts = [fn(*(a[i * block : (i + 1) * block] for a in padded)) for i in range(count)]
    return jax.tree.map(lambda *leaves: jnp.concatenate(leaves)[:num], *parts)
