"""Paper 003's test world: RGB-D videos of DUPLO-like blocks being assembled on a table.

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

**Rendering** (:func:`render_state`): trimesh boxes with cylinder studs in the library colours
(flat shaded), a table plane textured with a scikit-image photograph, skin-coloured articulated
hands (capsules) hovering above the assembly, one directional light, then the sensor effects of
:class:`SensorEffects` (pixel noise, Kinect-like depth noise, depth holes, motion blur). Labels:
block id ``>= 0``, :data:`TABLE` (-1), :data:`HAND` (-2).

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
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import trimesh

from jaxpose._atomic import check_new_folder, staged_folder
from jaxpose._checks import check_choice, check_int, check_rng
from jaxpose.assembly.actions import (
    connect,
    disconnect,
    engaging_labels,
    placement_label,
    sub_part_motion,
)
from jaxpose.assembly.blocks import (
    BRICK_HEIGHT_MM,
    STUD_DIAMETER_MM,
    STUD_HEIGHT_MM,
    BlockType,
)
from jaxpose.assembly.lattice import BlockPlacement, EdgeLabel
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FPS, RIG_INTRINSICS
from jaxpose.assembly.state import AssemblyState, components, layout, state_to_json
from jaxpose.assembly.state_space import TARGET_MODELS, TargetModel, build_actions
from jaxpose.core.geometry import PerspectiveCamera
from jaxpose.io.block_video import write_block_video
from jaxpose.synth.raster import rasterize_scene
from jaxpose.synth.rig import look_at_camera
from jaxpose.synth.shading import (
    DirectionalLight,
    ShadedMesh,
    SolidColour,
    UVTexture,
    add_depth_holes,
    add_depth_noise,
    add_pixel_noise,
    motion_blur,
    render_rgbd,
    texture_photo,
)

__all__ = [
    "TABLE",
    "HAND",
    "KINDS",
    "TablePose",
    "HandPose",
    "SensorEffects",
    "RenderedFrame",
    "VideoConfig",
    "CONTROLLED",
    "CHILD",
    "BlockVideo",
    "rig_camera",
    "block_mesh",
    "table_mesh",
    "hand_mesh",
    "render_state",
    "build_video",
    "save_video",
    "write_block_videos",
    "video_plan",
    "state_sequence",
]

TABLE = -1  #: label of table pixels
HAND = -2  #: label of hand and arm pixels
KINDS = ("controlled", "child")

_TABLE_RAW, _HAND_RAW = 255, 254  # raster labels (non-negative) of table and hands
_SKIN = (0.87, 0.66, 0.54)
_TABLE_TINT = (0.85, 0.68, 0.5)
_LIGHT = DirectionalLight(direction=(0.25, 0.35, 1.0), diffuse=0.35, ambient=0.65)
# Workspace of sub-part centres (mm): clear of the left-most strip (paper sec. 5.2.1 masks it)
# and of the image border.
_WORK_X, _WORK_Y = (-200.0, 280.0), (-110.0, 280.0)


class TablePose(NamedTuple):
    """A planar pose on the table: the sub-part frame's origin at ``(x_mm, y_mm)`` (table frame,
    mm), turned by ``yaw`` radians counter-clockwise about z; its level 0 rests on the table."""

    x_mm: float
    y_mm: float
    yaw: float


class HandPose(NamedTuple):
    """A hand reaching over the table.

    Attributes:
        tip_xy_mm: ``(x, y)`` table position of the fingertips, mm.
        height_mm: height of the palm above the table, mm.
        direction: angle (radians, from table x towards y) of the arm seen from the fingertips,
            i.e. the arm extends from the tip towards ``tip + L (cos, sin)``.
        curl: finger curl towards the table, radians (0 = straight).
    """

    tip_xy_mm: tuple[float, float]
    height_mm: float
    direction: float
    curl: float = 0.4


class SensorEffects(NamedTuple):
    """Sensor effects applied after rendering (all off by default: an ideal frame).

    Attributes:
        pixel_sigma: std. dev. of additive RGB noise, grey levels.
        depth_noise: apply the Kinect v1 axial noise model (``shading.add_depth_noise``).
        hole_fraction: probability that a depth pixel is missing.
        edge_jump_mm: depth step (mm) next to which depth is missing, or None.
        blur_length: motion blur length in pixels (odd; 1 = none) and ``blur_angle`` in degrees.
    """

    pixel_sigma: float = 0.0
    depth_noise: bool = False
    hole_fraction: float = 0.0
    edge_jump_mm: float | None = None
    blur_length: int = 1
    blur_angle: float = 0.0


class RenderedFrame(NamedTuple):
    """One RGB-D frame: ``rgb`` ``(H, W, 3)`` uint8, ``depth_mm`` ``(H, W)`` float32 camera
    depth in mm (NaN where missing), ``labels`` ``(H, W)`` int32 (block id, TABLE or HAND)."""

    rgb: np.ndarray
    depth_mm: np.ndarray
    labels: np.ndarray


# ----------------------------------------------------------------------------- camera and meshes


def rig_camera(height_mm: float = CAMERA_HEIGHT_MM) -> PerspectiveCamera:
    """The overhead camera (metres): published intrinsics, ``height_mm`` above the table
    origin, looking straight down with table +y up in the image (R = diag(1, -1, -1))."""
    eye = (0.0, 0.0, float(height_mm) / 1000.0)
    return look_at_camera(RIG_INTRINSICS.K, eye, (0.0, 0.0, 0.0), up=(0.0, 1.0, 0.0))


@lru_cache(maxsize=32)
def _block_mesh_cached(block: BlockType) -> tuple[np.ndarray, np.ndarray]:
    length, width, height = block.size_mm
    body = trimesh.creation.box(extents=(length, width, height))
    body.apply_translation((0.0, 0.0, height / 2))
    parts = [body]
    for x, y, z in block.stud_positions_mm():
        stud = trimesh.creation.cylinder(STUD_DIAMETER_MM / 2, STUD_HEIGHT_MM, sections=12)
        stud.apply_translation((x, y, z + STUD_HEIGHT_MM / 2))
        parts.append(stud)
    mesh = trimesh.util.concatenate(parts)
    return mesh.vertices.astype(np.float64), mesh.faces.astype(np.int64)


def block_mesh(block: BlockType) -> tuple[np.ndarray, np.ndarray]:
    """Vertices ``(V, 3)`` (block frame, mm) and faces ``(F, 3)`` of a brick with its studs:
    a box ``|x| <= length/2, |y| <= width/2, 0 <= z <= 19.2`` and cylinders of diameter 9.6 mm,
    height 3.4 mm on the stud positions (``jaxpose.assembly.blocks``)."""
    if not isinstance(block, BlockType):
        raise ValueError(f"block: expected a BlockType, got {type(block).__name__}")
    vertices, faces = _block_mesh_cached(block)
    return vertices.copy(), faces.copy()


@lru_cache(maxsize=4)
def _table_texture(photo: str) -> np.ndarray:
    return texture_photo(photo, _TABLE_TINT)


def table_mesh(photo: str = "gravel", size_mm: float = 1400.0, tile_mm: float = 700.0):
    """A square table plane at z = 0 (``size_mm`` wide, centred on the origin) textured with a
    scikit-image photograph repeated every ``tile_mm``: a :class:`ShadedMesh` in metres."""
    h = size_mm / 2
    corners = np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]], np.float64)
    uv = (corners[:, :2] + h) / tile_mm
    uv[:, 1] = -uv[:, 1]
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    material = UVTexture(_table_texture(photo), uv)
    return ShadedMesh(corners / 1000.0, faces, material, labels=_TABLE_RAW, smooth=False)


def _capsule(p0: np.ndarray, p1: np.ndarray, radius: float) -> trimesh.Trimesh:
    """A capsule between the points p0 and p1 (mm)."""
    axis = p1 - p0
    length = float(np.linalg.norm(axis))
    mesh = trimesh.creation.capsule(height=length, radius=radius, count=(8, 8))
    mesh.apply_transform(trimesh.geometry.align_vectors((0, 0, 1), axis / length))
    mesh.apply_translation((p0 + p1) / 2)
    return mesh


def hand_mesh(pose: HandPose, scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """An articulated hand and forearm (capsules, table frame, mm): four two-segment fingers and
    a thumb curled by ``pose.curl``, a palm and a 350 mm forearm reaching out of the view.
    ``scale`` 0.7-1.0 sizes it from a child's to an adult's hand."""
    tip = np.array([*pose.tip_xy_mm, pose.height_mm], np.float64)
    back = np.array([math.cos(pose.direction), math.sin(pose.direction), 0.0])
    side = np.array([-back[1], back[0], 0.0])
    up = np.array([0.0, 0.0, 1.0])
    s = scale
    knuckles = tip + back * 75 * s
    wrist = knuckles + back * 80 * s
    elbow = wrist + back * 350 * s + up * 90 * s
    parts = [_capsule(wrist, elbow, 26 * s)]
    for k in range(4):
        offset = (k - 1.5) * 18 * s
        base = knuckles + side * offset
        parts.append(_capsule(base + back * 25 * s, wrist + side * offset * 0.6, 11 * s))
        bend = -back * math.cos(pose.curl) - up * math.sin(pose.curl)
        middle = base - back * 38 * s
        parts.append(_capsule(base, middle, 8 * s))
        parts.append(_capsule(middle, middle + bend * 32 * s, 7 * s))
    thumb = wrist + side * 32 * s - back * 10 * s
    parts.append(_capsule(thumb, thumb - back * 45 * s + side * 20 * s - up * 8 * s, 9 * s))
    mesh = trimesh.util.concatenate(parts)
    return mesh.vertices, mesh.faces


# ----------------------------------------------------------------------------- rendering


def _planar(pose: TablePose) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(pose.yaw), math.sin(pose.yaw)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), np.array([pose.x_mm, pose.y_mm, 0])


def _placed_blocks(state: AssemblyState, placements: list[TablePose]):
    """``(block id, vertices (V, 3) table frame mm, faces)`` of every block of the state."""
    out = []
    for part, pose in zip(layout(state), placements, strict=True):
        rot, shift = _planar(pose)
        for block, place in part.items():
            vertices, faces = _block_mesh_cached(state.library[block])
            turn = place.quarter_turns * math.pi / 2
            local = TablePose(place.x_mm, place.y_mm, turn)
            r, t = _planar(local)
            v = vertices @ r.T + t + (0.0, 0.0, place.z_mm)
            out.append((block, v @ rot.T + shift, faces))
    return out


def _check_placements(state: Any, placements: Any) -> list[TablePose]:
    if not isinstance(state, AssemblyState):
        raise ValueError(f"state: expected an AssemblyState, got {type(state).__name__}")
    if isinstance(placements, str | bytes) or not hasattr(placements, "__len__"):
        raise ValueError("placements: expected a sequence of TablePose")
    n_parts = len(components(state))
    if len(placements) != n_parts:
        raise ValueError(
            f"placements: expected one TablePose per sub-part ({n_parts}), got {len(placements)}"
        )
    out = []
    for i, pose in enumerate(placements):
        values = tuple(pose) if isinstance(pose, tuple | list) else ()
        if len(values) != 3 or not all(
            isinstance(v, int | float | np.number) and math.isfinite(v) for v in values
        ):
            raise ValueError(f"placements[{i}]: expected (x_mm, y_mm, yaw) finite, got {pose!r}")
        out.append(TablePose(*(float(v) for v in values)))
    return out


def _check_effects(effects: Any, rng: Any) -> tuple[SensorEffects, np.random.Generator | None]:
    effects = SensorEffects() if effects is None else effects
    if not isinstance(effects, SensorEffects):
        raise ValueError(f"effects: expected SensorEffects, got {type(effects).__name__}")
    random = (
        effects.pixel_sigma > 0
        or effects.depth_noise
        or effects.hole_fraction > 0
        or effects.edge_jump_mm is not None
    )
    if random and rng is None:
        raise ValueError("rng: a numpy Generator (or seed) is needed for random sensor effects")
    return effects, (check_rng("rng", rng) if rng is not None else None)


def render_state(
    state: AssemblyState,
    placements: Any,
    camera: PerspectiveCamera | None = None,
    *,
    hands: Any = (),
    table: str = "gravel",
    light: DirectionalLight | None = None,
    effects: SensorEffects | None = None,
    rng: Any = None,
    image_size: tuple[int, int] | None = None,
) -> RenderedFrame:
    """Render an assembly state on the table: RGB, depth (mm) and block labels.

    Args:
        state: the assembly; sub-part ``i`` of :func:`~jaxpose.assembly.state.components` is
            placed at ``placements[i]``.
        placements: one :class:`TablePose` (x mm, y mm, yaw rad) per sub-part.
        camera: a camera in metres (default :func:`rig_camera`).
        hands: :class:`HandPose` (or ``(HandPose, scale)``) hands to draw (label HAND).
        table: the scikit-image photograph on the table.
        light: the light (default: a soft light from above).
        effects: :class:`SensorEffects` (default none: depth exact, no noise).
        rng: ``numpy.random.Generator`` or seed, needed for random effects.
        image_size: ``(H, W)`` (default the rig's ``(240, 320)``).

    Returns:
        :class:`RenderedFrame`; depth is the camera-frame z in mm (the table at 606 mm, a
        brick's top face at 586.8 mm, its studs at 583.4 mm).

    Raises:
        ValueError: naming the argument, e.g. a placement count that differs from the number of
            sub-parts or random effects without ``rng``.
    """
    placements = _check_placements(state, placements)
    effects, rng = _check_effects(effects, rng)
    camera = rig_camera() if camera is None else camera
    size = image_size or (RIG_INTRINSICS.height, RIG_INTRINSICS.width)
    meshes = [table_mesh(table)]
    for block, vertices, faces in _placed_blocks(state, placements):
        material = SolidColour(state.library[block].colour)
        meshes.append(ShadedMesh(vertices / 1000.0, faces, material, labels=block, smooth=False))
    for hand in hands:
        pose, scale = hand if isinstance(hand, tuple) and len(hand) == 2 else (hand, 1.0)
        if not isinstance(pose, HandPose):
            raise ValueError(f"hands: expected HandPose entries, got {type(pose).__name__}")
        vertices, faces = hand_mesh(pose, scale)
        material = SolidColour(_SKIN)
        meshes.append(ShadedMesh(vertices / 1000.0, faces, material, labels=_HAND_RAW))
    out = render_rgbd(meshes, camera, size, light=_LIGHT if light is None else light)
    labels = out["labels"].copy()
    labels[(labels == _TABLE_RAW) | (labels < 0)] = TABLE
    labels[labels == _HAND_RAW] = HAND
    rgb, depth = out["rgb"], np.where(np.isfinite(out["depth"]), out["depth"], np.nan)
    if effects.blur_length > 1:
        rgb = motion_blur(rgb, effects.blur_length, effects.blur_angle)
    if effects.pixel_sigma > 0:
        rgb = add_pixel_noise(rgb, effects.pixel_sigma, rng)
    if effects.depth_noise:
        depth = add_depth_noise(depth, rng)
    if effects.hole_fraction > 0 or effects.edge_jump_mm is not None:
        jump = None if effects.edge_jump_mm is None else effects.edge_jump_mm / 1000.0
        depth = add_depth_holes(depth, rng, effects.hole_fraction, edge_jump=jump)
    return RenderedFrame(rgb, (depth * 1000.0).astype(np.float32), labels.astype(np.int32))


# ----------------------------------------------------------------------------- video scripts

Step = tuple[str, int, int, EdgeLabel | None]  # ("connect", a, b, label) / ("disconnect", a, b)


@dataclass(frozen=True)
class VideoConfig:
    """How a video is acted and filmed (:data:`CONTROLLED` and :data:`CHILD` are the presets).

    Attributes:
        hold_frames: ``(lo, hi)`` frames each state is held (inclusive, 30 Hz).
        reach_frames: frames a hand takes to reach in before an action (and to leave after).
        drift_mm, drift_yaw: largest smooth drift of a sub-part over one state (mm, radians).
        p_wrong: probability that a block is first put in a wrong place (a valid but different
            connection), then removed; ``p_keep_wrong``: the wrong placement is kept instead.
        p_remove: a correct placement is taken off again and redone.
        p_swap: the model is mis-copied with two same-shaped bricks swapped (colours differ).
        p_partial: the building stops before the model is finished.
        p_teardown: the model is taken apart again at the end (back towards the empty state).
        p_pass: per state, a hand passes over the blocks (occlusion away from actions).
        p_blur: motion blur on the frames of a hand movement.
        lighting: relative amplitude of slow changes of the light intensity.
        hand_scale: ``(lo, hi)`` hand size (1 = adult, 0.75 = child).
        effects: the sensor effects of every frame (blur is set per frame from ``p_blur``).
    """

    hold_frames: tuple[int, int] = (14, 20)
    reach_frames: int = 5
    drift_mm: float = 10.0
    drift_yaw: float = 0.1
    p_wrong: float = 0.0
    p_keep_wrong: float = 0.0
    p_remove: float = 0.0
    p_swap: float = 0.0
    p_partial: float = 0.0
    p_teardown: float = 0.0
    p_pass: float = 0.0
    p_blur: float = 0.0
    lighting: float = 0.0
    hand_scale: tuple[float, float] = (0.95, 1.05)
    effects: SensorEffects = SensorEffects(pixel_sigma=2.0, depth_noise=True)

    def __post_init__(self) -> None:
        lo, hi = (
            check_int(f"hold_frames[{i}]", v, minimum=1) for i, v in enumerate(self.hold_frames)
        )
        reach = check_int("reach_frames", self.reach_frames, minimum=1)
        if hi < lo or lo < 2 * reach + 2:
            raise ValueError(
                f"hold_frames: expected lo <= hi and lo >= 2 * reach_frames + 2 = {2 * reach + 2} "
                f"(hand-free frames in every state), got {self.hold_frames}"
            )
        for name in (
            "p_wrong",
            "p_keep_wrong",
            "p_remove",
            "p_swap",
            "p_partial",
            "p_teardown",
            "p_pass",
            "p_blur",
        ):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {value}")


#: Controlled videos (paper 003 sec. 5.1.1): the build order, hands only around actions.
CONTROLLED = VideoConfig()
#: Child's-play videos (sec. 5.1.2): mistakes, removals, frequent occlusion, harsher sensing.
CHILD = VideoConfig(
    hold_frames=(14, 26),
    reach_frames=6,
    drift_mm=30.0,
    drift_yaw=0.4,
    p_wrong=0.3,
    p_keep_wrong=0.3,
    p_remove=0.15,
    p_swap=0.3,
    p_partial=0.3,
    p_teardown=0.25,
    p_pass=0.6,
    p_blur=0.5,
    lighting=0.25,
    hand_scale=(0.7, 0.85),
    effects=SensorEffects(pixel_sigma=3.0, depth_noise=True, hole_fraction=0.01, edge_jump_mm=15),
)


def _apply(state: AssemblyState, step: Step) -> AssemblyState:
    kind, a, b, label = step
    return connect(state, a, b, label) if kind == "connect" else disconnect(state, a, b)


def _bottom_up_order(goal: AssemblyState, rng: np.random.Generator) -> list[int]:
    """The blocks of ``goal`` level by level from the bottom, in random order within a level."""
    z = {b: p.z_mm for part in layout(goal) for b, p in part.items()}
    blocks = list(goal.blocks)
    keys = rng.permutation(len(blocks))
    return [b for _, _, b in sorted(zip([z[b] for b in blocks], keys, blocks, strict=True))]


def _swap_colours(goal: AssemblyState, rng: np.random.Generator) -> AssemblyState:
    """``goal`` with one block swapped for another brick of the same shape (mis-copied)."""
    library = goal.library
    used = list(goal.blocks)
    a = used[rng.integers(len(used))]
    same = [b for b in range(len(library)) if library[b].studs == library[a].studs and b != a]
    b = same[rng.integers(len(same))]
    swap = {a: b, b: a}
    parts = [{swap.get(k, k): p for k, p in part.items()} for part in layout(goal)]
    return AssemblyState.from_layout(parts, library)


def _wrong_step(state: AssemblyState, a: int, b: int, right: EdgeLabel, rng) -> Step | None:
    """A connection of b to a other than ``right`` that a single disconnect(a, b) undoes."""
    library = state.library
    if right.level > 0:
        labels = list(engaging_labels(library[a], library[b]))
    else:
        labels = [lab.inverse() for lab in engaging_labels(library[b], library[a])]
    for k in rng.permutation(len(labels))[:20]:
        label = labels[k]
        if label == right:
            continue
        try:
            disconnect(connect(state, a, b, label), a, b)
        except ValueError:
            continue
        return ("connect", a, b, label)
    return None


def _build_script(target: TargetModel, config: VideoConfig, rng) -> list[Step]:
    """The actions of one video: the target's build order with the config's mistakes."""
    goal = _swap_colours(target.state, rng) if rng.random() < config.p_swap else target.state
    plan = build_actions(goal, _bottom_up_order(goal, rng))
    if len(plan) > 1 and rng.random() < config.p_partial:
        plan = plan[: rng.integers(1, len(plan))]
    state, steps = AssemblyState(goal.library), []

    def do(step: Step) -> None:
        nonlocal state
        state = _apply(state, step)
        steps.append(step)

    for a, b, _ in plan:
        try:
            label = placement_label(state, goal, a, b)
        except ValueError:  # a kept mistake changed the sub-part: this step cannot be copied
            continue
        if rng.random() < config.p_wrong:
            wrong = _wrong_step(state, a, b, label, rng)
            if wrong is not None:
                do(wrong)
                if rng.random() < config.p_keep_wrong:
                    continue
                do(("disconnect", a, b, None))
        try:
            do(("connect", a, b, label))
        except ValueError:
            continue
        if rng.random() < config.p_remove:
            try:
                do(("disconnect", a, b, None))
            except ValueError:
                continue
            do(("connect", a, b, label))
    if rng.random() < config.p_teardown:
        while not state.is_empty():
            for k in rng.permutation(len(state.edges)):
                a, b, _ = state.edges[k]
                try:
                    do(("disconnect", a, b, None))
                    break
                except ValueError:
                    continue
            else:
                break  # no single pull separates the rest (a closed loop of joints)
    return steps


def _script(target: TargetModel, config: VideoConfig, rng) -> tuple[list[Step], list]:
    """``(steps, states)``: the actions of one video and the states from the empty one on."""
    steps = _build_script(target, config, rng)
    states = [AssemblyState(target.state.library)]
    for step in steps:
        states.append(_apply(states[-1], step))
    return steps, states


def _preset(kind: str, config: VideoConfig | None) -> VideoConfig:
    check_choice("kind", kind, KINDS)
    config = (CONTROLLED if kind == "controlled" else CHILD) if config is None else config
    if not isinstance(config, VideoConfig):
        raise ValueError(f"config: expected a VideoConfig, got {type(config).__name__}")
    return config


def state_sequence(
    target: Any, kind: str = "controlled", seed: int = 0, *, config: VideoConfig | None = None
) -> tuple[AssemblyState, ...]:
    """The ground-truth state sequence of ``build_video(target, kind, seed, config=config)``,
    without rendering a frame (fast: the script of actions only).

    For videos whose state sequence is annotated but whose frames are not used, as the 145
    child's-play sequences that train paper 003's transitions next to 72 videos with keyframes
    (sec. 6.1.2).
    """
    target = _check_target(target)
    config = _preset(kind, config)
    seed = check_int("seed", seed, minimum=0)
    return tuple(_script(target, config, np.random.default_rng(seed))[1])


def video_plan(index: int, seed: int = 0) -> tuple[TargetModel, int]:
    """``(target, video seed)`` of video ``index`` of :func:`write_block_videos` with ``seed``:
    ``TARGET_MODELS[index % 6]`` and a seed drawn from ``(seed, index)``."""
    index = check_int("index", index, minimum=0)
    seed = check_int("seed", seed, minimum=0)
    video_seed = int(np.random.SeedSequence([seed, index]).generate_state(1)[0])
    return TARGET_MODELS[index % len(TARGET_MODELS)], video_seed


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


def _check_target(target: Any) -> TargetModel:
    if isinstance(target, TargetModel):
        return target
    names = [t.name for t in TARGET_MODELS]
    if isinstance(target, str):
        return TARGET_MODELS[names.index(check_choice("target", target, names))]
    index = check_int("target", target, minimum=0)
    if index >= len(TARGET_MODELS):
        raise ValueError(f"target: expected an index < {len(TARGET_MODELS)}, got {index}")
    return TARGET_MODELS[index]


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
