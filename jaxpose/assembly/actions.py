"""The actions of paper 003 sec. 3.2 and the labels that reach a target assembly.

``connect(state, a, b, label)`` reads ``label`` in the frames of
:func:`~jaxpose.assembly.state.layout` ``(state)``; ``disconnect(state, a, b)`` separates two
engaged blocks (a block left alone drops back to the pile). After an action the frames of a
sub-part may change (a new root, a flipped symmetric root): :func:`placement_label` computes the
label that places b as some target assembly has it, :func:`sub_part_motion` the change of frame
of a sub-part between two states and :func:`engaging_labels` every label by which one brick
can sit on another.

Public API: ``connect``, ``disconnect``, ``engaging_labels``, ``placement_label``,
``sub_part_motion``.
"""

from __future__ import annotations

from typing import Any

from jaxpose.assembly.blocks import (
    BlockType,
)
from jaxpose.assembly.lattice import (
    _IDENTITY,
    BlockPlacement,
    EdgeLabel,
    Pose,
    _compose,
    _half_extents,
    _inverse,
    _overlap,
    _reduce,
)
from jaxpose.assembly.state import (
    AssemblyState,
    _check_block,
    _check_state,
    _collision,
    _connected_groups,
    _contact_pairs,
)

__all__ = [
    "connect",
    "disconnect",
    "engaging_labels",
    "placement_label",
    "sub_part_motion",
]

# ----------------------------------------------------------------------------- actions


def connect(state: AssemblyState, a: int, b: int, label: EdgeLabel) -> AssemblyState:
    """Put block b (with its sub-part, if any) onto block a at ``label`` (paper 003 sec. 3.2).

    ``label`` is the pose of b in a's frame of :func:`layout` ``(state)`` (level +1: b on top;
    -1: b underneath). If b belongs to a sub-part, that whole sub-part moves rigidly, so the
    action may join two sub-parts; if a (or b) is loose, it joins as a new block. Every pair of
    blocks whose studs engage afterwards becomes an edge.

    Raises:
        ValueError: an unknown block, ``a == b``, a and b already in the same sub-part, a
            non-EdgeLabel ``label``, footprints that do not overlap at ``label`` (the studs do
            not engage), or a collision (the message names the two blocks).
    """
    state = _check_state(state)
    library = state.library
    a = _check_block("a", a, library)
    b = _check_block("b", b, library)
    if a == b:
        raise ValueError(f"b: cannot connect block {a} to itself")
    if not isinstance(label, EdgeLabel):
        raise ValueError(f"label: expected an EdgeLabel, got {type(label).__name__}")
    where_a, where_b = state._where.get(a), state._where.get(b)
    if where_a is not None and where_b is not None and where_a[0] == where_b[0]:
        raise ValueError(f"b: blocks {a} and {b} are already in the same sub-part")
    if not _overlap(_IDENTITY, library[a], label.pose, library[b]):
        raise ValueError(
            f"label: at {label} the footprints of blocks {a} and {b} do not overlap "
            "(studs do not engage)"
        )
    group_a = state._part_poses(a) or {a: _IDENTITY}
    group_b = state._part_poses(b) or {b: _IDENTITY}
    motion = _compose(_compose(group_a[a], label.pose), _inverse(group_b[b]))
    merged = dict(group_a)
    merged.update({x: _compose(motion, p) for x, p in group_b.items()})
    clash = _collision(merged, library)
    if clash is not None:
        raise ValueError(f"label: blocks {clash[0]} and {clash[1]} would occupy the same volume")
    drop = [w[0] for w in (where_a, where_b) if w is not None]
    return state._derive(drop, [merged])


def disconnect(state: AssemblyState, a: int, b: int) -> AssemblyState:
    """Pull block b, and everything attached to it, off block a (paper 003 sec. 3.2).

    a and b must be engaged directly. Their sub-part splits into the side of a and the side of
    b (each keeps its internal layout; in the world, the side of a stays and the side of b is
    lifted away). A side of a single block is dropped from the state (a loose block).

    Raises:
        ValueError: an unknown block, blocks that are not directly connected, or blocks that
            are also joined through other blocks (pulling b off a would break other joints).
    """
    state = _check_state(state)
    library = state.library
    a = _check_block("a", a, library)
    b = _check_block("b", b, library)
    where_a, where_b = state._where.get(a), state._where.get(b)
    poses = state._part_poses(a)
    if where_a is None or where_b is None or where_a[0] != where_b[0]:
        raise ValueError(f"b: blocks {a} and {b} are not connected")
    pairs = _contact_pairs(poses, library)
    if (a, b) not in pairs and (b, a) not in pairs:
        raise ValueError(f"b: blocks {a} and {b} are in one sub-part but not directly connected")
    rest = [p for p in pairs if set(p) != {a, b}]
    groups = _connected_groups(poses, rest)
    if len(groups) == 1:
        raise ValueError(
            f"b: blocks {a} and {b} are also joined through other blocks; "
            "disconnecting them would not separate the sub-part"
        )
    return state._derive([where_a[0]], [{x: poses[x] for x in g} for g in groups])


# ----------------------------------------------------------------------------- placement helpers


def engaging_labels(lower: BlockType, upper: BlockType) -> tuple[EdgeLabel, ...]:
    """All physically distinct placements of ``upper`` on top of ``lower`` (level +1), sorted.

    Distinct in ``lower``'s frame: turns run over ``range(upper.turn_period)``; offsets over
    every position where the footprints share at least one stud.
    """
    for name, block in (("lower", lower), ("upper", upper)):
        if not isinstance(block, BlockType):
            raise ValueError(f"{name}: expected a BlockType, got {type(block).__name__}")
    labels = []
    for turns in range(upper.turn_period):
        lx, ly = _half_extents(lower, 0)
        ux, uy = _half_extents(upper, turns)
        for dx in range(-(lx + ux) + 1, lx + ux):
            for dy in range(-(ly + uy) + 1, ly + uy):
                labels.append(EdgeLabel(dx, dy, turns, 1))
    return tuple(sorted(labels))


def _motion_into(state: AssemblyState, target: AssemblyState, block: int) -> Pose:
    """The lattice motion from the frame of block's sub-part in ``state`` to target's frame."""
    ours, theirs = state._part_poses(block), target._part_poses(block)
    if ours is None:
        raise ValueError(f"block: block {block} is loose in state")
    if theirs is None or not set(ours) <= set(theirs):
        raise ValueError(
            f"target: the sub-part of block {block} in state is not part of one sub-part of target"
        )
    library = state.library
    for j in range(0, 4, library[block].turn_period):
        motion = _compose(_compose(theirs[block], (0, 0, 0, j)), _inverse(ours[block]))
        if all(_reduce(_compose(motion, p), library[x]) == theirs[x] for x, p in ours.items()):
            return motion
    raise ValueError(
        f"target: the sub-part of block {block} is laid out differently in state and in target"
    )


def _check_pair(state: Any, target: Any) -> tuple[AssemblyState, AssemblyState]:
    state = _check_state(state)
    if not isinstance(target, AssemblyState):
        raise ValueError(f"target: expected an AssemblyState, got {type(target).__name__}")
    if target.library != state.library:
        raise ValueError("target: expected a state over the same block library as state")
    return state, target


def sub_part_motion(state: AssemblyState, target: AssemblyState, block: int) -> BlockPlacement:
    """The frame of block's sub-part in ``state``, as a pose in the frame of its sub-part in
    ``target`` (which must contain it with the same layout), e.g. across an action.

    Raises:
        ValueError: if block is loose in ``state`` or its sub-part does not appear in ``target``.
    """
    state, target = _check_pair(state, target)
    block = _check_block("block", block, state.library)
    return BlockPlacement.on_lattice(*_motion_into(state, target, block))


def placement_label(state: AssemblyState, target: AssemblyState, a: int, b: int) -> EdgeLabel:
    """The label for :func:`connect` ``(state, a, b, label)`` that places b as in ``target``.

    ``target`` must contain the sub-parts of a and b in ``state`` (with the same layouts) and
    have b directly on top of or underneath a. Building any target block by block with these
    labels reproduces it whatever the order (``state_space.build_actions``).

    Raises:
        ValueError: if a and b are not engaged in one sub-part of ``target``, or the sub-part of
            a or b in ``state`` is not laid out as in ``target``.
    """
    state, target = _check_pair(state, target)
    library = state.library
    a = _check_block("a", a, library)
    b = _check_block("b", b, library)
    theirs = target._part_poses(a)
    if theirs is None or b not in theirs:
        raise ValueError(f"b: blocks {a} and {b} are not in one sub-part of target")
    if not {(a, b), (b, a)} & set(_contact_pairs(theirs, library)):
        raise ValueError(f"b: blocks {a} and {b} are not engaged in target")
    poses = {}
    for block in (a, b):
        if block in state._where:
            motion = _motion_into(state, target, block)
            poses[block] = _compose(motion, state._part_poses(block)[block])
        else:
            poses[block] = theirs[block]
    x, y, level, turns = _compose(_inverse(poses[a]), poses[b])
    return EdgeLabel(x, y, turns, level)
