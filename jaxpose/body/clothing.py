"""Clothing layers and a backpack for procedural bodies, skinned with the body's skeleton.

A garment is an *inflated layer*: the body's own faces restricted to a set of parts, each vertex
pushed out along its rest-pose vertex normal by a thickness that may grow along the limbs
(loose sleeves and trousers flare towards the cuffs). Layer vertex ``i`` stays attached to body
vertex ``vertex_index[i]`` and carries its skinning weights, so a layer poses with the body and
keeps correspondence across bodies. The backpack follows paper 002 section 7.1: a trapezoidal
box rigidly attached to the torso, here a closed rounded superellipsoid whose depth tapers with
height (``taper``), placed behind the back and skinned to the torso alone.

Units: metres; rest pose conventions of :mod:`jaxpose.body.mesher`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import equinox as eqx
import numpy as np
import trimesh
from jaxtyping import Array, Float

from jaxpose._checks import check_array, check_int, check_nonnegative, check_positive
from jaxpose.body import mesher, parts15, skinning
from jaxpose.body.joints import JOINT_INDEX
from jaxpose.body.mesher import BodyMesh
from jaxpose.body.parts15 import PART_INDEX, PARTS15

__all__ = [
    "Layer",
    "DressedBody",
    "inflate",
    "shirt",
    "trousers",
    "backpack",
    "dress",
    "pose_dressed",
]


class Layer(eqx.Module):
    """One closed-or-open surface worn by a body (rest pose, metres).

    Attributes:
        vertices: ``(N, 3)`` float32 rest positions.
        faces: ``(F, 3)`` int32 triangles, wound outward.
        skin_weights: ``(N, 15)`` float32 LBS weights over ``PARTS15``.
        vertex_index: ``(N,)`` int32 body vertex each layer vertex hangs on (-1 for the
            backpack, which is not a body offset).
        thickness: ``(N,)`` float32 offset from the skin along the normal (0 for the backpack).
        material: integer material / colour id used by the renderer (static).
        name: "shirt", "trousers", "backpack", ... (static).
    """

    vertices: Float[Array, "N 3"]
    faces: Any
    skin_weights: Float[Array, "N 15"]
    vertex_index: Any
    thickness: Any
    material: int = eqx.field(static=True)
    name: str = eqx.field(static=True)


class DressedBody(eqx.Module):
    """A body and the layers it wears, innermost first."""

    body: BodyMesh
    layers: tuple[Layer, ...]


def _check_profile(profile: Mapping[str, Any]) -> dict[int, tuple[float, float]]:
    if not isinstance(profile, Mapping) or not profile:
        raise ValueError("thickness: expected a non-empty mapping part name -> (t0, t1) metres")
    out = {}
    for part, value in profile.items():
        if part not in PART_INDEX:
            raise ValueError(f"thickness: unknown part {part!r}; expected names from PARTS15")
        t = np.broadcast_to(np.asarray(value, np.float64), (2,))
        if not np.all(np.isfinite(t)) or np.any(t <= 0) or np.any(t > 0.2):
            raise ValueError(f"thickness[{part!r}]: expected values in (0, 0.2] m, got {value}")
        out[PART_INDEX[part]] = (float(t[0]), float(t[1]))
    return out


def inflate(body: BodyMesh, thickness: Mapping[str, Any], *, material: int = 0,
            name: str = "layer") -> Layer:  # fmt: skip
    """An inflated layer over the parts named in ``thickness``.

    Args:
        body: the body to dress.
        thickness: part name -> thickness (m) at the part's proximal and distal joint,
            ``(t0, t1)`` or one number; interpolated linearly in ``u`` along the bone (clamped).
            Each vertex's thickness blends its parts' profiles with its skinning weights, so
            it is continuous across joints.
        material: material / colour id of the layer.
        name: layer name.

    Returns:
        A :class:`Layer` made of the body faces whose three vertices lie on the named parts.
    """
    prof = _check_profile(thickness)
    material = check_int("material", material, minimum=0)
    region = np.isin(np.asarray(body.part_labels), list(prof))
    faces = np.asarray(body.faces)
    keep = faces[np.all(region[faces], axis=1)]
    if keep.shape[0] == 0:
        raise ValueError("thickness: the named parts select no faces")
    used = np.unique(keep)
    mesh = mesher.to_trimesh(body)
    normals = np.asarray(mesh.vertex_normals)[used]
    x = np.asarray(body.vertices, np.float64)[used]
    w = np.asarray(body.skin_weights, np.float64)[used]
    coords = parts15.bone_coordinates(x, body.joints)
    labels = np.asarray(body.part_labels)[used]
    t = np.zeros(used.size)
    own = np.zeros(used.size)
    total = np.zeros(used.size)
    for k, (t0, t1) in prof.items():
        tk = t0 + np.clip(coords[:, k, 0], 0.0, 1.0) * (t1 - t0)
        t += w[:, k] * tk
        total += w[:, k]
        own = np.where(labels == k, tk, own)
    # Weight carried by parts outside the region takes the vertex's own part profile.
    t = t + (1.0 - total) * own
    remap = np.full(faces.max() + 1, -1, np.int64)
    remap[used] = np.arange(used.size)
    return Layer(
        vertices=(x + t[:, None] * normals).astype(np.float32),
        faces=remap[keep].astype(np.int32),
        skin_weights=w.astype(np.float32),
        vertex_index=used.astype(np.int32),
        thickness=t.astype(np.float32),
        material=material,
        name=name,
    )


def shirt(body: BodyMesh, *, loose_sleeves: bool = False, material: int = 1) -> Layer:
    """A shirt over torso, pelvis and arms: 12 mm on the trunk (outside the trousers' 6 mm),
    sleeves 8 mm, flaring to 40 mm at the wrist when ``loose_sleeves``."""
    cuff = 0.04 if loose_sleeves else 0.008
    prof: dict[str, Any] = {"torso": 0.012, "pelvis": 0.012}
    for s in ("l_", "r_"):
        prof[s + "upper_arm"] = (0.01, 0.008 + 0.4 * (cuff - 0.008))
        prof[s + "forearm"] = (0.008 + 0.4 * (cuff - 0.008), cuff)
    return inflate(body, prof, material=material, name="shirt")


def trousers(body: BodyMesh, *, loose: bool = False, material: int = 2) -> Layer:
    """Trousers over pelvis, thighs and shins: 6 mm, flaring to 45 mm at the ankle when
    ``loose``."""
    cuff = 0.045 if loose else 0.006
    prof: dict[str, Any] = {"pelvis": 0.006}
    for s in ("l_", "r_"):
        prof[s + "thigh"] = (0.006, 0.006 + 0.5 * (cuff - 0.006))
        prof[s + "shin"] = (0.006 + 0.5 * (cuff - 0.006), cuff)
    return inflate(body, prof, material=material, name="trousers")


def _rounded_box(size: np.ndarray, taper: float, subdivisions: int) -> trimesh.Trimesh:
    """A closed superellipsoid (exponent 6) with half-extents ``size/2`` whose depth (z) shrinks
    linearly with height by the fraction ``taper`` at the top (a trapezoid seen from the side)."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    u = np.asarray(sphere.vertices)
    radial = np.sum(np.abs(u) ** 6, axis=1) ** (1 / 6)
    v = u / radial[:, None] * (size / 2)
    v[:, 2] *= 1.0 - taper * (0.5 + v[:, 1] / size[1])
    return trimesh.Trimesh(v, sphere.faces, process=False)


def backpack(
    body: BodyMesh,
    size: Any = (0.32, 0.42, 0.16),
    *,
    taper: float = 0.3,
    gap: float = 0.01,
    material: int = 3,
) -> Layer:
    """A backpack behind the torso, rigidly skinned to it (paper 002 section 7.1).

    Args:
        body: the wearer.
        size: (width, height, depth) in metres (bottom depth; the top is ``1 - taper`` as deep).
        taper: fraction by which the depth shrinks from bottom to top, in [0, 0.9].
        gap: clearance (m) between the back surface and the pack at the pack's height.
        material: material id.

    Returns:
        A closed, watertight :class:`Layer` centred on the torso's back: its top at the
        shoulder joints' height, its front face ``gap`` behind the body's rearmost vertex at
        those heights.
    """
    size = np.asarray(check_array("size", size, (3,), positive=True), np.float64)
    taper = float(check_nonnegative("taper", taper))
    if taper > 0.9:
        raise ValueError(f"taper: expected a number in [0, 0.9], got {taper}")
    gap = float(check_positive("gap", gap))
    material = check_int("material", material, minimum=0)
    mesh = _rounded_box(size, taper, subdivisions=4)
    joints = np.asarray(body.joints, np.float64)
    top = joints[JOINT_INDEX["l_shoulder"], 1]
    v = np.asarray(body.vertices, np.float64)
    band = (v[:, 1] > top - size[1]) & (v[:, 1] < top) & (np.abs(v[:, 0]) < size[0] / 2)
    back = v[band, 2].min()
    pack = np.asarray(mesh.vertices)
    front = pack[:, 2].max()
    centre = np.array([0.0, top - size[1] / 2, back - gap - front])
    weights = np.zeros((pack.shape[0], len(PARTS15)), np.float32)
    weights[:, PART_INDEX["torso"]] = 1.0
    return Layer(
        vertices=(pack + centre).astype(np.float32),
        faces=np.asarray(mesh.faces, np.int32),
        skin_weights=weights,
        vertex_index=np.full(pack.shape[0], -1, np.int32),
        thickness=np.zeros(pack.shape[0], np.float32),
        material=material,
        name="backpack",
    )


def dress(body: BodyMesh, *layers: Layer) -> DressedBody:
    """Bundle a body with its layers (innermost first)."""
    for i, layer in enumerate(layers):
        if not isinstance(layer, Layer):
            raise ValueError(f"layers[{i}]: expected a Layer, got {type(layer).__name__}")
    return DressedBody(body=body, layers=tuple(layers))


def pose_dressed(dressed: DressedBody, joints_target: Any) -> tuple[Array, list[Array], Array]:
    """Pose a dressed body like ``joints_target`` ``(..., 21, 3)``.

    The part rotations are retargeted once (:func:`jaxpose.body.skinning.retarget_rotations`) and
    every surface is skinned with them, so body and layers move consistently.

    Returns:
        Posed body vertices ``(..., V, 3)``, one ``(..., N_i, 3)`` array per layer, and posed
        joints ``(..., 21, 3)``.
    """
    body = dressed.body
    rot, root = skinning.retarget_rotations(body, joints_target)
    verts, joints = skinning.pose_body_rotations(body, rot, root)
    layers = [
        skinning.blend_skin(body, layer.vertices, layer.skin_weights, rot, root)[0]
        for layer in dressed.layers
    ]
    return verts, layers, joints
