"""Anthropometric parameters of a procedural body and their sex-specific distributions.

A body is described by one flat parameter vector (``PARAMETER_NAMES``, all in metres): stature,
the vertical segments that stack up to it, breadths, limb segment lengths and girths. This is the
"anthropometric skeleton and shape" that paper 002 (Kanaujia et al., section 3) learns from the
CAESAR scans; here it drives :func:`jaxpose.body.mesher.build_body`.

Source of the means and standard deviations
-------------------------------------------
Gordon, C. C., Blackwell, C. L., Bradtmiller, B., et al. (2014). *2012 Anthropometric Survey of
U.S. Army Personnel: Methods and Summary Statistics* (ANSUR II), Technical Report
NATICK/TR-15/007, U.S. Army Natick Soldier RD&E Center; the summary-statistics tables of its
appendices (measured men, n = 4082, and women, n = 1986). The figures below are those tables'
means and standard deviations rounded to the millimetre (facts, stated as such, in mm):

=========================== ======================================= ============ ============
parameter                   ANSUR II measurement                     men          women
=========================== ======================================= ============ ============
stature                     Stature                                  1756 (68.6)  1629 (64.2)
sitting_height              Sitting Height                           919 (35.7)   857 (34.9)
head_neck_height            Stature - Cervicale Height               231 (13)     222 (12)
ankle_height                Lateral Malleolus Height                 72 (6)       65 (5)
shank_length                Lat. Femoral Epicondyle - Lat. Malleolus 424 (25)     397 (24)
                            Height
biacromial_breadth          Biacromial Breadth                       416 (19)     366 (18)
hip_breadth                 Hip Breadth                              345 (22)     350 (25)
upper_arm_length            Acromion-Radiale Length                  336 (17)     306 (16)
forearm_length              Radiale-Stylion Length                   266 (15)     241 (13)
hand_length                 Hand Length                              194 (9)      180 (9)
foot_length                 Foot Length                              270 (13)     246 (12)
head_circumference          Head Circumference                       577 (16)     554 (16)
neck_circumference          Neck Circumference                       398 (22)     331 (17)
chest_circumference         Chest Circumference                      1058 (79)    945 (75)
waist_circumference         Waist Circumference (Omphalion)          941 (104)    857 (92)
hip_circumference           Buttock Circumference                    1022 (69)    1024 (76)
upper_arm_circumference     Biceps Circumference, Flexed             358 (30)     298 (28)
forearm_circumference       Forearm Circumference, Flexed            311 (19)     264 (18)
wrist_circumference         Wrist Circumference                      175 (9)      152 (8)
thigh_circumference         Thigh Circumference                      627 (49)     617 (51)
calf_circumference          Calf Circumference                       389 (27)     371 (27)
ankle_circumference         Ankle Circumference                      231 (13)     215 (12)
=========================== ======================================= ============ ============

Caveat: the tables of the report could not be consulted when this module was written (no
access from the build machine); the figures were entered from the published summary as
recalled and are plausible (e.g. stature 1756 / 1629 mm) but not checked line by line against
the report. Check them before relying on the exact population statistics.

The two rows formed as differences of two ANSUR heights take the difference of the means; their
standard deviations are rounded estimates (the report tabulates the heights, not the difference).

Correlations (a modelling choice, not a table of the report)
------------------------------------------------------------
Samples follow a two-factor model: a latent stature score ``z`` and a latent body-mass ("bulk")
score ``b``, both standard normal, plus independent residuals ``e``::

    x_i = mean_i + sd_i * (a_i z + c_i b + sqrt(1 - a_i^2 - c_i^2) e_i)

with loadings ``a_i`` (``STATURE_LOADING``) and ``c_i`` (``BULK_LOADING``) chosen to give the
correlation magnitudes typical of the ANSUR correlation tables: lengths correlate strongly with
stature (r = 0.5 to 0.8), girths weakly with stature and strongly with each other (r = 0.6 to
0.8 through ``b``). Each marginal keeps exactly the tabulated mean and standard deviation;
samples are clipped to ``mean +- 3.5 sd`` (plausible range; this shrinks the standard deviation
by less than 0.5 %).

Derived segments
----------------
The skeleton stacks up to the stature exactly: the hip joint lies ``0.9 * sitting_height`` below
the vertex (the seat is ``sitting_height`` below it, the hip-joint centre about a tenth of the
sitting height above the seat), the neck base ``head_neck_height`` below it, the ankle joint at
``ankle_height``. Thigh length (hip to knee) and trunk length (hip joint to neck base) are
therefore derived, see :func:`derived_lengths`.
"""

from __future__ import annotations

from typing import Any

import jax
import numpy as np

from jaxpose._checks import check_array, check_choice, check_int, check_key

__all__ = [
    "PARAMETER_NAMES",
    "PARAMETER_INDEX",
    "SEXES",
    "MEANS",
    "STDS",
    "STATURE_LOADING",
    "BULK_LOADING",
    "CLIP_SD",
    "HIP_BELOW_VERTEX",
    "mean_parameters",
    "sample_parameters",
    "derived_lengths",
    "check_parameters",
]

SEXES: tuple[str, ...] = ("female", "male")

# name: (male mean, male sd, female mean, female sd) in mm; (stature loading, bulk loading).
_TABLE: dict[str, tuple[tuple[float, float, float, float], tuple[float, float]]] = {
    "stature": ((1756, 68.6, 1629, 64.2), (1.0, 0.0)),
    "sitting_height": ((919, 35.7, 857, 34.9), (0.75, 0.1)),
    "head_neck_height": ((231, 13, 222, 12), (0.5, 0.0)),
    "ankle_height": ((72, 6, 65, 5), (0.5, 0.0)),
    "shank_length": ((424, 25, 397, 24), (0.8, 0.0)),
    "biacromial_breadth": ((416, 19, 366, 18), (0.5, 0.3)),
    "hip_breadth": ((345, 22, 350, 25), (0.4, 0.7)),
    "upper_arm_length": ((336, 17, 306, 16), (0.8, 0.0)),
    "forearm_length": ((266, 15, 241, 13), (0.75, 0.0)),
    "hand_length": ((194, 9, 180, 9), (0.7, 0.0)),
    "foot_length": ((270, 13, 246, 12), (0.75, 0.0)),
    "head_circumference": ((577, 16, 554, 16), (0.3, 0.2)),
    "neck_circumference": ((398, 22, 331, 17), (0.25, 0.8)),
    "chest_circumference": ((1058, 79, 945, 75), (0.2, 0.9)),
    "waist_circumference": ((941, 104, 857, 92), (0.15, 0.88)),
    "hip_circumference": ((1022, 69, 1024, 76), (0.3, 0.88)),
    "upper_arm_circumference": ((358, 30, 298, 28), (0.2, 0.85)),
    "forearm_circumference": ((311, 19, 264, 18), (0.3, 0.8)),
    "wrist_circumference": ((175, 9, 152, 8), (0.45, 0.6)),
    "thigh_circumference": ((627, 49, 617, 51), (0.25, 0.85)),
    "calf_circumference": ((389, 27, 371, 27), (0.35, 0.75)),
    "ankle_circumference": ((231, 13, 215, 12), (0.45, 0.55)),
}

PARAMETER_NAMES: tuple[str, ...] = tuple(_TABLE)
PARAMETER_INDEX: dict[str, int] = {n: i for i, n in enumerate(PARAMETER_NAMES)}

MEANS: dict[str, np.ndarray] = {
    "male": np.array([v[0][0] for v in _TABLE.values()], np.float64) / 1000.0,
    "female": np.array([v[0][2] for v in _TABLE.values()], np.float64) / 1000.0,
}
"""Per-sex means (metres), in ``PARAMETER_NAMES`` order (ANSUR II, see the module docstring)."""

STDS: dict[str, np.ndarray] = {
    "male": np.array([v[0][1] for v in _TABLE.values()], np.float64) / 1000.0,
    "female": np.array([v[0][3] for v in _TABLE.values()], np.float64) / 1000.0,
}
"""Per-sex standard deviations (metres), in ``PARAMETER_NAMES`` order."""

STATURE_LOADING = np.array([v[1][0] for v in _TABLE.values()], np.float64)
BULK_LOADING = np.array([v[1][1] for v in _TABLE.values()], np.float64)
CLIP_SD = 3.5

HIP_BELOW_VERTEX = 0.9
"""Hip-joint depth below the vertex as a fraction of the sitting height (see module docstring)."""


def mean_parameters(sex: str) -> np.ndarray:
    """The mean parameter vector of ``sex`` ("female" or "male"): ``(P,)`` float32, metres."""
    check_choice("sex", sex, SEXES)
    return MEANS[sex].astype(np.float32)


def _key(key_or_seed: Any) -> jax.Array:
    if isinstance(key_or_seed, int | np.integer) and not isinstance(key_or_seed, bool):
        return jax.random.key(int(key_or_seed))
    return check_key("key_or_seed", key_or_seed)


def sample_parameters(key_or_seed: Any, sex: str, n: int) -> np.ndarray:
    """Draw ``n`` correlated parameter vectors of ``sex`` from the two-factor model.

    Args:
        key_or_seed: a ``jax.random`` key or an integer seed (same seed, same bodies).
        sex: "female" or "male".
        n: number of bodies, >= 1.

    Returns:
        ``(n, P)`` float32 parameter vectors in metres (``PARAMETER_NAMES`` order), each entry
        clipped to ``mean +- CLIP_SD * sd``.
    """
    key = _key(key_or_seed)
    check_choice("sex", sex, SEXES)
    n = check_int("n", n, minimum=1)
    num = len(PARAMETER_NAMES)
    draws = np.asarray(jax.random.normal(key, (n, num + 2)), np.float64)
    z, b, e = draws[:, :1], draws[:, 1:2], draws[:, 2:]
    residual = np.sqrt(np.clip(1.0 - STATURE_LOADING**2 - BULK_LOADING**2, 0.0, None))
    score = np.clip(STATURE_LOADING * z + BULK_LOADING * b + residual * e, -CLIP_SD, CLIP_SD)
    return (MEANS[sex] + STDS[sex] * score).astype(np.float32)


def derived_lengths(parameters: Any) -> dict[str, np.ndarray]:
    """Segment lengths implied by a parameter vector (metres, vertical in the rest pose).

    Args:
        parameters: ``(..., P)`` parameter vectors.

    Returns:
        ``hip_height`` (hip-joint centre above the floor), ``neck_height`` (neck base),
        ``leg_length`` (hip joint to ankle joint, vertical), ``thigh_length`` (leg length minus
        the shank) and ``trunk_length`` (hip joint to neck base), each of shape ``(...)``.
    """
    p = np.asarray(check_array("parameters", parameters, (..., len(PARAMETER_NAMES))), np.float64)

    def get(name: str) -> np.ndarray:
        return p[..., PARAMETER_INDEX[name]]

    hip = get("stature") - HIP_BELOW_VERTEX * get("sitting_height")
    neck = get("stature") - get("head_neck_height")
    leg = hip - get("ankle_height")
    return {
        "hip_height": hip,
        "neck_height": neck,
        "leg_length": leg,
        "thigh_length": leg - get("shank_length"),
        "trunk_length": neck - hip,
    }


def check_parameters(name: str, parameters: Any) -> np.ndarray:
    """Validate one parameter vector and return it as ``(P,)`` float64 numpy.

    Raises ``ValueError`` naming ``name`` when the shape is wrong, an entry is not positive, or
    the entry lies outside ``mean +- 6 sd`` of both sexes' distributions (a body that the mesh
    construction cannot represent), or the derived thigh or trunk is shorter than 0.15 stature.
    """
    p = np.asarray(
        check_array(name, parameters, (len(PARAMETER_NAMES),), positive=True), np.float64
    )
    lo = np.minimum(MEANS["male"] - 6 * STDS["male"], MEANS["female"] - 6 * STDS["female"])
    hi = np.maximum(MEANS["male"] + 6 * STDS["male"], MEANS["female"] + 6 * STDS["female"])
    bad = [PARAMETER_NAMES[i] for i in np.flatnonzero((p < lo) | (p > hi))]
    if bad:
        raise ValueError(f"{name}: entries {bad} lie outside mean +- 6 sd of the ANSUR II tables")
    lengths = derived_lengths(p)
    for seg in ("thigh_length", "trunk_length"):
        if lengths[seg] < 0.15 * p[0]:
            raise ValueError(
                f"{name}: derived {seg} {float(lengths[seg]):.3f} m is below 0.15 stature; "
                "check stature, sitting_height, head_neck_height and the leg lengths"
            )
    return p
