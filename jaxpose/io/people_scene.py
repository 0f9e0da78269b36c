"""On-disk format of a people scene (read by ``jaxpose pose``, ``track`` and ``multiview``).

A scene folder holds the images of one or more calibrated views of a posed body over a range of
motion-capture frames, with the ground truth beside them::

    DIR/
      scene.json            format, version, source clip and frames, frame time, seed, image size,
                            the cameras, the subject (sex, anthropometric parameters), joint names
      view_00/rgb/000000.png       8-bit RGB image of view 0, frame 0 (one file per frame)
      view_00/mask/000000.png      8-bit silhouette: 255 on the body (and its clothing), 0 elsewhere
      view_00/labels/000000.png    8-bit part labels: 0 background, 1 + index into PARTS15
      view_00/background.png       8-bit RGB background plate of view 0 (the empty scene as the
                                   camera sees it, for background subtraction); optional
      view_01/...
      ground_truth.npz      arrays, frame-major:
                              joints_3d (F, 21, 3) float32, world metres, SEMANTIC_JOINTS order
                              joints_2d (V, F, 21, 2) float32, pixels (x right, y down)
                              joint_depth (V, F, 21) float32, camera-frame depth in metres
                              plus per-model parameters named ``model_<name>`` (e.g. the
                              10-part quaternions, the 22 elliptic-cylinder DOF)

Cameras are stored as ``{"kind": "perspective", "K": 3x3, "R": 3x3, "t": 3}`` (``x ~ K (R X +
t)``) or ``{"kind": "orthographic", "scale": s, "R": 3x3, "t": 2}`` (``u = s (R X)[:2] + t``),
the two camera classes of :mod:`jaxpose.core.cameras`. Pixel ``(x, y)`` is the centre of the
pixel in column ``x``, row ``y`` (integer coordinates at pixel centres).

A scene is written into a temporary sibling folder and renamed into place at the end, so a failed
or interrupted run never leaves a half-written scene.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from jaxpose._atomic import check_new_folder, staged_folder
from jaxpose.core.cameras import OrthographicCamera, PerspectiveCamera

__all__ = [
    "SCENE_FORMAT",
    "SCENE_VERSION",
    "Scene",
    "camera_to_dict",
    "camera_from_dict",
    "write_scene",
    "read_scene",
]

SCENE_FORMAT = "jaxpose.people-scene"
SCENE_VERSION = 1
_CHANNELS = ("rgb", "mask", "labels")

Camera = PerspectiveCamera | OrthographicCamera


def camera_to_dict(camera: Camera) -> dict[str, Any]:
    """JSON-ready description of a single (unbatched) camera."""
    if isinstance(camera, PerspectiveCamera):
        return {
            "kind": "perspective",
            "K": np.asarray(camera.K, float).tolist(),
            "R": np.asarray(camera.R, float).tolist(),
            "t": np.asarray(camera.t, float).tolist(),
        }
    if isinstance(camera, OrthographicCamera):
        return {
            "kind": "orthographic",
            "scale": float(np.asarray(camera.scale)),
            "R": np.asarray(camera.R, float).tolist(),
            "t": np.asarray(camera.t, float).tolist(),
        }
    raise ValueError(f"camera: expected a PerspectiveCamera or OrthographicCamera, got {camera!r}")


def camera_from_dict(entry: Mapping[str, Any], *, where: str = "camera") -> Camera:
    """Inverse of :func:`camera_to_dict`; ``ValueError`` naming ``where`` on a malformed entry."""
    kind = entry.get("kind") if isinstance(entry, Mapping) else None
    try:
        if kind == "perspective":
            return PerspectiveCamera(entry["K"], entry["R"], entry["t"])
        if kind == "orthographic":
            return OrthographicCamera(entry["scale"], entry["R"], entry["t"])
    except (KeyError, TypeError) as err:
        raise ValueError(f"{where}: malformed {kind} camera ({err})") from None
    raise ValueError(f"{where}: kind must be 'perspective' or 'orthographic', got {kind!r}")


@dataclass(frozen=True)
class Scene:
    """A scene folder opened for reading; images load lazily.

    Attributes:
        root: the scene folder.
        meta: the parsed ``scene.json``.
        cameras: one camera per view.
        ground_truth: the arrays of ``ground_truth.npz``.
    """

    root: Path
    meta: dict[str, Any]
    cameras: tuple[Camera, ...]
    ground_truth: dict[str, np.ndarray] = field(repr=False)

    @property
    def n_views(self) -> int:
        return len(self.cameras)

    @property
    def n_frames(self) -> int:
        return int(self.meta["n_frames"])

    @property
    def image_size(self) -> tuple[int, int]:
        """``(H, W)`` in pixels."""
        height, width = self.meta["image_size"]
        return int(height), int(width)

    def _path(self, channel: str, view: int, frame: int) -> Path:
        if not 0 <= view < self.n_views:
            raise ValueError(f"view: expected 0 <= view < {self.n_views}, got {view}")
        if not 0 <= frame < self.n_frames:
            raise ValueError(f"frame: expected 0 <= frame < {self.n_frames}, got {frame}")
        return self.root / f"view_{view:02d}" / channel / f"{frame:06d}.png"

    def _read(self, channel: str, view: int, frame: int, flags: int) -> np.ndarray:
        path = self._path(channel, view, frame)
        image = cv2.imread(str(path), flags)
        if image is None:
            raise FileNotFoundError(f"{path}: missing or unreadable image")
        return image

    def rgb(self, view: int, frame: int) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB image."""
        return self._read("rgb", view, frame, cv2.IMREAD_COLOR)[..., ::-1].copy()

    def mask(self, view: int, frame: int) -> np.ndarray:
        """``(H, W)`` bool silhouette."""
        return self._read("mask", view, frame, cv2.IMREAD_GRAYSCALE) > 127

    def background(self, view: int) -> np.ndarray:
        """``(H, W, 3)`` uint8 RGB background plate of ``view`` (FileNotFoundError if absent)."""
        self._path("rgb", view, 0)
        path = self.root / f"view_{view:02d}" / "background.png"
        image = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if image is None:
            raise FileNotFoundError(f"{path}: missing or unreadable background plate")
        return image[..., ::-1].copy()

    def labels(self, view: int, frame: int) -> np.ndarray:
        """``(H, W)`` int32 part labels, -1 background, else an index into ``PARTS15``."""
        return self._read("labels", view, frame, cv2.IMREAD_GRAYSCALE).astype(np.int32) - 1


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise OSError(f"{path}: could not write the image")


def write_scene(
    out: str | os.PathLike,
    *,
    meta: Mapping[str, Any],
    cameras: Sequence[Camera],
    rgb: np.ndarray,
    masks: np.ndarray,
    labels: np.ndarray,
    ground_truth: Mapping[str, np.ndarray],
    backgrounds: np.ndarray | None = None,
) -> Path:
    """Write a scene folder atomically (temporary sibling, then rename).

    Args:
        out: the scene folder; it must not exist yet (or be an empty folder).
        meta: JSON-serialisable metadata (clip, frames, frame_time, seed, subject, ...); the
            format, version, image size, frame count and cameras are added here.
        cameras: ``V`` cameras.
        rgb: ``(V, F, H, W, 3)`` uint8 images.
        masks: ``(V, F, H, W)`` bool silhouettes.
        labels: ``(V, F, H, W)`` int part labels, -1 background, 0..254 parts.
        ground_truth: arrays for ``ground_truth.npz``.
        backgrounds: optional ``(V, H, W, 3)`` uint8 background plates.

    Returns:
        The scene folder.
    """
    out = Path(out)
    rgb, masks, labels = np.asarray(rgb), np.asarray(masks), np.asarray(labels)
    if rgb.ndim != 5 or rgb.shape[-1] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected (V, F, H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    n_views, n_frames, height, width, _ = rgb.shape
    if len(cameras) != n_views:
        raise ValueError(f"cameras: expected {n_views} cameras (one per view), got {len(cameras)}")
    for name, array in (("masks", masks), ("labels", labels)):
        if array.shape != rgb.shape[:4]:
            raise ValueError(f"{name}: expected shape {rgb.shape[:4]}, got {array.shape}")
    if backgrounds is not None:
        backgrounds = np.asarray(backgrounds)
        if backgrounds.shape != (n_views, height, width, 3) or backgrounds.dtype != np.uint8:
            raise ValueError(
                f"backgrounds: expected ({n_views}, {height}, {width}, 3) uint8, got "
                f"{backgrounds.shape} {backgrounds.dtype}"
            )
    if labels.min(initial=0) < -1 or labels.max(initial=0) > 254:
        raise ValueError("labels: expected values in -1..254")
    check_new_folder("out", out)

    with staged_folder(out) as staging:
        for view in range(n_views):
            for channel in _CHANNELS:
                (staging / f"view_{view:02d}" / channel).mkdir(parents=True)
            if backgrounds is not None:
                _write_png(staging / f"view_{view:02d}" / "background.png",
                           backgrounds[view, ..., ::-1])  # fmt: skip
            for frame in range(n_frames):
                name = f"{frame:06d}.png"
                base = staging / f"view_{view:02d}"
                _write_png(base / "rgb" / name, rgb[view, frame, ..., ::-1])
                _write_png(base / "mask" / name, masks[view, frame].astype(np.uint8) * 255)
                _write_png(base / "labels" / name, (labels[view, frame] + 1).astype(np.uint8))
        header = dict(meta)
        header.update(
            format=SCENE_FORMAT,
            version=SCENE_VERSION,
            image_size=[height, width],
            n_frames=n_frames,
            cameras=[camera_to_dict(c) for c in cameras],
        )
        (staging / "scene.json").write_text(json.dumps(header, indent=1))
        np.savez_compressed(staging / "ground_truth.npz", **dict(ground_truth))
    return out


def read_scene(root: str | os.PathLike) -> Scene:
    """Open a scene folder written by :func:`write_scene`.

    Raises:
        FileNotFoundError: if the folder, ``scene.json`` or ``ground_truth.npz`` is missing.
        ValueError: if ``scene.json`` is not a jaxpose people scene of a known version.
    """
    root = Path(root)
    header_path = root / "scene.json"
    if not header_path.is_file():
        raise FileNotFoundError(f"{header_path}: not found (is {root} a jaxpose scene folder?)")
    try:
        meta = json.loads(header_path.read_text())
    except json.JSONDecodeError as err:
        raise ValueError(f"{header_path}: not valid JSON ({err})") from None
    if not isinstance(meta, dict) or meta.get("format") != SCENE_FORMAT:
        raise ValueError(f"{header_path}: format must be {SCENE_FORMAT!r}")
    if meta.get("version") != SCENE_VERSION:
        raise ValueError(f"{header_path}: unsupported version {meta.get('version')!r}")
    for key in ("image_size", "n_frames", "cameras"):
        if key not in meta:
            raise ValueError(f"{header_path}: missing field {key!r}")
    cameras = tuple(
        camera_from_dict(entry, where=f"{header_path}: cameras[{i}]")
        for i, entry in enumerate(meta["cameras"])
    )
    truth_path = root / "ground_truth.npz"
    if not truth_path.is_file():
        raise FileNotFoundError(f"{truth_path}: not found")
    with np.load(truth_path) as archive:
        ground_truth = {name: archive[name] for name in archive.files}
    return Scene(root=root, meta=meta, cameras=cameras, ground_truth=ground_truth)
