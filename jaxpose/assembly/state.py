"""Assembly states as graphs with SE(3) edge labels (paper 003 sec. 3.1).

Paper 003 sec. 3.1 represents the state of an assembly as a graph: vertices are blocks, a
directed edge joins two physically adjacent blocks and carries ``l_e in SE(3)``, the pose of one
block in the frame of the other; the connected components are the sub-parts. Sec. 3.2 defines
two actions, ``connect(state, a, b, pose)`` and ``disconnect(state, a, b)``
(:mod:`jaxpose.assembly.actions`). This module makes the state exact for DUPLO bricks
(``jaxpose.assembly.blocks``), with edge labels on the stud lattice
(:mod:`jaxpose.assembly.lattice`).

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

Public API: ``AssemblyState``, ``EMPTY``, ``components``, ``layout``, ``edges_with_poses``,
``state_to_json``, ``state_from_json``.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

from jaxpose._checks import check_int
from jaxpose.assembly.blocks import (
    LIBRARY,
    BlockType,
    check_library,
)
from jaxpose.assembly.lattice import (
    _IDENTITY,
    BlockPlacement,
    EdgeLabel,
    Pose,
    _compose,
    _inverse,
    _overlap,
    _reduce,
)

__all__ = [
    "AssemblyState",
    "EMPTY",
    "components",
    "layout",
    "edges_with_poses",
    "state_to_json",
    "state_from_json",
]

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
