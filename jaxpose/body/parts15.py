"""The 15-part body of the procedural meshes: parts, bones, rest pose and bone coordinates.

The part model of paper 002's registered scans (Kanaujia et al., section 3: a template mesh
with 15 pre-segmented parts): each part is one bone between two semantic joints of
:data:`jaxpose.body.joints.SEMANTIC_JOINTS`, and every point of the body has anchor coordinates
on every bone (position along it and offset across it), which the mesher deforms and the
skinning follows.

Conventions: metres, rest pose (A-pose: arms straight, ``ARM_ABDUCTION`` from vertical, palms
facing the thighs; legs straight, splayed ``LEG_SPLAY``), Y up, facing +Z, the subject's left
on +X. Joints follow :data:`jaxpose.body.joints.SEMANTIC_JOINTS`.

Parts (``PARTS15``, in this order; parent, proximal and distal joint):

==  ============  ==========  ===========  ==========
 i  part          parent      proximal     distal
==  ============  ==========  ===========  ==========
 0  head          torso       neck         head_top
 1  torso         pelvis      spine        neck
 2  pelvis        (root)      pelvis       spine
 3  l_upper_arm   torso       l_shoulder   l_elbow
 4  r_upper_arm   torso       r_shoulder   r_elbow
 5  l_forearm     l_upper_arm l_elbow      l_wrist
 6  r_forearm     r_upper_arm r_elbow      r_wrist
 7  l_hand        l_forearm   l_wrist      l_hand
 8  r_hand        r_forearm   r_wrist      r_hand
 9  l_thigh       pelvis      l_hip        l_knee
10  r_thigh       pelvis      r_hip        r_knee
11  l_shin        l_thigh     l_knee       l_ankle
12  r_shin        r_thigh     r_knee       r_ankle
13  l_foot        l_shin      l_ankle      l_toe
14  r_foot        r_shin      r_ankle      r_toe
==  ============  ==========  ===========  ==========

Bone frames: origin at the proximal joint, ``d`` the unit bone direction, ``e1`` the world +X
axis made orthogonal to ``d`` (lateral), ``e2 = d x e1``; ``u`` runs from 0 at the proximal
joint to 1 at the distal one.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from jaxpose._checks import check_array
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS
from jaxpose.core.vectors import unit_vectors

__all__ = [
    "PARTS15",
    "PART_INDEX",
    "PART_PARENT",
    "PART_JOINTS",
    "PROXIMAL",
    "DISTAL",
    "FK_ORDER",
    "JOINT_OWNER",
    "ARM_ABDUCTION",
    "LEG_SPLAY",
    "bone_frames",
    "anchor_coordinates",
    "bone_coordinates",
]

PARTS15: tuple[str, ...] = (
    "head",
    "torso",
    "pelvis",
    "l_upper_arm",
    "r_upper_arm",
    "l_forearm",
    "r_forearm",
    "l_hand",
    "r_hand",
    "l_thigh",
    "r_thigh",
    "l_shin",
    "r_shin",
    "l_foot",
    "r_foot",
)
PART_INDEX: dict[str, int] = {n: i for i, n in enumerate(PARTS15)}

_LIMB = {  # part stem: (parent stem, proximal, distal)
    "upper_arm": ("torso", "shoulder", "elbow"),
    "forearm": ("upper_arm", "elbow", "wrist"),
    "hand": ("forearm", "wrist", "hand"),
    "thigh": ("pelvis", "hip", "knee"),
    "shin": ("thigh", "knee", "ankle"),
    "foot": ("shin", "ankle", "toe"),
}


def _part_table() -> tuple[dict[str, str | None], dict[str, tuple[str, str]]]:
    parent: dict[str, str | None] = {"head": "torso", "torso": "pelvis", "pelvis": None}
    joints = {
        "head": ("neck", "head_top"),
        "torso": ("spine", "neck"),
        "pelvis": ("pelvis", "spine"),
    }
    for part in PARTS15[3:]:
        side, stem = part[:2], part[2:]
        up, prox, dist = _LIMB[stem]
        parent[part] = up if up in ("torso", "pelvis") else side + up
        joints[part] = (side + prox, side + dist)
    return parent, joints


_PARENT_NAMES, _JOINT_NAMES = _part_table()
PART_PARENT: tuple[int, ...] = tuple(
    -1 if _PARENT_NAMES[p] is None else PART_INDEX[_PARENT_NAMES[p]] for p in PARTS15
)
"""Parent part index of each part (-1 for the pelvis, the root)."""
PART_JOINTS: tuple[tuple[int, int], ...] = tuple(
    (JOINT_INDEX[a], JOINT_INDEX[b]) for a, b in (_JOINT_NAMES[p] for p in PARTS15)
)
"""(proximal, distal) semantic-joint indices of each part."""
PROXIMAL = np.array([j[0] for j in PART_JOINTS])
"""``(15,)`` semantic-joint index of each part's proximal joint."""
DISTAL = np.array([j[1] for j in PART_JOINTS])
"""``(15,)`` semantic-joint index of each part's distal joint."""
FK_ORDER = (2, 1, 0, 3, 5, 7, 4, 6, 8, 9, 11, 13, 10, 12, 14)
"""The parts in an order that puts every parent before its children (forward kinematics)."""
# The part whose rigid motion carries each joint: the part it ends, the part it starts for the
# root, or the rigid parent a lateral bone hangs on (shoulders on the torso, hips on the pelvis).
_OWNER_NAMES = {"pelvis": "pelvis", "spine": "pelvis", "neck": "torso", "head": "head",
                "head_top": "head"}  # fmt: skip
for _s in ("l_", "r_"):
    _OWNER_NAMES.update({_s + "shoulder": "torso", _s + "elbow": _s + "upper_arm",
                         _s + "wrist": _s + "forearm", _s + "hand": _s + "hand",
                         _s + "hip": "pelvis", _s + "knee": _s + "thigh",
                         _s + "ankle": _s + "shin", _s + "toe": _s + "foot"})  # fmt: skip
JOINT_OWNER = np.array([PART_INDEX[_OWNER_NAMES[j]] for j in SEMANTIC_JOINTS])
"""``(21,)`` the part whose rigid motion carries each semantic joint."""

ARM_ABDUCTION = np.deg2rad(45.0)
"""Rest pose (A-pose): arms straight at this angle from vertical (radians)."""
LEG_SPLAY = np.deg2rad(8.0)
"""Rest pose: legs straight, splayed by this angle from vertical (radians)."""


def bone_frames(j: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per-part bone origin ``(15, 3)``, unit direction, lateral axis ``e1`` and length (m) of
    the skeleton ``j`` ``(21, 3)`` (numpy, unchecked)."""
    origin = j[PROXIMAL]
    d = j[DISTAL] - origin
    length = np.linalg.norm(d, axis=-1)
    d = d / length[:, None]
    e1 = unit_vectors(np.array([1.0, 0, 0]) - d[:, :1] * d)
    return origin, d, e1, length


def anchor_coordinates(x: np.ndarray, j: np.ndarray) -> np.ndarray:
    """Anchor coordinates ``(V, 15, 3)`` of points on every bone: (u, e1 offset, e2 offset).

    Host-side numpy in the inputs' precision, unchecked (:func:`bone_coordinates` validates).
    """
    origin, d, e1, length = bone_frames(j)
    e2 = np.cross(d, e1)
    v = x[:, None, :] - origin[None]
    return np.stack([np.sum(v * d, -1) / length, np.sum(v * e1, -1), np.sum(v * e2, -1)], axis=-1)


def bone_coordinates(points: Any, joints: Any) -> np.ndarray:
    """Anchor coordinates of rest-pose points on every bone of a rest skeleton.

    Args:
        points: ``(N, 3)`` points (metres).
        joints: ``(21, 3)`` rest joints.

    Returns:
        ``(N, 15, 3)``: for each part, ``u`` along its bone (0 proximal, 1 distal joint) and the
        offsets (m) along the bone frame's lateral axis ``e1`` (+X made orthogonal to the bone)
        and ``e2 = d x e1``.
    """
    x = np.asarray(check_array("points", points, (None, 3)), np.float64)
    j = np.asarray(check_array("joints", joints, (len(SEMANTIC_JOINTS), 3)), np.float64)
    return anchor_coordinates(x, j)
