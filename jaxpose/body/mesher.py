"""Procedural, watertight human body meshes in vertex correspondence.

This is the body of the test world and the "registered scan" population for paper 002's shape
models (Kanaujia et al., section 3: a template mesh with 15 pre-segmented parts in one-to-one
correspondence with every scan, 73 landmarks). Parts and bones: :mod:`jaxpose.body.parts15`;
landmarks: :mod:`jaxpose.body.landmarks`; posing: :mod:`jaxpose.body.skinning`.

Construction (one topology for every body)
------------------------------------------
1. A *template* is built once per process (cached, deterministic) from the unisex mean
   parameters of :mod:`jaxpose.body.anthropometry`: a smooth union (polynomial smooth-min,
   radius ``SMOOTH_UNION`` m) of part primitives (ellipsoids for head, chest, waist, hips, hands
   and feet; tapered capsules for neck, shoulders and limb segments) is sampled as a signed
   distance field on a ``GRID_STEP`` m grid and meshed with ``skimage.measure.marching_cubes``
   (watertight by construction, faces wound outward).
2. Every template vertex gets a part label (the part whose primitives are nearest), skinning
   weights over at most two parts (its own and the neighbour across its nearest joint: a C1
   ramp across the joint plane, fading with the distance from the child bone) and, implicitly,
   an anchor on every bone: position ``u`` along the bone (0 at the proximal joint, 1 at the
   distal one) and its offset in the bone frame.
3. A body for a parameter vector is the template deformed anchor by anchor: for each part the
   bone is moved to the body's own skeleton, the along-bone coordinate scaled by the bone-length
   ratio and the across-bone offset by the part's girth ratio (piecewise linear in ``u``
   between girth sites, calibrated against the template's own slice perimeters), and the part
   maps are blended with the skinning weights. The result is shifted so that the soles touch
   ``y = 0``. Faces are shared, so every body is watertight and in vertex correspondence.

Conventions: metres, rest pose (A-pose: arms straight, ``ARM_ABDUCTION`` from vertical, palms
facing the thighs; legs straight, splayed ``LEG_SPLAY``), Y up, facing +Z, the subject's left
on +X. Joints follow :data:`jaxpose.body.joints.SEMANTIC_JOINTS`.
"""

from __future__ import annotations

import functools
from typing import Any, NamedTuple

import equinox as eqx
import numpy as np
import trimesh
from jaxtyping import Array, Float
from skimage.measure import marching_cubes

from jaxpose._checks import check_choice
from jaxpose.body import anthropometry as anth
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS
from jaxpose.body.landmarks import LANDMARK_NAMES, locate_landmarks
from jaxpose.body.parts15 import (
    ARM_ABDUCTION,
    DISTAL,
    LEG_SPLAY,
    PART_INDEX,
    PART_PARENT,
    PARTS15,
    PROXIMAL,
    anchor_coordinates,
    bone_frames,
)
from jaxpose.core.vectors import unit_vectors

__all__ = [
    "GIRTH_SITES",
    "GRID_STEP",
    "SMOOTH_UNION",
    "BodyMesh",
    "build_body",
    "template_body",
    "to_trimesh",
    "measure_girths",
]

GRID_STEP = 0.0115
SMOOTH_UNION = 0.03

# Fractions of the trunk length T (hip joint to neck base) above the hip joint.
_SPINE_AT, _WAIST_AT, _CHEST_AT, _SHOULDER_AT, _HIP_SITE_AT = 0.45, 0.25, 0.60, 0.85, 0.035
_HEAD_SEMI = 0.42  # vertical head semi-axis / head_neck_height
_HAND_JOINT_AT = 0.55  # finger base along the hand length
_CHEST_ASPECT, _WAIST_ASPECT, _HEAD_DEPTH = 0.8, 0.75, 0.345

GIRTH_SITES: dict[str, tuple[str, float]] = {
    "neck_circumference": ("head", 0.1),
    "head_circumference": ("head", 1.0 - _HEAD_SEMI),
    "chest_circumference": ("torso", (_CHEST_AT - _SPINE_AT) / (1 - _SPINE_AT)),
    "waist_circumference": ("pelvis", _WAIST_AT / _SPINE_AT),
    "hip_circumference": ("pelvis", _HIP_SITE_AT / _SPINE_AT),
    "upper_arm_circumference": ("l_upper_arm", 0.4),
    "forearm_circumference": ("l_forearm", 0.25),
    "wrist_circumference": ("l_forearm", 0.9),
    "thigh_circumference": ("l_thigh", 0.35),
    "calf_circumference": ("l_shin", 0.3),
    "ankle_circumference": ("l_shin", 0.85),
}
"""Where each girth is measured: (part, u along its bone); slices are normal to the bone.
Limb girths are taken on the left side (the body is symmetric)."""

# Skin blending across the proximal joint of each child part: (ramp half-width, radial reach) m;
# the torso blends with the pelvis across its whole cross-section.
_BLEND = {"torso": (0.07, 10.0), "head": (0.03, 0.075), "upper_arm": (0.045, 0.065),
          "forearm": (0.035, 0.05), "hand": (0.025, 0.04), "thigh": (0.06, 0.11),
          "shin": (0.045, 0.07), "foot": (0.03, 0.05)}  # fmt: skip


def _ellipse_perimeter(a: Any, b: Any) -> Any:
    """Ramanujan's second approximation of the perimeter of an ellipse with semi-axes a, b."""
    h = ((a - b) / (a + b)) ** 2
    return np.pi * (a + b) * (1 + 3 * h / (10 + np.sqrt(4 - 3 * h)))


def _semi_axes(perimeter: float, aspect: float) -> tuple[float, float]:
    """Semi-axes (a, aspect * a) of the ellipse with the given perimeter."""
    a = perimeter / _ellipse_perimeter(1.0, aspect)
    return a, aspect * a


def _skeleton(p: np.ndarray) -> np.ndarray:
    """Rest-pose semantic joints ``(21, 3)`` (metres, floor at y = 0) of a parameter vector."""
    g = {n: float(p[i]) for n, i in anth.PARAMETER_INDEX.items()}
    lengths = {k: float(v) for k, v in anth.derived_lengths(p).items()}
    hip_y, neck_y, trunk = lengths["hip_height"], lengths["neck_height"], lengths["trunk_length"]
    stature = g["stature"]
    j = np.zeros((len(SEMANTIC_JOINTS), 3))
    j[JOINT_INDEX["pelvis"]] = (0, hip_y, 0)
    j[JOINT_INDEX["spine"]] = (0, hip_y + _SPINE_AT * trunk, 0)
    j[JOINT_INDEX["neck"]] = (0, neck_y, 0)
    j[JOINT_INDEX["head"]] = (0, stature - 1.35 * _HEAD_SEMI * g["head_neck_height"], 0)
    j[JOINT_INDEX["head_top"]] = (0, stature, 0)
    sa, ca = np.sin(ARM_ABDUCTION), np.cos(ARM_ABDUCTION)
    sl, cl = np.sin(LEG_SPLAY), np.cos(LEG_SPLAY)
    thigh = lengths["leg_length"] / cl - g["shank_length"]
    for side, sx in (("l_", 1.0), ("r_", -1.0)):
        arm = np.array([sx * sa, -ca, 0.0])
        sh = np.array([sx * (g["biacromial_breadth"] / 2 - 0.03), hip_y + _SHOULDER_AT * trunk, 0])
        j[JOINT_INDEX[side + "shoulder"]] = sh
        j[JOINT_INDEX[side + "elbow"]] = sh + g["upper_arm_length"] * arm
        wrist = sh + (g["upper_arm_length"] + g["forearm_length"]) * arm
        j[JOINT_INDEX[side + "wrist"]] = wrist
        j[JOINT_INDEX[side + "hand"]] = wrist + _HAND_JOINT_AT * g["hand_length"] * arm
        leg = np.array([sx * sl, -cl, 0.0])
        hip = np.array([sx * 0.27 * g["hip_breadth"], hip_y, 0])
        j[JOINT_INDEX[side + "hip"]] = hip
        j[JOINT_INDEX[side + "knee"]] = hip + thigh * leg
        ankle = hip + (thigh + g["shank_length"]) * leg
        j[JOINT_INDEX[side + "ankle"]] = ankle
        j[JOINT_INDEX[side + "toe"]] = ankle + (0, 0.025 - ankle[1], 0.51 * g["foot_length"])
    return j


class _Primitive(NamedTuple):
    part: int
    kind: str  # "ellipsoid" (centre, axes 3x3 columns, semi-axes) or "cone" (a, b, ra, rb)
    args: tuple


def _primitives(p: np.ndarray, j: np.ndarray) -> list[_Primitive]:
    """Part primitives of the template body (metres, rest pose)."""
    g = {n: float(p[i]) for n, i in anth.PARAMETER_INDEX.items()}
    r = {n: g[n] / (2 * np.pi) for n in g if n.endswith("circumference")}
    trunk = float(anth.derived_lengths(p)["trunk_length"])
    hip_y = j[JOINT_INDEX["pelvis"], 1]
    eye = np.eye(3)
    out = []

    def add(part: str, kind: str, *args: Any) -> None:
        out.append(_Primitive(PART_INDEX[part], kind, args))

    c = _HEAD_SEMI * g["head_neck_height"]
    b_head = _HEAD_DEPTH * g["head_circumference"] / 2
    lo, hi = 0.3 * b_head, 2.0 * b_head  # head half-breadth from the circumference (bisection)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (
            (mid, hi) if _ellipse_perimeter(mid, b_head) < g["head_circumference"] else (lo, mid)
        )
    add("head", "ellipsoid", (0, g["stature"] - c, 0.01), eye, (lo, c, b_head))
    add("head", "cone", j[JOINT_INDEX["neck"]], j[JOINT_INDEX["head"]], r["neck_circumference"],
        0.95 * r["neck_circumference"])  # fmt: skip
    a_c, b_c = _semi_axes(g["chest_circumference"], _CHEST_ASPECT)
    add("torso", "ellipsoid", (0, hip_y + _CHEST_AT * trunk, 0), eye, (a_c, 0.28 * trunk, b_c))
    r_delt = 1.1 * r["upper_arm_circumference"]
    up = np.array([0, 0.02, 0])
    add("torso", "cone", j[JOINT_INDEX["l_shoulder"]] + up, j[JOINT_INDEX["r_shoulder"]] + up,
        r_delt, r_delt)  # fmt: skip
    a_w, b_w = _semi_axes(g["waist_circumference"], _WAIST_ASPECT)
    add("pelvis", "ellipsoid", (0, hip_y + _WAIST_AT * trunk, 0), eye, (a_w, 0.2 * trunk, b_w))
    a_h = g["hip_breadth"] / 2
    lo, hi = 0.3 * a_h, a_h  # hip depth from the buttock circumference (bisection)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _ellipse_perimeter(a_h, mid) < g["hip_circumference"] else (lo, mid)
    add("pelvis", "ellipsoid", (0, hip_y + _HIP_SITE_AT * trunk, -0.015), eye,
        (a_h, 0.18 * trunk, lo))  # fmt: skip
    r_knee = 0.85 * 0.5 * (r["thigh_circumference"] + r["calf_circumference"])
    r_elbow = 0.9 * 0.5 * (r["upper_arm_circumference"] + r["forearm_circumference"])

    def through(u0: float, r0: float, u1: float, r1: float) -> tuple[float, float]:
        slope = (r1 - r0) / (u1 - u0)
        return r0 - slope * u0, r0 + slope * (1 - u0)

    for s in ("l_", "r_"):
        sh, el, wr, hd = (j[JOINT_INDEX[s + n]] for n in ("shoulder", "elbow", "wrist", "hand"))
        add(
            s + "upper_arm", "cone", sh, el, *through(0.4, r["upper_arm_circumference"], 1, r_elbow)
        )
        add(s + "forearm", "cone", el, wr,
            *through(0.25, r["forearm_circumference"], 0.9, r["wrist_circumference"]))  # fmt: skip
        d = unit_vectors(hd - wr)
        thick = unit_vectors(np.cross(d, (0, 0, 1.0)))
        axes = np.stack([d, thick, np.cross(d, thick)], axis=1)
        semi = (0.5 * g["hand_length"], 0.1 * g["hand_length"], 0.23 * g["hand_length"])
        add(s + "hand", "ellipsoid", wr + 0.5 * g["hand_length"] * d, axes, semi)
        hip, kn, an = (j[JOINT_INDEX[s + n]] for n in ("hip", "knee", "ankle"))
        add(s + "thigh", "cone", hip, kn, *through(0.35, r["thigh_circumference"], 1, r_knee))
        add(s + "shin", "cone", kn, an,
            *through(0.3, r["calf_circumference"], 0.85, r["ankle_circumference"]))  # fmt: skip
        fl = g["foot_length"]
        add(
            s + "foot",
            "ellipsoid",
            (an[0], 0.032, an[2] + 0.28 * fl),
            eye,
            (0.19 * fl, 0.032, fl / 2),
        )
    return out


def _sdf_one(prim: _Primitive, x: np.ndarray) -> np.ndarray:
    """Approximate signed distance (m, negative inside) of ``x (N, 3)`` to one primitive."""
    if prim.kind == "ellipsoid":
        centre, axes, semi = (np.asarray(a, np.float64) for a in prim.args)
        q = (x - centre) @ axes
        k0 = np.linalg.norm(q / semi, axis=-1)
        k1 = np.linalg.norm(q / semi**2, axis=-1)
        return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)
    a, b, ra, rb = (np.asarray(v, np.float64) for v in prim.args)
    ba = b - a
    h = np.clip((x - a) @ ba / (ba @ ba), 0.0, 1.0)
    return np.linalg.norm(x - a - h[:, None] * ba, axis=-1) - (ra + h * (rb - ra))


def _part_sdf(prims: list[_Primitive], x: np.ndarray) -> np.ndarray:
    """Per-part signed distance ``(N, 15)``: the minimum over each part's primitives."""
    d = np.full((x.shape[0], len(PARTS15)), np.inf)
    for prim in prims:
        d[:, prim.part] = np.minimum(d[:, prim.part], _sdf_one(prim, x))
    return d


def _smooth_union(prims: list[_Primitive], x: np.ndarray, k: float) -> np.ndarray:
    d = _sdf_one(prims[0], x)
    for prim in prims[1:]:
        e = _sdf_one(prim, x)
        h = np.maximum(k - np.abs(d - e), 0.0) / k
        d = np.minimum(d, e) - h * h * k / 4.0
    return d


def _smoothstep(s: Any) -> Any:
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


def _skin_weights(x: np.ndarray, labels: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Two-part skinning weights ``(V, 15)`` of template vertices (see the module docstring)."""
    n = x.shape[0]
    children = [c for c in range(len(PARTS15)) if PART_PARENT[c] >= 0]
    dist = np.full((n, len(children)), np.inf)
    for k, c in enumerate(children):
        ok = (labels == c) | (labels == PART_PARENT[c])
        dist[ok, k] = np.linalg.norm(x[ok] - j[PROXIMAL[c]], axis=-1)
    pick = np.asarray(children)[np.argmin(dist, axis=1)]
    joint = j[PROXIMAL[pick]]
    bone = unit_vectors(j[DISTAL[pick]] - joint)
    stems = [PARTS15[c].removeprefix("l_").removeprefix("r_") for c in pick]
    half = np.array([_BLEND[s][0] for s in stems])
    reach = np.array([_BLEND[s][1] for s in stems])
    v = x - joint
    along = np.sum(v * bone, axis=-1)
    radial = np.linalg.norm(v - along[:, None] * bone, axis=-1)
    fade = np.where(labels == pick, 1.0, 1.0 - _smoothstep((radial - reach) / reach))
    w_child = _smoothstep(0.5 + 0.5 * along / half) * fade
    w = np.zeros((n, len(PARTS15)))
    rows = np.arange(n)
    w[rows, pick] = w_child
    w[rows, np.asarray(PART_PARENT)[pick]] += 1.0 - w_child
    return w


def _loop_perimeter(mesh: trimesh.Trimesh, origin: np.ndarray, normal: np.ndarray) -> float:
    """Perimeter (m) of the closed section loop of ``mesh`` in the plane that winds around
    ``origin`` (NaN if none)."""
    section = mesh.section(plane_normal=normal, plane_origin=origin)
    if section is None:
        return float("nan")
    e1 = unit_vectors(np.cross(normal, [0.0, 0.0, 1.0] if abs(normal[2]) < 0.9 else [1.0, 0, 0]))
    e2 = np.cross(normal, e1)
    best = float("nan")
    for loop in section.discrete:
        q = np.stack([(loop - origin) @ e1, (loop - origin) @ e2], axis=-1)
        ang = np.arctan2(q[:, 1], q[:, 0])
        turns = np.sum(np.angle(np.exp(1j * np.diff(np.r_[ang, ang[:1]])))) / (2 * np.pi)
        if abs(turns) > 0.5:
            per = float(np.sum(np.linalg.norm(np.diff(np.r_[loop, loop[:1]], axis=0), axis=-1)))
            best = per if not best < per else best
    return best


def _girths(vertices: np.ndarray, faces: np.ndarray, j: np.ndarray) -> dict[str, float]:
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    origin, d, _, length = bone_frames(j)
    out = {}
    for name, (part, u) in GIRTH_SITES.items():
        k = PART_INDEX[part]
        out[name] = _loop_perimeter(mesh, origin[k] + u * length[k] * d[k], d[k])
    return out


class _Template(NamedTuple):
    params: np.ndarray
    vertices: np.ndarray
    faces: np.ndarray
    joints: np.ndarray
    labels: np.ndarray
    weights: np.ndarray
    landmarks: np.ndarray
    girths: dict[str, float]


@functools.cache
def _template() -> _Template:
    """The template mesh (built once per process; deterministic)."""
    params = 0.5 * (anth.MEANS["male"] + anth.MEANS["female"])
    j = _skeleton(params)
    prims = _primitives(params, j)
    h = GRID_STEP
    lo = np.array([-0.85, -0.03, -0.22])
    shape = np.ceil((np.array([0.85, params[0] + 0.03, 0.3]) - lo) / h).astype(int) + 1
    axes = [lo[i] + h * np.arange(shape[i]) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    sdf = _smooth_union(prims, grid, SMOOTH_UNION).reshape(tuple(shape))
    verts, faces, _, _ = marching_cubes(sdf.astype(np.float32), 0.0, spacing=(h, h, h))
    verts = verts.astype(np.float64) + lo
    mesh = trimesh.Trimesh(verts, faces, process=False)
    if mesh.volume < 0:
        faces = faces[:, ::-1]
    faces = np.ascontiguousarray(faces, dtype=np.int32)
    labels = np.argmin(_part_sdf(prims, verts), axis=1).astype(np.int32)
    weights = _skin_weights(verts, labels, j)
    landmarks = locate_landmarks(verts, labels, j)
    girths = _girths(verts, faces, j)
    return _Template(params, verts, faces, j, labels, weights, landmarks, girths)


class BodyMesh(eqx.Module):
    """One procedural body in the rest pose (metres, Y up, facing +Z, left on +X).

    Attributes:
        vertices: ``(V, 3)`` float32 rest-pose vertex positions; vertex ``i`` is the same
            anatomical point on every body (shared template).
        faces: ``(F, 3)`` int32 triangles, wound outward, shared by every body.
        joints: ``(21, 3)`` float32 rest joints in ``SEMANTIC_JOINTS`` order.
        part_labels: ``(V,)`` int32 index into ``PARTS15``.
        skin_weights: ``(V, 15)`` float32 LBS weights, rows sum to 1, at most two non-zero.
        landmark_indices: ``(73,)`` int32 vertex indices of ``LANDMARK_NAMES``.
        parameters: ``(P,)`` float32 anthropometric parameters (``anthropometry.PARAMETER_NAMES``).
        sex: "female" or "male" ("unisex" for the template), static.
    """

    vertices: Float[Array, "V 3"]
    faces: Any
    joints: Float[Array, "21 3"]
    part_labels: Any
    skin_weights: Float[Array, "V 15"]
    landmark_indices: Any
    parameters: Float[Array, " P"]
    sex: str = eqx.field(static=True)

    @property
    def landmarks(self) -> dict[str, np.ndarray]:
        """Landmark name -> ``(3,)`` rest-pose position (metres)."""
        v, idx = np.asarray(self.vertices), np.asarray(self.landmark_indices)
        return {n: v[i] for n, i in zip(LANDMARK_NAMES, idx, strict=True)}


def _profiles(p: np.ndarray, tpl: _Template) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per-part across-bone scale knots (u, scale e1, scale e2) of body ``p`` vs the template."""
    g = {n: p[i] for n, i in anth.PARAMETER_INDEX.items()}
    ratio = {n: g[n] / tpl.girths[n] for n in GIRTH_SITES}
    ratio["knee"] = 0.5 * (ratio["thigh_circumference"] + ratio["calf_circumference"])
    shoulder = g["biacromial_breadth"] / tpl.params[anth.PARAMETER_INDEX["biacromial_breadth"]]
    knots: dict[str, list[tuple[float, float, float]]] = {}

    def iso(part: str, *names: str, extra: tuple[tuple[float, float, float], ...] = ()) -> None:
        sites = [(GIRTH_SITES[n][1], ratio[n], ratio[n]) for n in names]
        knots[part] = sorted(sites + list(extra))

    iso("head", "neck_circumference", "head_circumference")
    chest = ratio["chest_circumference"]
    iso("torso", "chest_circumference",
        extra=(((_SHOULDER_AT - _SPINE_AT) / (1 - _SPINE_AT), shoulder, chest),))  # fmt: skip
    iso("pelvis", "hip_circumference", "waist_circumference")
    for s in ("l_", "r_"):
        iso(s + "upper_arm", "upper_arm_circumference")
        iso(s + "forearm", "forearm_circumference", "wrist_circumference")
        knots[s + "hand"] = [(0.5, ratio["wrist_circumference"], ratio["wrist_circumference"])]
        hip = ratio["hip_circumference"]  # the top of the thigh is part of the hip girth
        iso(s + "thigh", "thigh_circumference",
            extra=((0.0, hip, hip), (1.0, ratio["knee"], ratio["knee"])))  # fmt: skip
        iso(s + "shin", "calf_circumference", "ankle_circumference")
        knots[s + "foot"] = [(0.5, ratio["ankle_circumference"], ratio["ankle_circumference"])]
    table = [zip(*knots[part], strict=True) for part in PARTS15]
    return [tuple(np.asarray(c, np.float64) for c in cols) for cols in table]


def _deform(p: np.ndarray, tpl: _Template) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and joints of body ``p``: the template deformed anchor by anchor."""
    j_new = _skeleton(p)
    coords = anchor_coordinates(tpl.vertices, tpl.joints)
    _, d_old, _, len_old = bone_frames(tpl.joints)
    origin, d_new, e1_new, len_new = bone_frames(j_new)
    e2_new = np.cross(d_new, e1_new)
    out = np.zeros_like(tpl.vertices)
    for k, (u_k, s1_k, s2_k) in enumerate(_profiles(p, tpl)):
        rows = tpl.weights[:, k] > 0
        u, q1, q2 = coords[rows, k].T
        s1, s2 = np.interp(u, u_k, s1_k), np.interp(u, u_k, s2_k)
        moved = (
            origin[k]
            + (u * len_new[k])[:, None] * d_new[k]
            + (s1 * q1)[:, None] * e1_new[k]
            + (s2 * q2)[:, None] * e2_new[k]
        )
        out[rows] += tpl.weights[rows, k, None] * moved
    floor = out[:, 1].min() - tpl.vertices[:, 1].min()
    return out - (0, floor, 0), j_new - (0, floor, 0)


def _as_body(vertices: np.ndarray, joints: np.ndarray, p: np.ndarray, sex: str) -> BodyMesh:
    tpl = _template()
    return BodyMesh(
        vertices=np.asarray(vertices, np.float32),
        faces=tpl.faces,
        joints=np.asarray(joints, np.float32),
        part_labels=tpl.labels,
        skin_weights=tpl.weights.astype(np.float32),
        landmark_indices=tpl.landmarks,
        parameters=np.asarray(p, np.float32),
        sex=sex,
    )


def template_body() -> BodyMesh:
    """The template itself: the unisex mean body every other body is deformed from
    (``sex="unisex"``)."""
    tpl = _template()
    return _as_body(tpl.vertices, tpl.joints, tpl.params, "unisex")


def build_body(parameters: Any, sex: str) -> BodyMesh:
    """The procedural body of an anthropometric parameter vector.

    Args:
        parameters: ``(P,)`` metres, ``anthropometry.PARAMETER_NAMES`` order (e.g. from
            ``sample_parameters`` or ``mean_parameters``).
        sex: "female" or "male" (recorded; the geometry follows the parameters).

    Returns:
        A :class:`BodyMesh` whose height (max y - min y, rest pose) is the stature and whose
        girths at ``GIRTH_SITES`` are the parameter girths (to the template's calibration).
    """
    check_choice("sex", sex, anth.SEXES)
    p = anth.check_parameters("parameters", parameters)
    vertices, joints = _deform(p, _template())
    return _as_body(vertices, joints, p, sex)


def to_trimesh(body: BodyMesh) -> trimesh.Trimesh:
    """The rest-pose body as a ``trimesh.Trimesh`` (vertex order kept)."""
    return trimesh.Trimesh(np.asarray(body.vertices), np.asarray(body.faces), process=False)


def measure_girths(body: BodyMesh) -> dict[str, float]:
    """Perimeters (m) of the rest-pose mesh sliced normal to the bone at each ``GIRTH_SITES``."""
    return _girths(np.asarray(body.vertices, np.float64), np.asarray(body.faces),
                   np.asarray(body.joints, np.float64))  # fmt: skip
