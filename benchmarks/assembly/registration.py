"""Part ``registration`` of suite ``assembly``: one frame's hypotheses (paper 003 sec. 5.3.2).

Scene: a 240 x 320 overhead frame (the rig of ``shared/data/assembly_rig.md``) with two
sub-parts on a zero background (the pre-processed image of sec. 5.2), drawn by
:func:`jaxpose.synth.top_faces.draw_top_faces`, an exact polygon painter (scikit-image
``draw.polygon``, not jaxpose's soft renderer), plus Gaussian noise (sigma 0.05) and a
skin-coloured "hand" rectangle that is marked missing. Segment centroids: each sub-part's
drawn pixels, offset by (3, -2) px.

Hypotheses: the true pair of sub-parts and variants (colours swapped, a brick moved); all their
templates are registered from both centroids with 25 rotations each.

* jaxpose: :func:`jaxpose.assembly.registration.register`, every (template, segment) problem of
  the frame with one compiled program, on its default ``threads`` (every core of the process,
  ``jaxpose_threads``: one call per problem, taken by whichever host thread is free);
  top-level fields with every start at full resolution (the search of sec. 5.3.2, the same
  problems as scipy's), ``coarse_to_fine`` with the default coarse level first. The full
  search is also timed as one call on one thread (``threads=1``, ``jaxpose_one_call_s``).
* scipy: ``least_squares(method="trf")`` looping over every problem and start on the same
  residual in numpy (``scipy.ndimage.map_coordinates(order=1, mode="nearest")`` for the image
  and the present-pixel mask), scipy's default 2-point Jacobian and tolerances.

``cost_ratio``: the largest, over problems, of jaxpose's best cost / scipy's best cost, both
evaluated with the float64 numpy residual.
"""

from __future__ import annotations

import time

import jax
import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares
from tqdm import tqdm

from benchmarks._timing import best_time, ratio
from jaxpose._threads import available_cores
from jaxpose.assembly.boxes import boxes_from_layout
from jaxpose.assembly.lattice import BlockPlacement
from jaxpose.assembly.registration import register as jaxpose_register
from jaxpose.assembly.registration import registration_starts
from jaxpose.assembly.residuals import render_parts, template_offsets, template_size_px
from jaxpose.synth.top_faces import draw_top_faces

SHAPE = (240, 320)
NOISE = 0.05
START_OFFSET = np.array([3.0, -2.0])
SKIN = (0.87, 0.68, 0.55)

_P = BlockPlacement
PART_A = {4: _P(0.0, 0.0, 0.0, 0), 1: _P(16.0, 0.0, 19.2, 0), 2: _P(-16.0, 16.0, 19.2, 1)}
PART_B = {5: _P(0.0, 0.0, 0.0, 1), 3: _P(0.0, -16.0, 19.2, 0)}
TRUE_POSES = np.array([[2.0, 110.3, 130.6], [-0.6, 220.4, 90.2]])  # theta rad, tx, ty px


def make_frame(seed: int = 0):
    """``(rgb (H, W, 3), depth (H, W), missing (H, W), centroids (2, 2))``, float64."""
    rgb, depth = np.zeros((*SHAPE, 3)), np.zeros(SHAPE)
    centroids = []
    for part, pose in zip((PART_A, PART_B), TRUE_POSES, strict=True):
        before = rgb.sum(-1) > 0
        draw_top_faces(rgb, depth, boxes_from_layout(part), pose)
        ys, xs = np.nonzero((rgb.sum(-1) > 0) & ~before)
        centroids.append([xs.mean(), ys.mean()])
    missing = np.zeros(SHAPE, bool)
    missing[100:140, 120:150] = True  # a hand over part of sub-part A
    rgb[missing] = SKIN
    rng = np.random.default_rng(seed)
    rgb = rgb + NOISE * rng.standard_normal(rgb.shape)
    return rgb, depth, missing, np.array(centroids) + START_OFFSET


def hypotheses(quick: bool) -> list[list[dict]]:
    """The frame's state hypotheses as lists of sub-part layouts (the true one first)."""
    swapped = {4: PART_A[4], 2: PART_A[1], 1: PART_A[2]}
    moved = {**PART_A, 1: _P(-16.0, 0.0, 19.2, 0)}
    hyps = [[PART_A, PART_B], [swapped, PART_B], [moved, PART_B]]
    return hyps[:2] if quick else hyps


def numpy_residual(params, image, present, template, offsets):
    """:func:`jaxpose.assembly.residuals.warp_residuals` in numpy / scipy.ndimage (float64):
    an independent bilinear sampler; outside the image, the bare table (value 0, full weight)."""
    cos, sin = np.cos(params[0]), np.sin(params[0])
    x = cos * offsets[:, 0] - sin * offsets[:, 1] + params[1]
    y = sin * offsets[:, 0] + cos * offsets[:, 1] + params[2]
    h, w = present.shape
    inside = (x >= 0) & (x <= w - 1) & (y >= 0) & (y <= h - 1)

    def sample(channel):
        return ndimage.map_coordinates(channel, [y, x], order=1, mode="nearest")

    weight = np.where(inside, sample(present), 1.0)
    values = np.stack([sample(image[..., c]) for c in range(image.shape[-1])], -1)
    values = np.where(inside[:, None], values, 0.0)
    return (weight[:, None] * (values - template)).ravel()


def _numpy_costs(poses, rgb, present, flat, offsets) -> np.ndarray:
    """``(T, K)`` float64 numpy cost ``0.5 sum r^2`` of each problem at ``poses (T, K, 3)``."""
    poses = np.asarray(poses, np.float64)
    return np.array([[0.5 * np.sum(numpy_residual(pose, rgb, present, flat[t], offsets) ** 2)
                      for pose in poses[t]] for t in range(len(flat))])  # fmt: skip


def _time_ours(rgb, missing, templates, centroids, coarse_to_fine: bool, repeats: int,
               threads: int | None = None):  # fmt: skip
    """(first call s, best of ``repeats`` s, Registration) of one jaxpose strategy."""

    def ours():
        return jaxpose_register(rgb, missing, templates, centroids,
                                coarse_to_fine=coarse_to_fine, threads=threads)  # fmt: skip

    t0 = time.perf_counter()
    result = jax.block_until_ready(ours())
    first_s = time.perf_counter() - t0
    return first_s, best_time(ours, repeats=repeats, warmup=False), result


def _pose_errors(result) -> list[tuple[float, float]]:
    """(degrees, px) error of the true sub-parts' poses at their own segments."""
    poses = (np.asarray(result.pose[0, 0], np.float64), np.asarray(result.pose[1, 1], np.float64))
    return [
        (np.degrees(abs((p[0] - q[0] + np.pi) % (2 * np.pi) - np.pi)),
         float(np.linalg.norm(p[1:] - q[1:])))
        for p, q in zip(poses, TRUE_POSES, strict=True)
    ]  # fmt: skip


def run(quick: bool = False) -> dict:
    """Time jaxpose (both strategies) and scipy TRF on one frame's registration problems.

    The top-level fields are the strategy of sec. 5.3.2 (every start at full resolution,
    ``coarse_to_fine=False``), which solves exactly scipy's problems; ``coarse_to_fine`` holds
    the same fields for the default strategy of ``jaxpose.assembly.registration`` (coarse
    level first, :data:`~jaxpose.assembly.registration.REFINE_STARTS` refined), whose best
    costs can be lower or higher than scipy's from the same starts.
    """
    rgb, _, missing, centroids = make_frame()
    parts = [boxes_from_layout(p) for hyp in hypotheses(quick) for p in hyp]
    size = template_size_px(parts)
    templates = render_parts(parts, size, "rgb")
    repeats = 1 if quick else 3
    bar = tqdm(total=4, desc="assembly/registration", leave=False)
    runs = {}
    for coarse_to_fine in (False, True):
        runs[coarse_to_fine] = _time_ours(rgb, missing, templates, centroids, coarse_to_fine,
                                          repeats)  # fmt: skip
        bar.update()
    _, one_call_s, one_call = _time_ours(rgb, missing, templates, centroids, False, repeats,
                                         threads=1)  # fmt: skip
    if any(not np.array_equal(a, b) for a, b in zip(one_call, runs[False][2], strict=True)):
        raise AssertionError("register: threads=1 and the default threads disagree")
    bar.update()

    present = (~missing).astype(np.float64)
    offsets = np.asarray(template_offsets(size), np.float64)
    flat = np.asarray(templates, np.float64).reshape(len(parts), -1, 3)
    starts = np.asarray(registration_starts(centroids), np.float64)
    scipy_cost = np.zeros((len(parts), len(centroids)))
    t0 = time.perf_counter()
    for t in range(len(parts)):
        args = (rgb, present, flat[t], offsets)
        for k in range(len(centroids)):
            fits = [least_squares(numpy_residual, s, method="trf", args=args) for s in starts[k]]
            scipy_cost[t, k] = min(fit.cost for fit in fits)
    scipy_s = time.perf_counter() - t0
    bar.update()
    bar.close()

    def fields(first_s, seconds, result):
        ours_cost = _numpy_costs(result.pose, rgb, present, flat, offsets)
        return {
            "jaxpose_s": seconds,
            "jaxpose_compile_s": first_s - seconds,
            "speedup_vs_scipy": ratio(scipy_s, seconds),
            "cost_ratio": float(np.max(ours_cost / scipy_cost)),
            "cost_ratio_min": float(np.min(ours_cost / scipy_cost)),
            "cost_ratio_total": float(ours_cost.sum() / scipy_cost.sum()),
            "jaxpose_steps_max": int(np.max(result.num_steps)),
            "true_pose_errors_deg_px": _pose_errors(result),
        }

    coarse = fields(*runs[True])
    coarse["coarse_steps_max"] = int(np.max(runs[True][2].coarse_steps))
    return {
        "jaxpose_threads": available_cores(),
        "jaxpose_one_call_s": one_call_s,
        "one_call_speedup_vs_scipy": ratio(scipy_s, one_call_s),
        "num_problems": int(len(parts) * len(centroids)),
        "num_starts": int(starts.shape[1]),
        "template_px": size,
        "scipy_trf_s": scipy_s,
        **fields(*runs[False]),
        "coarse_to_fine": coarse,
    }
