"""On-disk format of a block-assembly RGB-D video (read by ``jaxpose assembly VIDEO_DIR``).

A video folder (paper 003's overhead RGB-D camera, sec. 5.1)::

    VIDEO_DIR/
      rgb/000000.png       8-bit RGB colour image of frame 0 (one file per frame, numbered
                           from 0 without gaps)
      depth/000000.png     16-bit single-channel depth in mm (camera-frame z); 0 = missing
      intrinsics.json      {"fx", "fy", "cx", "cy", "k1", "k2", "width", "height"}: pinhole
                           intrinsics in pixels (pixel centres at integer coordinates), radial
                           distortion coefficients, image size; optional "fps" (default 30)
      blocks.json          the block library (``jaxpose.assembly.blocks.library_to_json``)
      keyframes.json       optional: {"keyframes": [frame, ...]}, frames to parse (one per
                           state in the ground truth of the test world)
      ground_truth.json    optional, written by the test world beside the data: "states" (the
                           state sequence, each ``state_to_json``), "frame_states" (per frame,
                           an index into "states"), "actions" ({"frame", "action", "a", "b",
                           "label"}), "keyframes", "occlusion", "table_poses", "kind", "target",
                           "seed", "fps"
      labels/000000.png    optional ground truth, 8-bit: 0 table, 1 + block id, 255 hands

:func:`read_block_video` checks the whole folder when it opens it, reading only the PNG
headers: every frame present in both ``rgb`` and ``depth``, RGB 8-bit colour, depth 16-bit
grey, every image of the size in ``intrinsics.json``; any problem is a ``ValueError`` (or
``FileNotFoundError``) naming the file. Pixels are decoded lazily, frame by frame.
:func:`write_block_video` stages the folder in a temporary sibling and renames it into place, so
a failed write leaves nothing behind.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from jaxpose._atomic import check_new_folder, staged_folder
from jaxpose._checks import check_array, check_int
from jaxpose.assembly.blocks import LIBRARY, BlockType, library_from_json, library_to_json
from jaxpose.assembly.rig import RIG_INTRINSICS, Intrinsics
from jaxpose.assembly.state import AssemblyState, state_from_json

__all__ = [
    "BlockVideoFolder",
    "write_block_video",
    "read_block_video",
]

_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_GREY, _RGB = 0, 2  # PNG colour types
_HAND_PNG = 255


def _png_header(path: Path) -> tuple[int, int, int, int]:
    """``(width, height, bit depth, colour type)`` from a PNG's IHDR chunk."""
    try:
        with open(path, "rb") as f:
            head = f.read(26)
    except FileNotFoundError:
        raise FileNotFoundError(f"{path}: missing frame") from None
    if len(head) < 26 or head[:8] != _PNG_SIGNATURE or head[12:16] != b"IHDR":
        raise ValueError(f"{path}: not a PNG image")
    width, height, bits, colour = struct.unpack(">IIBB", head[16:26])
    return width, height, bits, colour


def _frame_numbers(folder: Path) -> list[int]:
    if not folder.is_dir():
        raise FileNotFoundError(f"{folder}: folder not found")
    numbers = []
    for path in folder.iterdir():
        stem = path.stem
        if path.suffix != ".png" or len(stem) != 6 or not stem.isdigit():
            raise ValueError(f"{path}: unexpected file (frames are named %06d.png)")
        numbers.append(int(stem))
    return sorted(numbers)


def _read_json(path: Path, required: bool = True) -> Any:
    if not path.is_file():
        if required:
            raise FileNotFoundError(f"{path}: not found")
        return None
    try:
        return json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ValueError(f"{path}: not valid JSON ({err})") from None


@dataclass(frozen=True)
class BlockVideoFolder:
    """A validated video folder; frames decode lazily.

    Attributes:
        root: the folder.
        intrinsics: the camera's :class:`Intrinsics`.
        library: the block library.
        n_frames: number of frames.
        keyframes: frames of ``keyframes.json``, or None.
        fps: frame rate (Hz).
    """

    root: Path
    intrinsics: Intrinsics
    library: tuple[BlockType, ...]
    n_frames: int
    keyframes: tuple[int, ...] | None
    fps: float

    def _path(self, channel: str, frame: int) -> Path:
        frame = check_int("frame", frame, minimum=0)
        if frame >= self.n_frames:
            raise ValueError(f"frame: expected < {self.n_frames}, got {frame}")
        return self.root / channel / f"{frame:06d}.png"

    def _read(self, channel: str, frame: int, flags: int) -> np.ndarray:
        path = self._path(channel, frame)
        image = cv2.imread(str(path), flags)
        if image is None:
            raise ValueError(f"{path}: unreadable image")
        return image

    def rgb(self, frame: int) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB."""
        return self._read("rgb", frame, cv2.IMREAD_COLOR)[..., ::-1].copy()

    def depth_mm(self, frame: int) -> np.ndarray:
        """``(H, W)`` float32 depth in mm, NaN where missing."""
        raw = self._read("depth", frame, cv2.IMREAD_UNCHANGED)
        return np.where(raw > 0, raw, np.nan).astype(np.float32)

    def labels(self, frame: int) -> np.ndarray:
        """Ground-truth ``(H, W)`` int32: block id, -1 table, -2 hands (needs ``labels/``)."""
        raw = self._read("labels", frame, cv2.IMREAD_UNCHANGED).astype(np.int32)
        return np.where(raw == _HAND_PNG, -2, raw - 1)

    def ground_truth(self) -> dict[str, Any] | None:
        """The parsed ``ground_truth.json``, or None if there is none."""
        return _read_json(self.root / "ground_truth.json", required=False)

    def ground_truth_states(self) -> list[AssemblyState]:
        """The ground-truth state sequence (``FileNotFoundError`` without ground truth)."""
        path = self.root / "ground_truth.json"
        truth = _read_json(path)
        if not isinstance(truth, Mapping) or not isinstance(truth.get("states"), list):
            raise ValueError(f"{path}: states: expected a list of states")
        return [
            state_from_json(s, self.library, source=f"{path}: states[{i}]")
            for i, s in enumerate(truth["states"])
        ]


def read_block_video(root: str | os.PathLike) -> BlockVideoFolder:
    """Open and validate a video folder (format in the module docstring).

    Raises:
        FileNotFoundError: a missing folder, ``intrinsics.json``, ``blocks.json`` or frame.
        ValueError: naming the file: bad JSON, frames missing from ``rgb`` or ``depth``, an RGB
            image that is not 8-bit colour, a depth image that is not 16-bit single-channel, an
            image whose size differs from ``intrinsics.json``, keyframes out of range.
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: video folder not found")
    path = root / "intrinsics.json"
    data = _read_json(path)
    intrinsics = Intrinsics.from_json(data, str(path))
    fps = data.get("fps", 30)
    if isinstance(fps, bool) or not isinstance(fps, int | float) or fps <= 0:
        raise ValueError(f"{path}: fps: expected a positive number, got {fps!r}")
    library = library_from_json(root / "blocks.json")
    rgb, depth = _frame_numbers(root / "rgb"), _frame_numbers(root / "depth")
    n_frames = max(rgb + depth, default=-1) + 1
    if n_frames == 0:
        raise ValueError(f"{root / 'rgb'}: no frames")
    expected = {"rgb": (8, _RGB), "depth": (16, _GREY), "labels": (8, _GREY)}
    channels = ["rgb", "depth"] + (["labels"] if (root / "labels").is_dir() else [])
    for channel in channels:
        for frame in range(n_frames):
            image = root / channel / f"{frame:06d}.png"
            width, height, bits, colour = _png_header(image)
            if (bits, colour) != expected[channel]:
                kind = {
                    "rgb": "8-bit RGB",
                    "depth": "16-bit single-channel (mm)",
                    "labels": "8-bit grey",
                }[channel]
                raise ValueError(
                    f"{image}: expected a {kind} PNG, got bit depth {bits}, colour type {colour}"
                )
            if (width, height) != (intrinsics.width, intrinsics.height):
                raise ValueError(
                    f"{image}: size {width}x{height} differs from {path} "
                    f"({intrinsics.width}x{intrinsics.height})"
                )
    keyframes = None
    key_path = root / "keyframes.json"
    key_data = _read_json(key_path, required=False)
    if key_data is not None:
        frames = key_data.get("keyframes") if isinstance(key_data, Mapping) else None
        if not isinstance(frames, list) or not all(
            isinstance(k, int) and not isinstance(k, bool) and 0 <= k < n_frames for k in frames
        ):
            raise ValueError(f"{key_path}: keyframes: expected frame numbers in [0, {n_frames})")
        keyframes = tuple(frames)
    return BlockVideoFolder(root, intrinsics, library, n_frames, keyframes, float(fps))


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"{path}: could not write the image")


def write_block_video(
    out: str | os.PathLike,
    *,
    rgb: Any,
    depth_mm: Any,
    intrinsics: Intrinsics = RIG_INTRINSICS,
    library: Iterable[BlockType] = LIBRARY,
    keyframes: Iterable[int] | None = None,
    ground_truth: Mapping[str, Any] | None = None,
    labels: Any = None,
    fps: float = 30.0,
) -> Path:
    """Write a video folder atomically (temporary sibling, then rename).

    Args:
        out: the folder; it must not exist yet (or be an empty folder).
        rgb: ``(T, H, W, 3)`` uint8 frames, with ``(H, W)`` the intrinsics' size.
        depth_mm: ``(T, H, W)`` depth in mm: float (NaN/inf/<= 0 = missing; rounded) or uint16.
        intrinsics, library: the camera and the block library.
        keyframes: optional frame numbers for ``keyframes.json``.
        ground_truth: optional JSON-serialisable ground truth for ``ground_truth.json``.
        labels: optional ``(T, H, W)`` ints, -2 hands, -1 table, block ids >= 0 (< 254).
        fps: frame rate, Hz.

    Returns:
        The folder.

    Raises:
        ValueError: naming the argument, on bad shapes, dtypes or values, or an ``out`` that
            is not empty.
    """
    out = Path(out)
    if not isinstance(intrinsics, Intrinsics):
        raise ValueError(f"intrinsics: expected Intrinsics, got {type(intrinsics).__name__}")
    size = (intrinsics.height, intrinsics.width)
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[1:] != (*size, 3) or not len(rgb):
        raise ValueError(
            f"rgb: expected (T, {size[0]}, {size[1]}, 3) uint8, got {rgb.shape} {rgb.dtype}"
        )
    depth_mm = np.asarray(depth_mm)
    if depth_mm.shape != rgb.shape[:3]:
        raise ValueError(f"depth_mm: expected shape {rgb.shape[:3]}, got {depth_mm.shape}")
    if depth_mm.dtype != np.uint16:
        check_array("depth_mm", depth_mm, (None, None, None), finite=False)
        mm = np.rint(np.where(np.isfinite(depth_mm), depth_mm, 0.0))
        depth_mm = np.where((mm > 0) & (mm <= 65535), mm, 0).astype(np.uint16)
    if labels is not None:
        labels = np.asarray(labels)
        if labels.shape != rgb.shape[:3] or not np.issubdtype(labels.dtype, np.integer):
            raise ValueError(
                f"labels: expected integer shape {rgb.shape[:3]}, got {labels.shape} {labels.dtype}"
            )
        if labels.min() < -2 or labels.max() >= _HAND_PNG - 1:
            raise ValueError("labels: expected -2 (hands), -1 (table) or block ids 0..253")
    frames = None
    if keyframes is not None:
        frames = [check_int(f"keyframes[{i}]", k, minimum=0) for i, k in enumerate(keyframes)]
        if any(k >= len(rgb) for k in frames):
            raise ValueError(f"keyframes: expected frame numbers < {len(rgb)}")
    check_new_folder("out", out)

    with staged_folder(out) as staging:
        channels = ["rgb", "depth"] + ([] if labels is None else ["labels"])
        for channel in channels:
            (staging / channel).mkdir()
        for t in range(len(rgb)):
            name = f"{t:06d}.png"
            _write_png(staging / "rgb" / name, np.ascontiguousarray(rgb[t, ..., ::-1]))
            _write_png(staging / "depth" / name, depth_mm[t])
            if labels is not None:
                png = np.where(labels[t] == -2, _HAND_PNG, labels[t] + 1).astype(np.uint8)
                _write_png(staging / "labels" / name, png)
        header = {**intrinsics.to_json(), "fps": float(fps)}
        (staging / "intrinsics.json").write_text(json.dumps(header, indent=1) + "\n")
        library_to_json(library, staging / "blocks.json")
        if frames is not None:
            (staging / "keyframes.json").write_text(json.dumps({"keyframes": frames}) + "\n")
        if ground_truth is not None:
            (staging / "ground_truth.json").write_text(json.dumps(dict(ground_truth)) + "\n")
    return out
