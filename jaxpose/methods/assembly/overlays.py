"""Output of paper 003's parser: overlays of registered templates and the folder run.

:func:`overlay` draws the decoded state's sub-parts where registration put them (poses
``(theta [rad], tx [px], ty [px])`` of eq. 7, templates of :func:`jaxpose.render.render_template`
at the rig's camera); :func:`parse_video_folder` trains, parses and writes the JSON-ready result
and overlay PNGs of ``jaxpose assembly``.

Public API: ``overlay``, ``parse_video_folder``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from jaxtyping import Array, ArrayLike, Int

from jaxpose._atomic import check_new_folder, staged_folder
from jaxpose._checks import (
    check_array,
    check_probability,
)
from jaxpose.assembly.boxes import boxes_from_layout, footprint_centroid_px
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.assembly.state import AssemblyState, edges_with_poses, layout
from jaxpose.io.block_video import BlockVideoFolder, read_block_video
from jaxpose.methods.assembly.decoding import ParseResult, parse_video
from jaxpose.methods.assembly.training import AssemblyModel
from jaxpose.render.templates import render_template

__all__ = [
    "overlay",
    "parse_video_folder",
]


def overlay(
    frame_rgb: ArrayLike,
    state: AssemblyState,
    poses: ArrayLike,
    *,
    opacity: float = 0.6,
) -> Int[np.ndarray, "H W 3"]:
    """The frame with the registered templates of ``state`` blended over it (``--out`` PNGs).

    Args:
        frame_rgb: ``(H, W, 3)`` uint8 frame.
        state: the state whose sub-parts were registered.
        poses: ``(C, 3)`` ``(theta, tx, ty)`` per sub-part (``layout`` order); rows with NaN
            (sub-parts on the bare table) are not drawn.
        opacity: template opacity in [0, 1].

    Returns:
        ``(H, W, 3)`` uint8 RGB (write with ``cv2.imwrite`` after ``[..., ::-1]``).
    """
    frame = np.asarray(check_array("frame_rgb", frame_rgb, (None, None, 3), dtype="any"))
    if frame.dtype != np.uint8:
        raise ValueError(f"frame_rgb: expected uint8, got dtype {frame.dtype}")
    if not isinstance(state, AssemblyState):
        raise ValueError(f"state: expected an AssemblyState, got {type(state).__name__}")
    parts = layout(state)
    poses = np.asarray(check_array("poses", poses, (len(parts), 3), finite=False, allow_empty=True))
    check_probability("opacity", opacity)
    out = frame.astype(np.float32) / 255
    for part, pose in zip(parts, poses, strict=True):
        if not np.all(np.isfinite(pose)):
            continue
        boxes = boxes_from_layout(part, state.library)
        t = render_template(
            boxes,
            frame.shape[:2],
            pose,
            focal_px=FOCAL_PX,
            camera_height_mm=CAMERA_HEIGHT_MM,
            origin_px=footprint_centroid_px(boxes),
        )
        a = opacity * np.asarray(t.alpha)[..., None]
        out = out * (1 - a) + opacity * np.asarray(t.rgb)
    return np.clip(np.rint(out * 255), 0, 255).astype(np.uint8)


def _json_pose(pose: np.ndarray) -> list[list[float | None]]:
    return [[float(v) if np.isfinite(v) else None for v in row] for row in pose]


def _to_json(model: AssemblyModel, folder: BlockVideoFolder, result: ParseResult, **run) -> dict:
    runs, start = [], 0
    for t in range(1, len(result.path) + 1):
        if t == len(result.path) or result.path[t] != result.path[start]:
            s = int(result.path[start])
            runs.append(
                {
                    "state": s,
                    "first_frame": int(result.frames[start]),
                    "last_frame": int(result.frames[t - 1]),
                    "edges": edges_with_poses(model.space.states[s]),
                }
            )
            start = t
    return {
        "video": str(folder.root),
        **run,
        "n_states": len(model.space),
        "log_score": result.log_score,
        "visited_fraction": result.visited_fraction,
        "frames": result.frames.tolist(),
        "path": result.path.tolist(),
        "sequence": runs,
        "poses": [_json_pose(p) for p in result.poses],
        "timings": result.timings,
    }


def _write_overlays(out_dir: Path, folder: BlockVideoFolder, result: ParseResult) -> list[str]:
    """Overlay PNGs staged in a temporary sibling, renamed into place at the end."""
    names = []
    with staged_folder(out_dir, "out_dir") as staging:
        for f, state, pose in zip(result.frames, result.states, result.poses, strict=True):
            name = f"overlay_{int(f):06d}.png"
            image = overlay(folder.rgb(int(f)), state, pose)
            if not cv2.imwrite(str(staging / name), np.ascontiguousarray(image[..., ::-1])):
                raise OSError(f"{staging / name}: could not write the image")
            names.append(name)
    return names


def parse_video_folder(
    video_dir: str | os.PathLike,
    model: AssemblyModel | Sequence[str | os.PathLike],
    *,
    modality: str = "rgb",
    prune: float = 0.0,
    frames: str | None = None,
    out_dir: str | os.PathLike | None = None,
    key: Array | None = None,
) -> dict[str, Any]:
    """Parse one video folder and return a JSON-ready summary (``jaxpose assembly``).

    Args:
        video_dir: the video folder (``jaxpose.io.block_video`` format).
        model: a trained :class:`AssemblyModel`, or training video folders to train one on.
        modality, prune, frames: as :func:`parse_video`.
        out_dir: if given, a new (or empty) folder receiving ``overlay_%06d.png`` per parsed
            frame; it is only created once parsing succeeded.
        key: PRNG key when training (required then).

    Returns:
        ``{"video", "modality", "prune", "granularity", "n_states", "log_score",
        "visited_fraction", "frames", "path", "sequence": [{"state", "first_frame",
        "last_frame", "edges": edges_with_poses(state)}, ...], "poses", "timings"[,
        "overlays"]}``; ``poses`` per parsed frame, ``null`` for sub-parts on the bare table.

    Raises:
        ValueError / FileNotFoundError: bad folders or arguments, before anything is written.
    """
    folder = read_block_video(video_dir)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        check_new_folder("out_dir", out)
    if not isinstance(model, AssemblyModel):
        if key is None:
            raise ValueError("key: required to train a model from training video folders")
        model = AssemblyModel.train(model, key)
    result = parse_video(model, folder, modality=modality, prune=prune, frames=frames)
    summary = _to_json(
        model,
        folder,
        result,
        modality=modality,
        prune=float(prune),
        granularity="keyframes" if frames == "keyframes" else "frames",
    )
    if out is not None:
        summary["overlays"] = _write_overlays(out, folder, result)
    return summary
