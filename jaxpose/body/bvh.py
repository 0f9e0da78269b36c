"""Biovision hierarchy (BVH) motion files: reader and forward kinematics in the file's units.

A BVH file has two sections. ``HIERARCHY`` declares a joint tree: ``ROOT``/``JOINT name``
blocks in braces, each with an ``OFFSET x y z`` from its parent (in the parent's frame, in the
file's length unit) and ``CHANNELS n c1 ... cn`` naming the per-frame values of the joint, in
any order and count among ``Xposition Yposition Zposition Xrotation Yrotation Zrotation``;
``End Site`` blocks carry only an offset. ``MOTION`` gives ``Frames: F``, ``Frame Time: dt``
(seconds) and then ``F`` rows of all channels, joint by joint in declaration order.

The local transform of a joint is a translation by ``OFFSET`` plus its position channels,
followed by its rotation channels composed in the order written about the moving axes
(``Zrotation Xrotation Yrotation`` is ``R = R_Z R_X R_Y``, degrees; see
:func:`jaxpose.body.kinematics.euler_channels_to_matrix`). Fewer than three rotation channels
leave the missing axes at zero.

End Sites become joints named ``<parent>_end`` with no channels. Malformed files raise
``ValueError`` naming the file and line (``file:line: what``): unbalanced braces, unknown
keywords, missing sections or values, bad channel names, a channel-count mismatch in a motion
row, non-numeric or non-finite values, fewer (or more) rows than ``Frames``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxpose._checks import check_int
from jaxpose.body._parsing import first_bad_number
from jaxpose.body.kinematics import (
    JointFrames,
    forward_kinematics,
    joint_euler_matrices,
    map_frame_blocks,
)
from jaxpose.core.rotations import EULER_ORDERS

__all__ = ["BVHData", "read_bvh", "parse_bvh", "bvh_forward_kinematics"]

_CHANNEL_NAMES = {
    f"{axis}{kind}".lower(): f"{axis}{kind}" for axis in "XYZ" for kind in ("position", "rotation")
}
_TOKEN = re.compile(r"[{}]|[^\s{}]+")


@dataclass(frozen=True, eq=False)
class BVHData:
    """The content of a BVH file, in the file's own units.

    Attributes:
        source: the file (or a label for parsed text), used in error messages.
        joint_names: ``J`` names in declaration order; End Sites are ``<parent>_end``.
        parents: ``J`` parent indices (``-1`` for a root; parents precede children).
        offsets: ``(J, 3)`` float64 OFFSET of each joint, raw file units.
        channels: per joint, its channel names as declared (``()`` for End Sites).
        motion: ``(F, C)`` float64 channel values, joint by joint; rotations in degrees.
        frame_time: seconds per frame, as written.
        joint_lines: the line declaring each joint (for messages about a joint).
    """

    source: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    motion: np.ndarray
    frame_time: float
    joint_lines: tuple[int, ...]

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def channel_starts(self) -> tuple[int, ...]:
        """Column of ``motion`` where each joint's channels start."""
        return tuple(int(s) for s in np.cumsum([0] + [len(c) for c in self.channels[:-1]]))


def read_bvh(path: str | Path) -> BVHData:
    """Read a BVH file (see the module docstring for the format and the errors raised).

    Raises:
        FileNotFoundError: if ``path`` does not exist.
        ValueError: ``path:line: ...`` for malformed content.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: BVH file {path} does not exist")
    return parse_bvh(path.read_text(encoding="utf-8", errors="replace"), source=str(path))


class _Tokens:
    """Hierarchy tokens with their line numbers and a cursor."""

    def __init__(self, lines: list[str], source: str, end_line: int):
        self.items = [
            (m.group(), number)
            for number, line in enumerate(lines, 1)
            for m in _TOKEN.finditer(line)
        ]
        self.pos = 0
        self.source = source
        self.last_line = end_line  # the line after the hierarchy (MOTION), for end-of-input

    def error(self, line: int, message: str) -> ValueError:
        return ValueError(f"{self.source}:{line}: {message}")

    def peek(self) -> tuple[str, int] | None:
        return self.items[self.pos] if self.pos < len(self.items) else None

    def next(self, what: str) -> tuple[str, int]:
        item = self.peek()
        if item is None:
            raise self.error(self.last_line, f"unexpected end of HIERARCHY, expected {what}")
        self.pos += 1
        return item

    def expect(self, word: str) -> int:
        token, line = self.next(f"'{word}'")
        if token != word:
            raise self.error(line, f"expected '{word}', got '{token}'")
        return line

    def number(self, what: str) -> float:
        token, line = self.next(what)
        try:
            value = float(token)
        except ValueError:
            raise self.error(line, f"expected a number for {what}, got '{token}'") from None
        if not np.isfinite(value):
            raise self.error(line, f"expected a finite number for {what}, got '{token}'")
        return value


class _Hierarchy:
    """Recursive-descent parser of the HIERARCHY section."""

    def __init__(self, tokens: _Tokens):
        self.t = tokens
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[tuple[float, float, float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.lines: list[int] = []

    def parse(self) -> None:
        self.t.expect("HIERARCHY")
        while (item := self.t.peek()) is not None:
            token, line = item
            if token != "ROOT":
                raise self.t.error(line, f"expected 'ROOT', got '{token}'")
            self.t.next("ROOT")
            self.joint(-1, line)
        if not self.names:
            raise self.t.error(self.t.last_line, "HIERARCHY declares no ROOT joint")

    def joint(self, parent: int, line: int, end_site: bool = False) -> None:
        if end_site:
            name = f"{self.names[parent]}_end"
        else:
            name, _ = self.t.next("a joint name")
            if name in ("{", "}"):
                raise self.t.error(line, "expected a joint name before '{'")
        if name in self.names:
            raise self.t.error(line, f"duplicate joint name '{name}'")
        index = len(self.names)
        self.names.append(name)
        self.parents.append(parent)
        self.offsets.append((np.nan,) * 3)
        self.channels.append(())
        self.lines.append(line)
        self.t.expect("{")
        while True:
            if self.t.peek() is None:
                raise self.t.error(
                    self.t.last_line, f"unbalanced braces: '{name}' (line {line}) is not closed"
                )
            token, at = self.t.next("'}'")
            if token == "}":
                break
            if token == "OFFSET":
                self.offsets[index] = tuple(self.t.number(f"OFFSET of '{name}'") for _ in "xyz")
            elif token == "CHANNELS" and not end_site:
                self.channels[index] = self.channel_list(name, at)
            elif token in ("JOINT", "End") and not end_site:
                if token == "End":
                    self.t.expect("Site")
                self.joint(index, at, end_site=token == "End")
            elif token in ("ROOT", "MOTION", "HIERARCHY"):
                raise self.t.error(at, f"unbalanced braces: '{name}' (line {line}) is not closed")
            else:
                raise self.t.error(at, f"unknown keyword '{token}' in '{name}'")
        if np.isnan(self.offsets[index][0]):
            raise self.t.error(line, f"'{name}' has no OFFSET")

    def channel_list(self, name: str, line: int) -> tuple[str, ...]:
        count = self.t.number(f"the channel count of '{name}'")
        if count != int(count) or count < 0:
            raise self.t.error(line, f"expected a channel count >= 0, got {count}")
        channels = []
        for _ in range(int(count)):
            token, at = self.t.next(f"a channel name of '{name}'")
            if token.lower() not in _CHANNEL_NAMES:
                raise self.t.error(
                    at, f"unknown channel '{token}' (expected X/Y/Z position/rotation)"
                )
            channels.append(_CHANNEL_NAMES[token.lower()])
        rotations = "".join(c[0] for c in channels if c.endswith("rotation"))
        positions = [c[0] for c in channels if c.endswith("position")]
        if len(rotations) > 3 or len(set(positions)) != len(positions):
            raise self.t.error(line, f"'{name}': at most 3 rotations and distinct positions")
        if len(rotations) == 3 and rotations not in EULER_ORDERS:
            raise self.t.error(line, f"'{name}': rotation order {rotations} is not an Euler order")
        if len(rotations) < 3 and len(set(rotations)) != len(rotations):
            raise self.t.error(line, f"'{name}': repeated rotation axis in {rotations}")
        return tuple(channels)


def _header_value(lines: list[str], index: int, pattern: str, what: str, source: str) -> str:
    match = re.match(pattern, lines[index]) if index < len(lines) else None
    if match is None:
        line = min(index + 1, len(lines))
        got = lines[index].strip() if index < len(lines) else "end of file"
        raise ValueError(f"{source}:{line}: expected '{what}', got '{got}'")
    return match.group(1)


def parse_bvh(text: str, source: str = "<bvh>") -> BVHData:
    """Parse BVH ``text``; ``source`` names it in error messages (see :func:`read_bvh`)."""
    if not isinstance(text, str):
        raise ValueError(f"text: expected the BVH file content as str, got {type(text).__name__}")
    lines = text.splitlines()
    motion_at = next((i for i, ln in enumerate(lines) if ln.strip() == "MOTION"), None)
    if motion_at is None:
        raise ValueError(f"{source}:{len(lines)}: missing MOTION section")
    hierarchy = _Hierarchy(_Tokens(lines[:motion_at], source, motion_at + 1))
    hierarchy.parse()

    # Header lines of MOTION (blank lines allowed between them).
    rest = [i for i in range(motion_at + 1, len(lines)) if lines[i].strip()]
    if len(rest) < 2:
        raise ValueError(f"{source}:{len(lines)}: MOTION lacks 'Frames:' and 'Frame Time:'")
    frames_text = _header_value(lines, rest[0], r"\s*Frames\s*:\s*(\S+)\s*$", "Frames: N", source)
    time_text = _header_value(
        lines, rest[1], r"\s*Frame\s+Time\s*:\s*(\S+)\s*$", "Frame Time: T", source
    )
    try:
        num_frames = check_int("Frames", int(frames_text), minimum=1)
        frame_time = float(time_text)
        if not (np.isfinite(frame_time) and frame_time > 0):
            raise ValueError
    except ValueError:
        raise ValueError(
            f"{source}:{rest[0] + 1}: expected 'Frames: N' (N >= 1) and a positive "
            f"'Frame Time:', got '{frames_text}' and '{time_text}'"
        ) from None

    rows = rest[2:]
    num_channels = sum(len(c) for c in hierarchy.channels)
    if len(rows) != num_frames:
        where = "only" if len(rows) < num_frames else "but"
        raise ValueError(
            f"{source}:{(rows[-1] if rows else rest[1]) + 1}: truncated or overlong motion: "
            f"Frames: {num_frames} (line {rest[0] + 1}), {where} {len(rows)} rows"
        )
    motion = _motion_matrix(lines, rows, num_channels, source)
    return BVHData(
        source=source,
        joint_names=tuple(hierarchy.names),
        parents=tuple(hierarchy.parents),
        offsets=np.asarray(hierarchy.offsets, np.float64),
        channels=tuple(hierarchy.channels),
        motion=motion,
        frame_time=frame_time,
        joint_lines=tuple(hierarchy.lines),
    )


def _motion_matrix(lines: list[str], rows: list[int], num_channels: int, source: str) -> np.ndarray:
    """``(F, C)`` float64 values of the motion rows (line indices ``rows``), validated."""
    tokens = [lines[i].split() for i in rows]
    counts = np.array([len(t) for t in tokens])
    bad = np.flatnonzero(counts != num_channels)
    if bad.size:
        i = bad[0]
        raise ValueError(
            f"{source}:{rows[i] + 1}: expected {num_channels} channel values (from the "
            f"HIERARCHY), got {counts[i]}"
        )
    try:
        values = np.array([v for row in tokens for v in row], dtype=np.float64)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        for i, row in zip(rows, tokens, strict=True):
            bad = first_bad_number(row)
            if bad is not None:
                raise ValueError(f"{source}:{i + 1}: non-numeric or non-finite value '{bad}'")
    return values.reshape(len(rows), num_channels)


def _channel_layout(data: BVHData) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Per joint: the Euler order (padded to 3 axes), and ``(J, 3)`` motion columns of the
    rotation angles (in order) and of the X/Y/Z position channels; ``-1`` where absent."""
    rot_cols = -np.ones((len(data.joint_names), 3), int)
    pos_cols = -np.ones((len(data.joint_names), 3), int)
    orders = []
    for j, (start, channels) in enumerate(zip(data.channel_starts, data.channels, strict=True)):
        axes = ""
        for k, channel in enumerate(channels):
            if channel.endswith("rotation"):
                rot_cols[j, len(axes)] = start + k
                axes += channel[0]
            else:
                pos_cols[j, "XYZ".index(channel[0])] = start + k
        orders.append(axes + "".join(a for a in "XYZ" if a not in axes)[: 3 - len(axes)])
    return tuple(orders), rot_cols, pos_cols


def bvh_forward_kinematics(data: BVHData) -> JointFrames:
    """World positions ``(F, J, 3)`` (file units) and orientations ``(F, J, 3, 3)`` of all joints.

    Each joint is translated by its OFFSET plus its position channels (also for non-root joints
    with 6 channels) and rotated by its rotation channels (module docstring), through
    :func:`jaxpose.body.kinematics.forward_kinematics` compiled once per skeleton layout and
    run on blocks of frames. float32 results.
    """
    if not isinstance(data, BVHData):
        raise ValueError(f"data: expected a BVHData, got {type(data).__name__}")
    orders, rot_cols, pos_cols = _channel_layout(data)
    # One extra zero column: the value of absent channels (column index -1).
    motion = np.concatenate([data.motion, np.zeros((data.num_frames, 1))], axis=1)
    offsets = jnp.asarray(data.offsets, jnp.float32)
    return map_frame_blocks(
        lambda block: _bvh_fk(data.parents, orders, block, rot_cols, pos_cols, offsets),
        motion.astype(np.float32),
    )


@partial(jax.jit, static_argnums=(0, 1))
def _bvh_fk(parents, orders, motion, rot_cols, pos_cols, offsets) -> JointFrames:
    angles = motion[:, rot_cols]
    translations = offsets + motion[:, pos_cols]
    local = joint_euler_matrices(angles, orders)
    return forward_kinematics(parents, translations, local, jnp.zeros(3, motion.dtype))
