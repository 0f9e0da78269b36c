"""DUPLO-like blocks: sizes, stud positions, colours and the block library (paper 003 sec. 5).

Paper 003 parses videos of children building with DUPLO bricks: 2x2 and 2x4 bricks whose
appearance model is a maximally saturated red, green, blue or yellow (sec. 5.3.1; yellow is
``(1, 0.75, 0)`` as in the authors' published resources, ``shared/data/assembly_rig.md``).
Half the blocks look identical when colour is ignored (sec. 6.1.1): the 2x2 bricks share one
shape and the 2x4 bricks another, so depth alone cannot tell them apart.

Geometry (public DUPLO product dimensions, ``assembly_rig.md``): stud pitch 16 mm, brick height
19.2 mm without studs, footprints 31.8 x 31.8 mm (2x2) and 63.8 x 31.8 mm (2x4), i.e.
``studs * 16 - 0.2`` mm per side. DUPLO bricks are LEGO bricks scaled by exactly 2 in every
dimension (brick height 2 x 9.6 = 19.2 mm; https://www.brickarchive.org/2018/01/duplo/ and the
size table of https://brickers.jp/pages/lego-size), so the stud size used here is twice the
published LEGO stud of 4.8 mm diameter and 1.7 mm height: 9.6 mm and 3.4 mm.

**Block frame** (shared by the state graph, the templates and the test world): origin at the
centre of the bottom face, ``x`` along the long side, ``z`` up, units mm. The brick occupies
``|x| <= length/2``, ``|y| <= width/2``, ``0 <= z <= 19.2``; its studs stand on the top face
``z = 19.2`` at ``((i - (nx - 1) / 2) * 16, (j - (ny - 1) / 2) * 16)``. Stud counts are even, so
every stud centre lies at an odd multiple of 8 mm and a brick can sit on another at any whole
stud offset of their centres and any quarter turn (``jaxpose.assembly.state``).

Block ids are indices into a library (a tuple of :class:`BlockType`); the default
:data:`LIBRARY` holds the eight bricks {2x2, 2x4} x {red, green, blue, yellow}, one of each, named
``"red_2x2"`` ... ``"yellow_2x4"``.

The block-library file (JSON, read by the ``jaxpose assembly`` command)::

    {"format": "jaxpose.block_library", "version": 1,
     "blocks": [{"id": 0, "name": "red_2x2", "studs": [2, 2], "colour": [1.0, 0.0, 0.0]}, ...]}

with ``id`` equal to the position in the list, ``studs`` ``[nx, ny]`` even with ``nx >= ny`` and
``colour`` RGB in [0, 1].
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jaxpose.assembly.rig import COLOURS

__all__ = [
    "STUD_PITCH_MM",
    "BRICK_HEIGHT_MM",
    "FOOTPRINT_CLEARANCE_MM",
    "STUD_DIAMETER_MM",
    "STUD_HEIGHT_MM",
    "BlockType",
    "LIBRARY",
    "check_library",
    "block_index",
    "library_to_json",
    "library_from_json",
]

STUD_PITCH_MM = 16.0  #: distance between neighbouring stud centres
BRICK_HEIGHT_MM = 19.2  #: brick height without studs (one stacking level)
FOOTPRINT_CLEARANCE_MM = 0.2  #: a side is ``studs * STUD_PITCH_MM`` minus this
STUD_DIAMETER_MM = 9.6  #: 2 x the LEGO stud diameter (4.8 mm)
STUD_HEIGHT_MM = 3.4  #: 2 x the LEGO stud height (1.7 mm)

_FORMAT = "jaxpose.block_library"
_VERSION = 1


@dataclass(frozen=True)
class BlockType:
    """One brick: its name, stud counts and colour (immutable and hashable).

    Attributes:
        name: unique name within a library, e.g. ``"red_2x4"``.
        studs: ``(nx, ny)`` stud counts along the block's x (long) and y axes; both even and
            positive, ``nx >= ny``.
        colour: RGB in [0, 1] (the flat appearance model of sec. 5.3.1).

    Raises:
        ValueError: naming the field, on an empty name, odd/non-positive stud counts,
            ``nx < ny`` or a colour outside [0, 1].
    """

    name: str
    studs: tuple[int, int]
    colour: tuple[float, float, float]

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name: expected a non-empty string, got {self.name!r}")
        studs = tuple(self.studs) if isinstance(self.studs, list | tuple) else ()
        if len(studs) != 2 or not all(
            isinstance(n, int | np.integer) and not isinstance(n, bool) and n > 0 and n % 2 == 0
            for n in studs
        ):
            raise ValueError(f"studs: expected two positive even integers, got {self.studs!r}")
        if studs[0] < studs[1]:
            raise ValueError(f"studs: expected nx >= ny (x along the long side), got {studs}")
        colour = tuple(self.colour) if isinstance(self.colour, list | tuple) else ()
        if len(colour) != 3 or not all(
            isinstance(c, int | float | np.number) and not isinstance(c, bool) and 0 <= c <= 1
            for c in colour
        ):
            raise ValueError(f"colour: expected 3 numbers in [0, 1], got {self.colour!r}")
        object.__setattr__(self, "studs", (int(studs[0]), int(studs[1])))
        object.__setattr__(self, "colour", tuple(float(c) for c in colour))

    @property
    def size_mm(self) -> tuple[float, float, float]:
        """``(length, width, height)`` in mm along the block's x, y, z (studs excluded)."""
        nx, ny = self.studs
        pitch, gap = STUD_PITCH_MM, FOOTPRINT_CLEARANCE_MM
        return (nx * pitch - gap, ny * pitch - gap, BRICK_HEIGHT_MM)

    @property
    def turn_period(self) -> int:
        """Quarter turns about z after which the brick looks the same: 1 if square, else 2."""
        return 1 if self.studs[0] == self.studs[1] else 2

    def stud_positions_mm(self) -> np.ndarray:
        """``(nx * ny, 3) float32`` centres of the stud bases on the top face, block frame, mm.

        Ordered with x varying slowest; z is ``BRICK_HEIGHT_MM``.
        """
        nx, ny = self.studs
        x = (np.arange(nx) - (nx - 1) / 2) * STUD_PITCH_MM
        y = (np.arange(ny) - (ny - 1) / 2) * STUD_PITCH_MM
        gx, gy = np.meshgrid(x, y, indexing="ij")
        z = np.full(gx.size, BRICK_HEIGHT_MM)
        return np.stack([gx.ravel(), gy.ravel(), z], axis=-1).astype(np.float32)

    def to_json(self) -> dict[str, Any]:
        """The JSON-ready dict ``{"name", "studs", "colour"}``."""
        return {"name": self.name, "studs": list(self.studs), "colour": list(self.colour)}


def _default_library() -> tuple[BlockType, ...]:
    shapes = ((2, 2), (4, 2))
    return tuple(
        BlockType(f"{colour}_{ny}x{nx}", (nx, ny), rgb)
        for nx, ny in shapes
        for colour, rgb in COLOURS.items()
    )


#: The eight bricks of the test world: ids 0-3 the 2x2 and 4-7 the 2x4 bricks, each in red,
#: green, blue, yellow (``"red_2x2"``, ..., ``"yellow_2x4"``).
LIBRARY: tuple[BlockType, ...] = _default_library()


def check_library(library: Any, name: str = "library") -> tuple[BlockType, ...]:
    """Validate a block library (a non-empty sequence of uniquely named ``BlockType``).

    Returns:
        The library as a tuple.

    Raises:
        ValueError: naming ``name`` on an empty library, a non-``BlockType`` entry or a repeated
            block name.
    """
    if isinstance(library, str | bytes) or not isinstance(library, Iterable):
        raise ValueError(f"{name}: expected a sequence of BlockType, got {type(library).__name__}")
    library = tuple(library)
    if not library:
        raise ValueError(f"{name}: expected at least one block")
    names: set[str] = set()
    for i, block in enumerate(library):
        if not isinstance(block, BlockType):
            raise ValueError(f"{name}[{i}]: expected a BlockType, got {type(block).__name__}")
        if block.name in names:
            raise ValueError(f"{name}[{i}]: block name {block.name!r} is used twice")
        names.add(block.name)
    return library


def block_index(name: str, library: Iterable[BlockType] = LIBRARY) -> int:
    """The id (index in ``library``) of the block called ``name``.

    Raises:
        ValueError: if no block has that name (the message lists the names).
    """
    library = check_library(library)
    for i, block in enumerate(library):
        if block.name == name:
            return i
    raise ValueError(f"name: no block called {name!r}; known: {[b.name for b in library]}")


def library_to_json(library: Iterable[BlockType], path: str | Path) -> None:
    """Write ``library`` as a block-library file (format in the module docstring)."""
    library = check_library(library)
    blocks = [{"id": i, **block.to_json()} for i, block in enumerate(library)]
    data = {"format": _FORMAT, "version": _VERSION, "blocks": blocks}
    Path(path).write_text(json.dumps(data, indent=1) + "\n")


def library_from_json(path: str | Path) -> tuple[BlockType, ...]:
    """Read a block-library file written by :func:`library_to_json` (or by hand).

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: ``"<path>: <field>: <what was expected>"`` on malformed JSON, a wrong
            ``format``/``version``, or a bad block entry (``blocks[i].studs`` and so on).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: block-library file not found")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object at the top level")
    if data.get("format") != _FORMAT:
        raise ValueError(f"{path}: format: expected {_FORMAT!r}, got {data.get('format')!r}")
    if data.get("version") != _VERSION:
        raise ValueError(f"{path}: version: expected {_VERSION}, got {data.get('version')!r}")
    entries = data.get("blocks")
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{path}: blocks: expected a non-empty list")
    library = []
    for i, entry in enumerate(entries):
        where = f"{path}: blocks[{i}]"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: expected an object")
        missing = {"id", "name", "studs", "colour"} - set(entry)
        if missing:
            raise ValueError(f"{where}: missing field(s) {sorted(missing)}")
        if entry["id"] != i or isinstance(entry["id"], bool):
            raise ValueError(
                f"{where}.id: expected {i} (ids are list positions), got {entry['id']!r}"
            )
        try:
            library.append(BlockType(entry["name"], entry["studs"], entry["colour"]))
        except ValueError as err:
            raise ValueError(f"{where}.{err}") from None
    try:
        return check_library(library, "blocks")
    except ValueError as err:
        raise ValueError(f"{path}: {err}") from None
