"""Paper 003's test world: RGB-D videos of DUPLO-like blocks being assembled on a table.

A frame is drawn by :mod:`jaxpose.synth.block_scene` and the sequence of states by the action
scripts of :mod:`jaxpose.synth.block_scripts`; this module moves the sub-parts on the table,
brings the hands in and out and assembles the video with its ground truth.

The scene imitates the capture rig of paper 003 sec. 5.1 (facts in
``shared/data/assembly_rig.md``): a 320x240, 30 Hz RGB-D camera 606 mm above a table, looking
straight down (rotated 180 degrees about x), with the published intrinsics ``fx = 268.9122``,
``fy = 269.5376``, ``cx = cy = 158.4105`` px. ``cy`` equals ``cx`` in the published file (it looks
like a copy of ``cx``, the image centre row would be 119.5); it is used *as published*, so the
optical axis meets the image at row 158.4. The radial distortion ``k1 = 0.0428, k2 = -0.1565`` is
recorded in the video's ``intrinsics.json`` but not applied when rendering (the frames are ideal
pinhole images; the distortion moves a point at the image corner by < 2 px).

**Frames and units.** The table frame has its origin on the table under the camera, ``z`` up,
``x`` to the right of the image and ``y`` towards its top; the camera sees
``X in [-357, 364]``, ``Y in [-183, 356]`` mm. Everything in this module is in mm; meshes are
handed to :func:`jaxpose.synth.shading.render_rgbd` in metres. Each sub-part of an
:class:`~jaxpose.assembly.state.AssemblyState` is placed on the table by a planar
:class:`TablePose` of its canonical frame (:func:`~jaxpose.assembly.state.layout`); its lowest
level rests on the table. Loose blocks are not part of a state and are out of view (in the pile).

**Videos** (:func:`build_video`): from the empty state, the actions of a target model
(:data:`~jaxpose.assembly.state_space.TARGET_MODELS`) are applied one at a time; each state is
held for some frames while its sub-parts drift smoothly on the table; a hand comes in from the
border shortly before each action and leaves after it. ``"controlled"`` videos follow the
build order with hands only near actions, so every state has hand-free frames (paper sec.
5.1.1). ``"child"`` videos (sec. 5.1.2) add wrong placements that are later removed,
removals and re-placements, mis-copied (colour-swapped) models, unfinished models, knocked-down
models, hands passing over the blocks at any time, lighting changes, motion blur and depth
holes. Ground truth: the state sequence, the state of every frame, the action times and one
keyframe per state, the least-occluded frame (sec. 5.1.2).

Public API: ``BlockVideo``, ``build_video``, ``save_video``, ``write_block_videos``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from jaxpose._atomic import check_new_folder, staged_folder
from jaxpose._checks import check_choice, check_int
from jaxpose.assembly.actions import (
    sub_part_motion,
)
from jaxpose.assembly.blocks import (
    BRICK_HEIGHT_MM,
    STUD_HEIGHT_MM,
)
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FPS, RIG_INTRINSICS
from jaxpose.assembly.state import AssemblyState, components, layout, state_to_json
from jaxpose.io.block_video import write_block_video
from jaxpose.synth.block_scene import (
    _LIGHT,
    _WORK_X,
    _WORK_Y,
    HAND,
    HandPose,
    TablePose,
    _placed_blocks,
    _planar,
    render_state,
    rig_camera,
)
from jaxpose.synth.block_scripts import (
    KINDS,
    Step,
    VideoConfig,
    _check_target,
    _preset,
    _script,
    video_plan,
)
from jaxpose.synth.raster import rasterize_scene

__all__ = [
    "BlockVideo",
    "build_video",
    "save_video",
    "write_block_videos",
]

# ----------------------------------------------------------------------------- table motion


def _compose(p: TablePose, q: TablePose) -> TablePose:
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    return TablePose(
        p.x_mm + c * q.x_mm - s * q.y_mm, p.y_mm + s * q.x_mm + c * q.y_mm, p.yaw + q.yaw
    )


def _inverse(p: TablePose) -> TablePose:
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    return TablePose(-c * p.x_mm - s * p.y_mm, s * p.x_mm - c * p.y_mm, -p.yaw)


def _planar_motion(m: BlockPlacement) -> TablePose:
    return TablePose(m.x_mm, m.y_mm, m.quarter_turns * math.pi / 2)


def _footprint(state: AssemblyState, part: dict[int, BlockPlacement]) -> tuple[np.ndarray, float]:
    """Centre ``(2,)`` (sub-part frame, mm) and radius of a sub-part's footprint."""
    centres = np.array([(p.x_mm, p.y_mm) for p in part.values()])
    reach = [math.hypot(*state.library[b].size_mm[:2]) / 2 for b in part]
    centre = (centres.min(0) + centres.max(0)) / 2
    return centre, max(np.linalg.norm(centres - centre, axis=1) + reach)


def _centre_on_table(state, part, pose: TablePose) -> np.ndarray:
    rot, shift = _planar(pose)
    return rot[:2, :2] @ _footprint(state, part)[0] + shift[:2]


def _fits(centre, radius, others) -> bool:
    inside = _WORK_X[0] <= centre[0] <= _WORK_X[1] and _WORK_Y[0] <= centre[1] <= _WORK_Y[1]
    return inside and all(np.linalg.norm(centre - c) > radius + r + 8.0 for c, r in others)


def _place_free(state, parts, poses, rng) -> list[TablePose]:
    """Fill the ``None`` entries of ``poses`` with random spots clear of the other sub-parts."""
    others = [
        (_centre_on_table(state, parts[i], p), _footprint(state, parts[i])[1])
        for i, p in enumerate(poses)
        if p is not None
    ]
    out = list(poses)
    for i, pose in enumerate(poses):
        if pose is not None:
            continue
        local, radius = _footprint(state, parts[i])
        for _ in range(200):
            centre = rng.uniform((_WORK_X[0], _WORK_Y[0]), (_WORK_X[1], _WORK_Y[1]))
            if _fits(centre, radius, others):
                break
        yaw = rng.uniform(-math.pi, math.pi)
        rot = _planar(TablePose(0.0, 0.0, yaw))[0][:2, :2]
        out[i] = TablePose(*(centre - rot @ local), yaw)
        others.append((centre, radius))
    return out


def _carry(prev, prev_poses, new, step: Step, rng) -> list[TablePose]:
    """Table poses of ``new``'s sub-parts after ``step``: untouched sub-parts stay, the
    sub-part acted on (that of a, else b) keeps its place, new sub-parts go to free spots."""
    prev_parts, new_parts = components(prev), components(new)
    poses: list[TablePose | None] = [
        prev_poses[prev_parts.index(c)] if c in prev_parts else None for c in new_parts
    ]
    for anchor in step[1:3]:
        src, dst = prev.component_of(anchor), new.component_of(anchor)
        if src is None or dst is None or dst in prev_parts:
            continue
        held = prev_poses[prev_parts.index(src)]
        if set(src) <= set(dst):
            motion = _inverse(_planar_motion(sub_part_motion(prev, new, anchor)))
        else:
            motion = _planar_motion(sub_part_motion(new, prev, anchor))
        poses[new_parts.index(dst)] = _compose(held, motion)
        break
    return _place_free(new, layout(new), poses, rng)


def _drift(state, poses, config: VideoConfig, rng) -> list[TablePose]:
    """End-of-state poses: each sub-part drifted a little, kept in the workspace and apart."""
    parts = layout(state)
    out = list(poses)
    for i, pose in enumerate(poses):
        moved = TablePose(
            pose.x_mm + rng.uniform(-1, 1) * config.drift_mm,
            pose.y_mm + rng.uniform(-1, 1) * config.drift_mm,
            pose.yaw + rng.uniform(-1, 1) * config.drift_yaw,
        )
        others = [
            (_centre_on_table(state, parts[j], p), _footprint(state, parts[j])[1])
            for j, p in enumerate(out)
            if j != i
        ]
        radius = _footprint(state, parts[i])[1]
        if _fits(_centre_on_table(state, parts[i], moved), radius, others):
            out[i] = moved
    return out


def _smoothstep(u: np.ndarray) -> np.ndarray:
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3 - 2 * u)


# ----------------------------------------------------------------------------- videos


class BlockVideo(NamedTuple):
    """A rendered block-assembly video with its ground truth.

    Attributes:
        rgb: ``(T, H, W, 3)`` uint8 frames (30 Hz).
        depth_mm: ``(T, H, W)`` float32 depth in mm, NaN where missing.
        labels: ``(T, H, W)`` int16 block id, :data:`TABLE` or :data:`HAND`.
        states: the state sequence (one entry per held state; a state may recur).
        frame_states: ``(T,)`` int32 index into ``states`` of every frame.
        actions: ``{"frame", "action" ("connect" | "disconnect"), "a", "b"[, "label"]}`` per
            action; ``frame`` is the first frame of the resulting state; ``label`` is the
            :meth:`EdgeLabel.to_json` read in the frames of ``layout`` of the previous state.
        keyframes: ``(S,)`` int32, per state its least-occluded frame (sec. 5.1.2).
        occlusion: ``(T,)`` float32, fraction of the state's block pixels hidden by hands.
        table_poses: per frame, the :class:`TablePose` of every sub-part.
        meta: ``{"kind", "target", "seed", "fps", "camera_height_mm"}``.
    """

    rgb: np.ndarray
    depth_mm: np.ndarray
    labels: np.ndarray
    states: tuple[AssemblyState, ...]
    frame_states: np.ndarray
    actions: tuple[dict, ...]
    keyframes: np.ndarray
    occlusion: np.ndarray
    table_poses: tuple[tuple[TablePose, ...], ...]
    meta: dict

    def ground_truth(self) -> dict[str, Any]:
        """The JSON-ready ground truth (``ground_truth.json`` of :mod:`jaxpose.io.block_video`)."""
        return {
            **self.meta,
            "n_frames": len(self.frame_states),
            "states": [state_to_json(s) for s in self.states],
            "frame_states": self.frame_states.tolist(),
            "actions": list(self.actions),
            "keyframes": self.keyframes.tolist(),
            "occlusion": [round(float(o), 4) for o in self.occlusion],
            "table_poses": [[list(p) for p in poses] for poses in self.table_poses],
        }


def _timeline(n_states: int, config: VideoConfig, rng) -> np.ndarray:
    """Start frames ``(S + 1,)`` of the states (the last entry is the frame count)."""
    lo, hi = config.hold_frames
    return np.concatenate([[0], np.cumsum(rng.integers(lo, hi + 1, n_states))])


def _hand_track(spot, height, start, stop, peak, rng) -> dict[int, HandPose]:
    """A reach: the fingertips travel from beyond the border to ``spot`` (mm), arriving at
    frame ``peak``, and back, over the frames ``[start, stop)``."""
    direction = rng.choice([-math.pi / 2, 0.0, math.pi / 2]) + rng.uniform(-0.6, 0.6)
    entry = np.asarray(spot) + 450.0 * np.array([math.cos(direction), math.sin(direction)])
    frames = np.arange(start, stop)
    width = np.where(frames < peak, peak - start + 0.5, stop - peak - 0.5)
    near = _smoothstep(1.0 - np.abs(frames - peak) / np.maximum(width, 1.0))
    curl = rng.uniform(0.2, 0.8)
    return {
        int(f): HandPose(tuple(entry + w * (np.asarray(spot) - entry)), height, direction, curl)
        for f, w in zip(frames, near, strict=True)
    }


def _block_centre(state: AssemblyState, poses, block: int) -> np.ndarray | None:
    for part, pose in zip(layout(state), poses, strict=True):
        if block in part:
            return _centre_on_table(state, part, pose)
    return None


def _occlusion(state, poses, labels: np.ndarray, camera) -> float:
    """Fraction of the blocks' pixels (rendered without hands) that hands cover."""
    blocks = _placed_blocks(state, poses)
    if not blocks:
        return 0.0
    frags = rasterize_scene([(v / 1000.0, f, b) for b, v, f in blocks], camera, labels.shape)
    total = int(frags.mask.sum())
    return 0.0 if total == 0 else float(np.sum(frags.mask & (labels == HAND)) / total)


def build_video(
    target: Any,
    kind: str = "controlled",
    seed: int = 0,
    *,
    config: VideoConfig | None = None,
    table: str = "gravel",
) -> BlockVideo:
    """Render a video of someone building ``target`` (paper 003 sec. 5.1).

    Args:
        target: a :class:`TargetModel`, its name or its index in ``TARGET_MODELS``.
        kind: ``"controlled"`` or ``"child"`` (selects the preset :class:`VideoConfig`).
        seed: integer seed; the video is a deterministic function of its arguments.
        config: overrides the preset (e.g. shorter holds for tests).
        table: the table photograph.

    Returns:
        A :class:`BlockVideo`; its ground-truth states replay from the empty state through
        its actions, and every keyframe shows its state.
    """
    target = _check_target(target)
    config = _preset(kind, config)
    seed = check_int("seed", seed, minimum=0)
    rng = np.random.default_rng(seed)
    camera = rig_camera()
    steps, states = _script(target, config, rng)
    starts = _timeline(len(states), config, rng)
    n_frames = int(starts[-1])

    # per-state start and end poses, then per-frame interpolation
    begin, end = [[]], [[]]
    for k, step in enumerate(steps):
        begin.append(_carry(states[k], end[k], states[k + 1], step, rng))
        end.append(_drift(states[k + 1], begin[-1], config, rng))
    frame_states = np.repeat(np.arange(len(states), dtype=np.int32), np.diff(starts))
    alpha = _smoothstep(
        (np.arange(n_frames) - starts[frame_states])
        / np.maximum(np.diff(starts)[frame_states] - 1, 1)
    )
    table_poses = tuple(
        tuple(
            TablePose(*((1 - w) * np.asarray(p) + w * np.asarray(q)))
            for p, q in zip(begin[k], end[k], strict=True)
        )
        for k, w in zip(frame_states, alpha, strict=True)
    )

    # hands: one reach around each action, and passes over the blocks for the child kind
    hands: dict[int, list] = {}
    blurred: set[int] = set()
    reach = config.reach_frames
    top = max((p.z_mm for s in states for part in layout(s) for p in part.values()), default=0)
    height = top + BRICK_HEIGHT_MM + STUD_HEIGHT_MM + 45.0
    tracks = []
    for k, step in enumerate(steps):
        t = int(starts[k + 1])
        spot = _block_centre(states[k + 1], begin[k + 1], step[2])
        if spot is None:
            spot = _block_centre(states[k], end[k], step[2])
        tracks.append((spot, t - reach, t + reach, t))
    for k in range(len(states)):
        if states[k].is_empty() or rng.random() >= config.p_pass:
            continue
        peak = int(rng.integers(starts[k] + reach, starts[k + 1] - reach + 1))
        centre = _block_centre(states[k], begin[k], states[k].blocks[0])
        tracks.append((centre, peak - reach, peak + reach, peak))
    for spot, start, stop, peak in tracks:
        scale = rng.uniform(*config.hand_scale)
        blur = rng.random() < config.p_blur
        for f, pose in _hand_track(
            spot, height + rng.uniform(0, 20), max(start, 0), min(stop, n_frames), peak, rng
        ).items():
            hands.setdefault(f, []).append((pose, scale))
            if blur:
                blurred.add(f)

    # render
    phase = rng.uniform(0, 2 * math.pi)
    shape = (n_frames, RIG_INTRINSICS.height, RIG_INTRINSICS.width)
    rgb, depth = np.empty((*shape, 3), np.uint8), np.empty(shape, np.float32)
    labels, occlusion = np.empty(shape, np.int16), np.zeros(n_frames, np.float32)
    for f in range(n_frames):
        state, poses = states[frame_states[f]], table_poses[f]
        gain = 1.0 + config.lighting * math.sin(2 * math.pi * f / 90.0 + phase)
        light = _LIGHT._replace(diffuse=_LIGHT.diffuse * gain, ambient=_LIGHT.ambient * gain)
        effects = config.effects
        if f in blurred:
            angle = -math.degrees(hands[f][0][0].direction)
            effects = effects._replace(blur_length=5, blur_angle=angle)
        frame = render_state(
            state,
            poses,
            camera,
            hands=hands.get(f, ()),
            table=table,
            light=light,
            effects=effects,
            rng=rng,
        )
        rgb[f], depth[f], labels[f] = frame
        if f in hands:
            occlusion[f] = _occlusion(state, poses, frame.labels, camera)
    keyframes = []
    for k in range(len(states)):
        frames = np.arange(starts[k], starts[k + 1])
        middle = (starts[k] + starts[k + 1] - 1) / 2
        keyframes.append(int(frames[np.lexsort((np.abs(frames - middle), occlusion[frames]))[0]]))
    actions = []
    for k, (action, a, b, label) in enumerate(steps):
        entry = {"frame": int(starts[k + 1]), "action": action, "a": a, "b": b}
        if label is not None:
            entry["label"] = label.to_json()
        actions.append(entry)
    meta = {
        "kind": kind,
        "target": target.name,
        "seed": seed,
        "fps": FPS,
        "camera_height_mm": CAMERA_HEIGHT_MM,
    }
    return BlockVideo(
        rgb,
        depth,
        labels,
        tuple(states),
        frame_states,
        tuple(actions),
        np.asarray(keyframes, np.int32),
        occlusion,
        table_poses,
        meta,
    )


def save_video(video: BlockVideo, out: str | os.PathLike) -> Path:
    """Write ``video`` in the on-disk format of :mod:`jaxpose.io.block_video`."""
    if not isinstance(video, BlockVideo):
        raise ValueError(f"video: expected a BlockVideo, got {type(video).__name__}")
    return write_block_video(
        out,
        rgb=video.rgb,
        depth_mm=video.depth_mm,
        intrinsics=RIG_INTRINSICS,
        library=video.states[0].library,
        keyframes=video.keyframes.tolist(),
        ground_truth=video.ground_truth(),
        labels=video.labels,
    )


def write_block_videos(
    out: str | os.PathLike,
    kind: str = "controlled",
    n_videos: int = 30,
    seed: int = 0,
    *,
    config: VideoConfig | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Write ``n_videos`` videos to ``out/video_000``, ... and ``out/index.json``
    (``progress(done, total)`` is called after each video).

    Video ``i`` builds ``TARGET_MODELS[i % 6]`` (so 30 controlled videos are five of each
    model, as in paper 003 sec. 5.1.1) with a seed drawn from ``(seed, i)``
    (:func:`video_plan`). The whole folder is staged in a temporary sibling and renamed at the
    end: nothing half-written is left behind.
    ``out`` must not exist or be an empty folder. This is what ``jaxpose synth blocks`` runs.

    The index: ``{"format": "jaxpose.block_videos", "version": 1, "kind", "seed",
    "videos": [{"dir", "target", "seed", "n_frames", "n_states"}, ...]}``.
    """
    out = Path(out)
    check_choice("kind", kind, KINDS)
    n_videos = check_int("n_videos", n_videos, minimum=1)
    seed = check_int("seed", seed, minimum=0)
    check_new_folder("out", out)
    with staged_folder(out) as staging:
        entries = []
        for i in range(n_videos):
            target, video_seed = video_plan(i, seed)
            video = build_video(target, kind, video_seed, config=config)
            save_video(video, staging / f"video_{i:03d}")
            entries.append(
                {
                    "dir": f"video_{i:03d}",
                    "target": target.name,
                    "seed": video_seed,
                    "n_frames": len(video.frame_states),
                    "n_states": len(video.states),
                }
            )
            if progress is not None:
                progress(i + 1, n_videos)
        index = {
            "format": "jaxpose.block_videos",
            "version": 1,
            "kind": kind,
            "seed": seed,
            "videos": entries,
        }
        (staging / "index.json").write_text(json.dumps(index, indent=1) + "\n")
    return out
