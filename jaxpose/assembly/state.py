"""Assembly states as graphs with SE(3) edge labels, and the connect / disconnect actions.

Paper 003 sec. 3.1 represents the state of an assembly as a graph: vertices are blocks, a
directed edge joins two physically adjacent blocks and carries ``l_e in SE(3)``, the pose of one
block in the frame of the other; the connected components are the sub-parts. Sec. 3.2 defines
two actions, ``connect(state, a, b, pose)`` and ``disconnect(state, a, b)``. This module makes
those definitions exact for DUPLO bricks (``jaxpose.assembly.blocks``).

**Edge labels live on the stud lattice.** Bricks only join by pressing one onto the studs of
another, so the pose of block b in the frame of block a (block frames: origin at the centre of
the bottom face, x along the long side, z up, mm) is an :class:`EdgeLabel` ``(dx, dy, turns,
level)``: b's centre is ``(16 dx, 16 dy)`` mm from a's, b is turned by ``turns`` quarter turns
about z, and ``level = +1`` means b sits on top of a (translation ``z = +19.2`` mm), the only
physical DUPLO connection. ``level = -1`` is the same relation written the other way (a on top
of b): ``label.inverse()`` is the label of the edge b -> a. ``to_se3`` / ``from_se3`` convert to
and from :class:`jaxpose.core.rigid.SE3` (from_se3 rounds to the lattice and refuses poses
that are not near it).

**Edges are derived, never chosen.** A state's edge set is *always* every pair of blocks whose
studs engage (one directly on top of the other with overlapping footprints), directed from the
lower block to the upper one, so the label level is +1. It is computed from the layout of each
sub-part (the lattice pose of every block in the sub-part's frame), which is what the state
stores. Hence edge labels are consistent around every cycle by construction, an explicit edge
list (:meth:`AssemblyState.from_edges`) needs only to connect each sub-part (a spanning tree
suffices) and is completed, and two states are equal exactly when their sub-parts are the same
rigid arrangements of the same blocks.

**Canonical form.** A sub-part is stored in its canonical frame: the root is the lowest-id block
of the lowest level, placed at the origin with its frame's rotation fixed; a block whose shape
is symmetric under a half turn (2x4) or a quarter turn (2x2) has its turn count reduced modulo
that symmetry (``BlockType.turn_period``), and where the root itself is symmetric the frame with
the lexicographically smallest layout is used. :meth:`AssemblyState.canonical_key` is the sorted
tuple of the sub-parts' layouts ``((block, x, y, level, turns), ...)``; equality and hashing use
it. Block identity matters (the red 2x4 is not the blue 2x4); where a sub-part sits on the table
does not, and neither does the order of the actions that built it.

**Loose blocks are not part of the state.** As in the paper, the empty state has no edges and
every assembly process starts there; a sub-part has at least two blocks. A block that is not
connected to anything is back in the pile: connecting two loose blocks creates a sub-part, and a
disconnect that leaves a single block drops that block from the state.

**Labels refer to the current canonical frames.** ``connect(state, a, b, label)`` reads
``label`` in the frames of :func:`layout` ``(state)``; after an action the frames of a sub-part
may change (a new root, a flipped symmetric root). :func:`placement_label` computes the label
that places b as some target assembly has it, and :func:`sub_part_motion` the change of frame of
a sub-part between two states.

Public API:
    EdgeLabel, BlockPlacement, AssemblyState, EMPTY,
    connect, disconnect, components, layout, edges_with_poses, state_to_json, state_from_json,
    engaging_labels, placement_label, sub_part_motion.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from jaxpose._checks import check_int
from jaxpose.assembly.blocks import (
    BRICK_HEIGHT_MM,
    LIBRARY,
    STUD_PITCH_MM,
    BlockType,
    check_library,
)
from jaxpose.core.rigid import SE3

__all__ = [
    "EdgeLabel",
    "BlockPlacement",
    "AssemblyState",
    "EMPTY",
    "connect",
    "disconnect",
    "components",
    "layout",
    "edges_with_poses",
    "state_to_json",
    "state_from_json",
    "engaging_labels",
    "placement_label",
    "sub_part_motion",
]

# ----------------------------------------------------------------------------- lattice algebra
# A lattice pose (x, y, level, turns) is the rigid motion "turn by `turns` quarter turns about z,
# then translate by (16 x, 16 y, 19.2 level) mm". Block poses in a sub-part frame, edge labels and
# changes of frame are all such motions; they compose like SE(3) elements.

Pose = tuple[int, int, int, int]
_IDENTITY: Pose = (0, 0, 0, 0)


def _rotate(turns: int, x: int, y: int) -> tuple[int, int]:
    """(x, y) turned by ``turns`` quarter turns counter-clockwise about z."""
    turns %= 4
    if turns == 0:
        return x, y
    if turns == 1:
        return -y, x
    if turns == 2:
        return -x, -y
    return y, -x


def _compose(p: Pose, q: Pose) -> Pose:
    """The motion ``p o q`` (q first): the pose q given in the frame p, expressed outside p."""
    rx, ry = _rotate(p[3], q[0], q[1])
    return (p[0] + rx, p[1] + ry, p[2] + q[2], (p[3] + q[3]) % 4)


def _inverse(p: Pose) -> Pose:
    x, y = _rotate(-p[3], -p[0], -p[1])
    return (x, y, -p[2], -p[3] % 4)


def _reduce(p: Pose, block: BlockType) -> Pose:
    """The same physical placement with the turn count reduced by the block's symmetry."""
    return (p[0], p[1], p[2], p[3] % block.turn_period)


def _half_extents(block: BlockType, turns: int) -> tuple[int, int]:
    """Half the footprint, in studs, along the sub-part's x and y for a block turned so."""
    nx, ny = block.studs
    return (nx // 2, ny // 2) if turns % 2 == 0 else (ny // 2, nx // 2)


def _overlap(p: Pose, bp: BlockType, q: Pose, bq: BlockType) -> bool:
    """True when the footprints of the two placed blocks share at least one stud cell."""
    hpx, hpy = _half_extents(bp, p[3])
    hqx, hqy = _half_extents(bq, q[3])
    return abs(p[0] - q[0]) < hpx + hqx and abs(p[1] - q[1]) < hpy + hqy


def _quat_z(turns: int) -> list[float]:
    """The unit quaternion (w, x, y, z) of ``turns`` quarter turns about z."""
    half = turns * math.pi / 4
    return [math.cos(half), 0.0, 0.0, math.sin(half)]


def _lattice_se3(translation_mm: tuple[float, float, float], turns: int) -> SE3:
    return SE3(np.array(_quat_z(turns) + list(translation_mm), dtype=np.float32))


# ----------------------------------------------------------------------------- labels, placements


@dataclass(frozen=True, order=True)
class EdgeLabel:
    """The pose of block b in the frame of block a, on the stud lattice (paper 003 sec. 3.1).

    Attributes:
        dx, dy: offset of b's centre from a's, in studs (16 mm) along a's x and y axes.
        turns: quarter turns (0..3) of b's frame about a's z axis, counter-clockwise.
        level: +1 when b sits on top of a (z offset +19.2 mm; the DUPLO connection), -1 when a
            sits on top of b (the same relation written from the upper block).

    Raises:
        ValueError: naming the field, on non-integers, ``turns`` outside 0..3 or ``level`` not
            +1 / -1.
    """

    dx: int
    dy: int
    turns: int = 0
    level: int = 1

    def __post_init__(self) -> None:
        for name in ("dx", "dy", "turns", "level"):
            object.__setattr__(self, name, check_int(name, getattr(self, name)))
        if not 0 <= self.turns <= 3:
            raise ValueError(f"turns: expected a quarter-turn count in 0..3, got {self.turns}")
        if self.level not in (1, -1):
            raise ValueError(f"level: expected +1 (b on top of a) or -1, got {self.level}")

    @property
    def pose(self) -> Pose:
        """The lattice pose ``(dx, dy, level, turns)``."""
        return (self.dx, self.dy, self.level, self.turns)

    @property
    def translation_mm(self) -> tuple[float, float, float]:
        """The translation ``(16 dx, 16 dy, 19.2 level)`` in mm."""
        return (self.dx * STUD_PITCH_MM, self.dy * STUD_PITCH_MM, self.level * BRICK_HEIGHT_MM)

    def inverse(self) -> EdgeLabel:
        """The label of the reversed edge (the pose of a in the frame of b)."""
        x, y, level, turns = _inverse(self.pose)
        return EdgeLabel(x, y, turns, level)

    def to_se3(self) -> SE3:
        """The relative pose as an ``SE3`` (mm): rotation ``Rz(turns * 90 deg)``, translation."""
        return _lattice_se3(self.translation_mm, self.turns)

    @classmethod
    def from_se3(cls, pose: SE3, *, atol_mm: float = 1.0, atol_rad: float = 0.02) -> EdgeLabel:
        """Round a relative pose (mm) to the stud lattice.

        Args:
            pose: a single (unbatched) ``SE3`` with concrete values.
            atol_mm: largest accepted distance of the translation from the lattice, mm.
            atol_rad: largest accepted rotation angle between the pose and the nearest quarter
                turn about z, radians.

        Raises:
            ValueError: if ``pose`` is not a single SE3, is off the lattice beyond the
                tolerances (the message gives the distance), or is not one level up or down.
        """
        if not isinstance(pose, SE3) or pose.wxyz_xyz.shape != (7,):
            raise ValueError(f"pose: expected a single SE3, got {type(pose).__name__}")
        rot = np.asarray(pose.rotation_matrix(), dtype=np.float64)
        t = np.asarray(pose.translation(), dtype=np.float64)
        turns = round(math.atan2(rot[1, 0], rot[0, 0]) / (math.pi / 2)) % 4
        nearest = np.asarray(_lattice_se3((0.0, 0.0, 0.0), turns).rotation_matrix(), np.float64)
        cos_err = np.clip((np.trace(nearest.T @ rot) - 1.0) / 2.0, -1.0, 1.0)
        angle = float(np.arccos(cos_err))
        if angle > atol_rad:
            raise ValueError(
                f"pose: rotation is {angle:.4f} rad from the nearest quarter turn about z "
                f"(tolerance {atol_rad})"
            )
        unit = np.array([STUD_PITCH_MM, STUD_PITCH_MM, BRICK_HEIGHT_MM])
        steps = np.round(t / unit)
        off = float(np.max(np.abs(t - steps * unit)))
        if off > atol_mm:
            raise ValueError(
                f"pose: translation {t.tolist()} mm is {off:.3f} mm off the stud lattice "
                f"(tolerance {atol_mm})"
            )
        dx, dy, level = (int(s) for s in steps)
        if level not in (1, -1):
            raise ValueError(f"pose: expected one brick height up or down, got {level} levels")
        return cls(dx, dy, turns, level)

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict: the lattice fields and the SE(3) pose (translation mm, quaternion)."""
        return {
            "dx_studs": self.dx,
            "dy_studs": self.dy,
            "quarter_turns": self.turns,
            "level": self.level,
            "translation_mm": list(self.translation_mm),
            "rotation_wxyz": _quat_z(self.turns),
        }

    @classmethod
    def from_json(cls, data: Any, where: str = "label") -> EdgeLabel:
        """Read :meth:`to_json` output; the SE(3) fields, when present, must agree with it.

        Raises:
            ValueError: ``"<where>.<field>: ..."`` on a missing or bad field.
        """
        if not isinstance(data, Mapping):
            raise ValueError(f"{where}: expected an object, got {type(data).__name__}")
        fields = ("dx_studs", "dy_studs", "quarter_turns", "level")
        missing = [f for f in fields if f not in data]
        if missing:
            raise ValueError(f"{where}: missing field(s) {missing}")
        try:
            label = cls(*(data[f] for f in fields))
        except ValueError as err:
            raise ValueError(f"{where}.{err}") from None
        derived = label.to_json()
        for name in ("translation_mm", "rotation_wxyz"):
            if name in data:
                given = np.asarray(data[name], dtype=object)
                ok = given.shape == (len(derived[name]),) and all(
                    isinstance(v, int | float) and abs(v - w) <= 1e-3
                    for v, w in zip(given, derived[name], strict=True)
                )
                if not ok:
                    raise ValueError(
                        f"{where}.{name}: expected {derived[name]} (from the lattice fields), "
                        f"got {data[name]!r}"
                    )
        return label


class BlockPlacement(NamedTuple):
    """The pose of a block in the frame of its sub-part (paper 003 sec. 4.1.1 renders these).

    Attributes:
        x_mm, y_mm: the block centre, mm (multiples of 16).
        z_mm: the height of its bottom face above the sub-part's lowest level, mm (multiples
            of 19.2).
        quarter_turns: turns of the block frame about z, counter-clockwise (reduced by the
            block's symmetry: 0 for 2x2, 0 or 1 for 2x4 bricks).
    """

    x_mm: float
    y_mm: float
    z_mm: float
    quarter_turns: int

    @classmethod
    def on_lattice(cls, x: int, y: int, level: int, turns: int) -> BlockPlacement:
        """The placement ``(16 x, 16 y, 19.2 level)`` mm turned by ``turns`` quarter turns."""
        return cls(x * STUD_PITCH_MM, y * STUD_PITCH_MM, level * BRICK_HEIGHT_MM, turns % 4)

    def to_se3(self) -> SE3:
        """The block-to-sub-part transform as an ``SE3`` (mm)."""
        return _lattice_se3((self.x_mm, self.y_mm, self.z_mm), self.quarter_turns)

    def lattice(self, where: str = "placement", atol_mm: float = 0.5) -> Pose:
        """The lattice pose ``(x, y, level, turns)``; ``ValueError`` naming ``where`` if off it."""
        values = (self.x_mm, self.y_mm, self.z_mm)
        if not all(isinstance(v, int | float | np.number) and math.isfinite(v) for v in values):
            raise ValueError(f"{where}: expected finite numbers in mm, got {tuple(self)}")
        units = (STUD_PITCH_MM, STUD_PITCH_MM, BRICK_HEIGHT_MM)
        steps = [round(v / u) for v, u in zip(values, units, strict=True)]
        if any(abs(v - s * u) > atol_mm for v, s, u in zip(values, steps, units, strict=True)):
            raise ValueError(
                f"{where}: {values} mm is not on the stud lattice (16 mm steps in x, y; "
                f"19.2 mm in z)"
            )
        turns = check_int(f"{where}.quarter_turns", self.quarter_turns)
        return (steps[0], steps[1], steps[2], turns % 4)


# ----------------------------------------------------------------------------- sub-part geometry


def _contact_pairs(poses: Mapping[int, Pose], library: tuple[BlockType, ...]) -> list[tuple]:
    """Every engaged pair ``(lower, upper)`` of a set of placed blocks."""
    items = sorted(poses.items())
    pairs = []
    for i, (a, p) in enumerate(items):
        for b, q in items[i + 1 :]:
            dz = q[2] - p[2]
            if abs(dz) == 1 and _overlap(p, library[a], q, library[b]):
                pairs.append((a, b) if dz == 1 else (b, a))
    return pairs


def _collision(poses: Mapping[int, Pose], library: tuple[BlockType, ...]) -> tuple | None:
    """The first pair of blocks that occupy the same volume (same level, overlapping), or None."""
    items = sorted(poses.items())
    for i, (a, p) in enumerate(items):
        for b, q in items[i + 1 :]:
            if p[2] == q[2] and _overlap(p, library[a], q, library[b]):
                return a, b
    return None


def _connected_groups(blocks: Iterable[int], pairs: Iterable[tuple]) -> list[set[int]]:
    """Connected components of the graph (blocks, pairs), each a set of block ids."""
    neighbours: dict[int, set[int]] = {b: set() for b in blocks}
    for a, b in pairs:
        neighbours[a].add(b)
        neighbours[b].add(a)
    groups, seen = [], set()
    for start in sorted(neighbours):
        if start in seen:
            continue
        group, stack = set(), [start]
        while stack:
            node = stack.pop()
            if node not in group:
                group.add(node)
                stack.extend(neighbours[node] - group)
        seen |= group
        groups.append(group)
    return groups


def _canonical(poses: Mapping[int, Pose], library: tuple[BlockType, ...]) -> tuple:
    """The canonical layout ``((block, x, y, level, turns), ...)`` of one sub-part.

    Root = the lowest-id block of the lowest level; every frame of the root that its symmetry
    allows is tried and the smallest layout kept.
    """
    lowest = min(p[2] for p in poses.values())
    root = min(b for b, p in poses.items() if p[2] == lowest)
    best = None
    for k in range(0, 4, library[root].turn_period):
        to_frame = _inverse(_compose(poses[root], (0, 0, 0, k)))
        candidate = tuple(
            sorted((b, *_reduce(_compose(to_frame, p), library[b])) for b, p in poses.items())
        )
        if best is None or candidate < best:
            best = candidate
    return best


def _check_block(name: str, value: Any, library: tuple[BlockType, ...]) -> int:
    value = check_int(name, value, minimum=0)
    if value >= len(library):
        raise ValueError(f"{name}: expected a block id in [0, {len(library)}), got {value}")
    return value


# ----------------------------------------------------------------------------- the state


class AssemblyState:
    """An assembly state: sub-parts of engaged blocks, immutable and hashable (sec. 3.1).

    ``AssemblyState(library)`` is the empty state; build others with the actions
    :func:`connect` / :func:`disconnect`, or with :meth:`from_edges` / :meth:`from_layout`. See
    the module docstring for the edge set, the canonical form and loose blocks.

    Attributes:
        library: the block library whose indices are the block ids.
    """

    __slots__ = ("library", "_parts", "_where", "_hash")

    def __init__(self, library: Iterable[BlockType] = LIBRARY):
        self._set(check_library(library), ())

    def _set(self, library: tuple[BlockType, ...], parts: tuple) -> None:
        object.__setattr__(self, "library", library)
        object.__setattr__(self, "_parts", parts)
        where = {entry[0]: (i, entry[1:]) for i, part in enumerate(parts) for entry in part}
        object.__setattr__(self, "_where", where)
        object.__setattr__(self, "_hash", hash(parts))

    def __setattr__(self, name: str, value: Any) -> None:
        raise AttributeError("AssemblyState is immutable")

    def __reduce__(self) -> tuple:
        return (_restore, (self.library, self._parts))

    def _derive(self, drop: Iterable[int], groups: Iterable[Mapping[int, Pose]]) -> AssemblyState:
        """A new state without the parts ``drop`` and with ``groups`` (connected, collision-free
        placements in any frame) added; groups of one block are dropped (loose blocks)."""
        dropped = set(drop)
        parts = [p for i, p in enumerate(self._parts) if i not in dropped]
        parts += [_canonical(g, self.library) for g in groups if len(g) >= 2]
        return _restore(self.library, tuple(sorted(parts)))

    def _part_poses(self, block: int) -> dict[int, Pose] | None:
        """Lattice poses of the sub-part containing ``block`` in its frame (None if loose)."""
        entry = self._where.get(block)
        if entry is None:
            return None
        return {e[0]: e[1:] for e in self._parts[entry[0]]}

    # -- constructors

    @classmethod
    def from_layout(
        cls, layouts: Iterable[Mapping[int, BlockPlacement]], library: Iterable[BlockType] = LIBRARY
    ) -> AssemblyState:
        """The state whose sub-parts are laid out as given (the inverse of :func:`layout`).

        Args:
            layouts: one mapping per sub-part, block id -> :class:`BlockPlacement` in any frame
                of that sub-part (on the stud lattice). Each sub-part needs >= 2 blocks, must be
                connected by engaged studs and free of collisions; a block appears once.
            library: the block library.

        Raises:
            ValueError: naming ``layouts[i]`` and the problem.
        """
        library = check_library(library)
        empty = cls(library)
        groups, seen = [], set()
        for i, part in enumerate(layouts):
            where = f"layouts[{i}]"
            if not isinstance(part, Mapping) or len(part) < 2:
                raise ValueError(f"{where}: expected a mapping of >= 2 block ids to placements")
            poses = {}
            for block, placement in part.items():
                block = _check_block(f"{where} block id", block, library)
                if block in seen:
                    raise ValueError(f"{where}: block {block} appears in more than one place")
                seen.add(block)
                if not isinstance(placement, BlockPlacement):
                    raise ValueError(f"{where}[{block}]: expected a BlockPlacement")
                poses[block] = placement.lattice(f"{where}[{block}]")
            _require_valid_part(poses, library, where)
            groups.append(poses)
        return empty._derive((), groups)

    @classmethod
    def from_edges(
        cls, edges: Iterable[Any], library: Iterable[BlockType] = LIBRARY
    ) -> AssemblyState:
        """The state whose sub-parts are joined by ``edges`` (the form of :attr:`edges`).

        Args:
            edges: triples ``(a, b, label)`` with ``label`` an :class:`EdgeLabel`, the pose of b
                in the frame of a. Either direction may be used. Each block's labels must all
                refer to one frame of it (as :attr:`edges` writes them): composing labels
                around any cycle must give the identity. The list needs only to connect each
                sub-part; the state's edge set is then every engaged pair.
            library: the block library.

        Raises:
            ValueError: naming ``edges[i]``: a malformed entry, an unknown block, a self-edge,
                labels inconsistent around a cycle, studs that do not engage, or two blocks in
                the same volume.
        """
        library = check_library(library)
        neighbours: dict[int, list[tuple[int, Pose, int]]] = {}
        checked = []
        for i, edge in enumerate(edges):
            if not isinstance(edge, tuple | list) or len(edge) != 3:
                raise ValueError(f"edges[{i}]: expected a triple (a, b, EdgeLabel)")
            a = _check_block(f"edges[{i}] a", edge[0], library)
            b = _check_block(f"edges[{i}] b", edge[1], library)
            label = edge[2]
            if a == b:
                raise ValueError(f"edges[{i}]: a block cannot be joined to itself ({a})")
            if not isinstance(label, EdgeLabel):
                raise ValueError(f"edges[{i}]: expected an EdgeLabel, got {type(label).__name__}")
            neighbours.setdefault(a, []).append((b, label.pose, i))
            neighbours.setdefault(b, []).append((a, _inverse(label.pose), i))
            checked.append((a, b))
        poses: dict[int, Pose] = {}
        groups = []
        for start in sorted(neighbours):
            if start in poses:
                continue
            group = {start: _IDENTITY}
            poses[start] = _IDENTITY
            stack = [start]
            while stack:
                node = stack.pop()
                for other, relative, i in neighbours[node]:
                    want = _compose(poses[node], relative)
                    if other not in poses:
                        poses[other] = group[other] = want
                        stack.append(other)
                    elif poses[other] != want:
                        raise ValueError(
                            f"edges[{i}]: labels are inconsistent around a cycle (block {other} "
                            f"placed at {poses[other]} by one path and {want} by another)"
                        )
            groups.append(group)
        for i, (a, b) in enumerate(checked):
            if not _overlap(poses[a], library[a], poses[b], library[b]):
                raise ValueError(
                    f"edges[{i}]: blocks {a} and {b} do not overlap (studs do not engage)"
                )
        for group in groups:
            clash = _collision(group, library)
            if clash is not None:
                raise ValueError(
                    f"edges: blocks {clash[0]} and {clash[1]} would occupy the same volume"
                )
        return cls(library)._derive((), groups)

    # -- views

    def canonical_key(self) -> tuple:
        """``((block, x, y, level, turns), ...)`` per sub-part, sorted (module docstring)."""
        return self._parts

    @property
    def blocks(self) -> tuple[int, ...]:
        """Sorted ids of the blocks in the assembly (loose blocks excluded)."""
        return tuple(sorted(self._where))

    @property
    def edges(self) -> tuple[tuple[int, int, EdgeLabel], ...]:
        """Every engaged pair ``(lower, upper, label)`` (label level +1), sorted by the pair."""
        out = []
        for part in self._parts:
            poses = {e[0]: e[1:] for e in part}
            for a, b in _contact_pairs(poses, self.library):
                x, y, level, turns = _compose(_inverse(poses[a]), poses[b])
                out.append((a, b, EdgeLabel(x, y, turns, level)))
        return tuple(sorted(out))

    def is_empty(self) -> bool:
        """True for the empty state (no edges)."""
        return not self._parts

    def component_of(self, block: int) -> tuple[int, ...] | None:
        """Sorted ids of the sub-part containing ``block``, or None if it is loose."""
        block = _check_block("block", block, self.library)
        entry = self._where.get(block)
        return None if entry is None else tuple(e[0] for e in self._parts[entry[0]])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, AssemblyState):
            return NotImplemented
        return self._parts == other._parts and (
            self.library is other.library or self.library == other.library
        )

    def __hash__(self) -> int:
        return self._hash

    def __repr__(self) -> str:
        if not self._parts:
            return "AssemblyState(empty)"
        parts = [
            "{" + ", ".join(f"{self.library[e[0]].name}: {e[1:]}" for e in part) + "}"
            for part in self._parts
        ]
        return f"AssemblyState([{', '.join(parts)}])"


def _restore(library: tuple[BlockType, ...], parts: tuple) -> AssemblyState:
    """Unpickle an :class:`AssemblyState` (its canonical parts are stored as they are)."""
    state = AssemblyState.__new__(AssemblyState)
    state._set(library, parts)
    return state


def _require_valid_part(
    poses: Mapping[int, Pose], library: tuple[BlockType, ...], where: str
) -> None:
    """Raise unless the placed blocks are collision-free and joined into one sub-part."""
    clash = _collision(poses, library)
    if clash is not None:
        raise ValueError(f"{where}: blocks {clash[0]} and {clash[1]} occupy the same volume")
    groups = _connected_groups(poses, _contact_pairs(poses, library))
    if len(groups) > 1:
        raise ValueError(
            f"{where}: the blocks form {len(groups)} separate sub-parts "
            f"{[sorted(g) for g in groups]}, expected one"
        )


#: The empty state of the default library (the start of every assembly, sec. 4.2.1).
EMPTY = AssemblyState()


def _check_state(state: Any) -> AssemblyState:
    if not isinstance(state, AssemblyState):
        raise ValueError(f"state: expected an AssemblyState, got {type(state).__name__}")
    return state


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


# ----------------------------------------------------------------------------- views and I/O


def components(state: AssemblyState) -> tuple[tuple[int, ...], ...]:
    """The sub-parts (connected components, sec. 3.1) as sorted block ids, in canonical order."""
    return tuple(tuple(e[0] for e in part) for part in _check_state(state)._parts)


def layout(state: AssemblyState) -> list[dict[int, BlockPlacement]]:
    """Every block's pose in the canonical frame of its sub-part, one dict per sub-part.

    The root (lowest-id block of the lowest level) sits at the origin, unturned, so every
    ``z_mm >= 0``; ``placement.to_se3()`` maps block-frame points into the sub-part frame. This
    is what the templates and the test world render (sec. 4.1.1). Same order as
    :func:`components`.
    """
    return [
        {e[0]: BlockPlacement.on_lattice(*e[1:]) for e in part}
        for part in _check_state(state)._parts
    ]


def edges_with_poses(state: AssemblyState) -> list[dict[str, Any]]:
    """The edge list for output: ``{"a", "b", "a_name", "b_name", **EdgeLabel.to_json()}``.

    JSON-serialisable; ``b`` sits on ``a``, the label is b's pose in a's frame.
    """
    state = _check_state(state)
    return [
        {
            "a": a,
            "b": b,
            "a_name": state.library[a].name,
            "b_name": state.library[b].name,
            **label.to_json(),
        }
        for a, b, label in state.edges
    ]


def state_to_json(state: AssemblyState) -> dict[str, Any]:
    """``{"edges": edges_with_poses(state)}`` (the library is stored separately)."""
    return {"edges": edges_with_poses(state)}


def state_from_json(
    data: Any, library: Iterable[BlockType] = LIBRARY, *, source: str = "state"
) -> AssemblyState:
    """Read :func:`state_to_json` output (``a_name``/``b_name``, if given, must match).

    Raises:
        ValueError: ``"<source>.edges[i]...: ..."`` on a malformed entry or an invalid state.
    """
    library = check_library(library)
    if not isinstance(data, Mapping) or not isinstance(data.get("edges"), list):
        raise ValueError(f"{source}: expected an object with an 'edges' list")
    edges = []
    for i, entry in enumerate(data["edges"]):
        where = f"{source}.edges[{i}]"
        if not isinstance(entry, Mapping) or "a" not in entry or "b" not in entry:
            raise ValueError(f"{where}: expected an object with fields 'a', 'b' and the label")
        try:
            a = _check_block("a", entry["a"], library)
            b = _check_block("b", entry["b"], library)
        except ValueError as err:
            raise ValueError(f"{where}.{err}") from None
        for key, block in (("a_name", a), ("b_name", b)):
            if key in entry and entry[key] != library[block].name:
                raise ValueError(
                    f"{where}.{key}: block {block} is {library[block].name!r} in "
                    f"the library, got {entry[key]!r}"
                )
        edges.append((a, b, EdgeLabel.from_json(entry, where)))
    try:
        return AssemblyState.from_edges(edges, library)
    except ValueError as err:
        raise ValueError(f"{source}.{err}") from None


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
