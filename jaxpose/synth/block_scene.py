"""One frame of paper 003's test world: blocks, table and hands seen by the overhead camera.

The camera is the capture rig of paper 003 sec. 5.1 (:mod:`jaxpose.assembly.rig`; the frames are
ideal pinhole images, the published radial distortion is recorded but not applied). The table
frame has its origin on the table under the camera, ``z`` up, ``x`` to the right of the image
and ``y`` towards its top; everything here is in mm, and meshes are handed to
:func:`jaxpose.synth.shading.render_rgbd` in metres. Each sub-part of an
:class:`~jaxpose.assembly.state.AssemblyState` is placed on the table by a planar
:class:`TablePose` of its canonical frame (:func:`~jaxpose.assembly.state.layout`); its lowest
level rests on the table.

**Rendering** (:func:`render_state`): trimesh boxes with cylinder studs in the library colours
(flat shaded), a table plane textured with a scikit-image photograph, skin-coloured articulated
hands (capsules) hovering above the assembly, one directional light, then the sensor effects of
:class:`SensorEffects` (pixel noise, Kinect-like depth noise, depth holes, motion blur). Labels:
block id ``>= 0``, :data:`TABLE` (-1), :data:`HAND` (-2).

Public API: ``TABLE``, ``HAND``, ``TablePose``, ``HandPose``, ``SensorEffects``,
``RenderedFrame``, ``rig_camera``, ``block_mesh``, ``table_mesh``, ``hand_mesh``,
``render_state``.
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np
import trimesh

from jaxpose._checks import check_rng
from jaxpose.assembly.blocks import (
    STUD_DIAMETER_MM,
    STUD_HEIGHT_MM,
    BlockType,
)
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, RIG_INTRINSICS
from jaxpose.assembly.state import AssemblyState, components, layout
from jaxpose.core.cameras import PerspectiveCamera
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
    "TablePose",
    "HandPose",
    "SensorEffects",
    "RenderedFrame",
    "rig_camera",
    "block_mesh",
    "table_mesh",
    "hand_mesh",
    "render_state",
]

TABLE = -1  #: label of table pixels
HAND = -2  #: label of hand and arm pixels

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
