"""The stud lattice of DUPLO bricks: edge labels and block placements (paper 003 sec. 3.1).

Bricks only join by pressing one onto the studs of another, so the pose of block b in the frame
of block a (block frames: origin at the centre of the bottom face, x along the long side, z up,
mm) is an :class:`EdgeLabel` ``(dx, dy, turns, level)``: b's centre is ``(16 dx, 16 dy)`` mm
from a's, b is turned by ``turns`` quarter turns about z, and ``level = +1`` means b sits on top
of a (translation ``z = +19.2`` mm), the only physical DUPLO connection. ``level = -1`` is the
same relation written the other way (a on top of b): ``label.inverse()`` is the label of the
edge b -> a. ``to_se3`` / ``from_se3`` convert to and from
:class:`jaxpose.core.rigid.SE3` (from_se3 rounds to the lattice and refuses poses that are
not near it). :class:`BlockPlacement` is a block's pose in its sub-part's frame (mm, quarter
turns), what layouts, templates and the test world use.

Public API: ``EdgeLabel``, ``BlockPlacement``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from jaxpose._checks import check_int
from jaxpose.assembly.blocks import (
    BRICK_HEIGHT_MM,
    STUD_PITCH_MM,
    BlockType,
)
from jaxpose.core.rigid import SE3

__all__ = [
    "EdgeLabel",
    "BlockPlacement",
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
