"""The 73 surface landmarks of the procedural body, found on the template mesh by rule.

Paper 002 (section 3) registers every scan with 73 landmarks; here each landmark is one vertex
of the shared template (so it is the same anatomical point on every body), picked by a rule on
its part, its position along the part's bone and a direction (see :func:`_landmark_rules`).
"""

from __future__ import annotations

import numpy as np

from jaxpose.body.parts15 import ARM_ABDUCTION, PART_INDEX, PROXIMAL, anchor_coordinates
from jaxpose.core.vectors import unit_vectors

__all__ = ["LANDMARK_NAMES", "locate_landmarks"]


def _landmark_rules() -> list[tuple[str, str, float, float, tuple[float, float, float], bool]]:
    """(name, part, u_lo, u_hi, direction, midline) for the 73 landmarks, left before right.

    Each landmark is the template vertex of ``part`` with ``u`` (along the part's bone) in
    ``[u_lo, u_hi]`` that lies furthest in ``direction`` (rest pose, +X left, +Y up, +Z front);
    ``midline`` rules additionally penalise the distance from the sagittal plane.
    """
    sa, ca = np.sin(ARM_ABDUCTION), np.cos(ARM_ABDUCTION)
    lat, med = (ca, sa, 0.0), (-ca, -sa, 0.0)  # left arm: away from / towards the body
    arm = (sa, -ca, 0.0)
    inf = np.inf
    mid = [
        ("vertex", "head", 0.9, inf, (0, 1, 0)),
        ("sellion", "head", 0.6, 0.72, (0, 0, 1)),
        ("supramenton", "head", 0.1, 0.3, (0, -0.3, 1)),
        ("nuchale", "head", 0.2, 0.45, (0, 0, -1)),
        ("cervicale", "torso", 0.85, inf, (0, 0.3, -1)),
        ("suprasternale", "torso", 0.85, inf, (0, 0, 1)),
        ("substernale", "torso", 0.2, 0.35, (0, 0, 1)),
        ("tenth_rib_midspine", "torso", -inf, 0.15, (0, 0, -1)),
        ("crotch", "pelvis", -inf, 0.0, (0, -1, 0)),
    ]
    left = [
        ("infraorbitale", "head", 0.5, 0.62, (0.35, 0, 1)),
        ("tragion", "head", 0.45, 0.6, (1, 0, 0)),
        ("gonion", "head", 0.2, 0.35, (1, -0.5, 0.5)),
        ("clavicale", "torso", 0.85, inf, (0.4, 0.2, 1)),
        ("thelion", "torso", 0.3, 0.45, (0.35, 0, 1)),
        ("tenth_rib", "torso", -inf, 0.2, (1, 0, 0)),
        ("asis", "pelvis", 0.15, 0.35, (0.6, 0, 1)),
        ("iliocristale", "pelvis", 0.25, 0.45, (1, 0, 0)),
        ("trochanterion", "pelvis", -0.1, 0.1, (1, 0, 0)),
        ("psis", "pelvis", 0.2, 0.4, (0.4, 0, -1)),
        ("acromion", "upper_arm", -inf, 0.05, (0.5 * lat[0], 1, 0)),
        ("axilla_anterior", "upper_arm", 0.05, 0.2, (med[0], med[1], 0.8)),
        ("axilla_posterior", "upper_arm", 0.05, 0.2, (med[0], med[1], -0.8)),
        ("olecranon", "upper_arm", 0.9, 1.05, (0, 0, -1)),
        ("humeral_lateral_epicondyle", "upper_arm", 0.85, 1.0, lat),
        ("humeral_medial_epicondyle", "upper_arm", 0.85, 1.0, med),
        ("radiale", "forearm", 0.0, 0.1, lat),
        ("radial_styloid", "forearm", 0.9, 1.0, (0, 0, 1)),
        ("ulnar_styloid", "forearm", 0.9, 1.0, (0, 0, -1)),
        ("metacarpal_phalangeal_ii", "hand", 0.9, 1.1, (0, 0, 1)),
        ("metacarpal_phalangeal_v", "hand", 0.9, 1.1, (0, 0, -1)),
        ("dactylion", "hand", 1.2, inf, arm),
        ("femoral_lateral_epicondyle", "thigh", 0.9, 1.0, (1, 0, 0)),
        ("femoral_medial_epicondyle", "thigh", 0.9, 1.0, (-1, 0, 0)),
        ("patella", "thigh", 0.9, 1.0, (0, 0, 1)),
        ("lateral_malleolus", "shin", 0.95, 1.05, (1, 0, 0)),
        ("medial_malleolus", "shin", 0.95, 1.05, (-1, 0, 0)),
        ("sphyrion", "shin", 0.95, 1.1, (-1, -1, 0)),
        ("calcaneus_posterior", "foot", -inf, inf, (0, 0, -1)),
        ("digit_ii", "foot", -inf, inf, (-0.1, 0, 1)),
        ("metatarsal_phalangeal_i", "foot", 0.8, 1.1, (-1, 0, 0.2)),
        ("metatarsal_phalangeal_v", "foot", 0.7, 1.0, (1, 0, 0.2)),
    ]
    rules = [(n, p, a, b, d, True) for n, p, a, b, d in mid]
    for prefix, sx in (("l_", 1.0), ("r_", -1.0)):
        for n, p, a, b, d in left:
            part = p if p in ("head", "torso", "pelvis") else prefix + p
            rules.append((prefix + n, part, a, b, (sx * d[0], d[1], d[2]), False))
    return rules


LANDMARK_NAMES: tuple[str, ...] = tuple(r[0] for r in _landmark_rules())
"""The 73 surface landmarks, named after the CAESAR landmark list (``l_``/``r_`` for the
subject's left/right; ``vertex`` and ``patella`` stand in for CAESAR landmarks the featureless
body cannot show). Positions: :attr:`BodyMesh.landmarks`."""


def locate_landmarks(x: np.ndarray, labels: np.ndarray, j: np.ndarray) -> np.ndarray:
    """``(73,)`` int32 indices of the vertices ``x`` ``(V, 3)`` (rest pose, part ``labels``
    ``(V,)``, skeleton ``j``) that the rules of :data:`LANDMARK_NAMES` pick."""
    coords = anchor_coordinates(x, j)
    origin = j[PROXIMAL]
    out = []
    for name, part, u_lo, u_hi, direction, midline in _landmark_rules():
        k = PART_INDEX[part]
        u = coords[:, k, 0]
        ok = (labels == k) & (u >= u_lo) & (u <= u_hi)
        if not np.any(ok):
            raise RuntimeError(f"landmark rule {name!r} selects no template vertex")
        score = (x - origin[k]) @ unit_vectors(np.asarray(direction, np.float64))
        score = score - (3.0 * np.abs(x[:, 0]) if midline else 0.0)
        out.append(int(np.argmax(np.where(ok, score, -np.inf))))
    return np.asarray(out, np.int32)
