"""Template registration and hypothesis scores of paper 003 (sec. 4.1.1 eq. 2, 4.2.2 eq. 7, 5.3).

**Residual (eq. 7).** A sub-part's template ``T`` (:func:`jaxpose.render.render_template`, in
its canonical pose: ``theta = 0``, footprint centroid at the centre of an ``S x S`` grid) is
placed in the image ``I`` by a planar rigid motion ``(theta, tx, ty)`` in pixel coordinates:
the template pixel at offset ``u`` from the grid centre lands on image pixel
``x = R(theta) u + tau``. The residual of template pixel ``u`` and channel ``c`` is

    r(u, c) = w(x) (I(x, c) - T(u, c)),

with ``I`` sampled bilinearly (``jaxpose.kernels.bilinear``) and ``w(x)`` the bilinearly
sampled indicator of *present* pixels: pixels classified as hands are missing data (sec.
5.3.2). The pre-processed image is zero on the background (sec. 5.2), as is the template around
the blocks, so block pixels of the image that the template leaves uncovered count against it.
Samples outside the image are bare table (``I = 0``, ``w = 1``): the overhead camera frames the
work surface (sec. 5.1.1), so an assembly lies in view, and a template slid off the image pays
for its blocks there as on the empty table. (With those samples missing instead, a sub-part
that the frame does not show could hide off the image for free: on the child set a removed
two-block sub-part was kept, parked past the top edge.) RGB is in [0, 1]; depth is the height
above the table in mm (0 on the background).

**Starts and batching (sec. 5.3.2).** Every template is registered from every segment
centroid with 25 rotations uniformly spaced on the circle; every (template, segment) pair is an
independent 25-start problem, solved by compiled loops over the pairs of
:func:`jaxpose.core.lsq.multistart_least_squares` (Levenberg-Marquardt on optimistix; the paper
used scipy's TRF) with the starts of each pair vmapped: one program per template grid size for
the coarse level below and one per grid (and model kind) for full resolution. On a multi-core
CPU the program runs once per pair, the pairs spread over host threads (:func:`register`'s
``threads``), since one call's loop runs on one core at a time. Sub-parts repeat
across a frame's hypotheses, so the scorer registers each distinct one once, on a grid sized
for it alone (:func:`grid_size_px`, from the fixed :data:`GRID_LADDER`: shapes recur from frame
to frame), and the distinct sub-parts of one grid size together.

**Coarse to fine (a deviation for speed).** All starts of a problem first run on a 2 x 2
block-mean image pyramid level (the image weighted by its present pixels, the present weights
and the template each halved, ``x_coarse = (x - 1/2) / 2``), a quarter of the pixels; the
:data:`REFINE_STARTS` lowest-cost coarse solutions then continue on the full-resolution residual
of eq. 7 above, and the best of those is the registration. Measured on 24 keyframes of the
test world (RGB and depth, 456 (sub-part, segment) problems, 25 rotations): 5.4x faster per
frame than running all 25 starts at full resolution, with the best SSE lower (by more than
0.1%) in 48% of the problems, since the coarse level smooths away shallow local minima, and
higher in 12.5% (the full-resolution winner's basin ranked below the kept ones on the coarse
level).

**Parallax (an extension).** Eq. 7's single rigid motion is exact only for faces at one
height; given the camera's principal point (``principal_point``), multi-level sub-parts are
registered at full resolution with each height layer moved by its own parallax
(:mod:`jaxpose.assembly.parallax`) on grids widened for the layer shifts (:func:`grid_size_px`;
the coarse level keeps the canonical templates on the usual grids).
On the test world's four-level tower 190-330 mm off the optical axis this ranks the true state
above the top-brick-one-stud-off states in RGB and depth, which the single rigid motion does not
(``tests/assembly/test_parallax.py``). The refinement alternates between compositing the
layers at the current pose into one template and solving eq. 7 with it
(:data:`PARALLAX_PASSES` passes, :func:`_refine_layered`); the pose it reaches is a minimum of
the exact layered residual to within 0.3% of its SSE (same test file). On the wider grids,
registering five tower hypotheses on one segment takes 0.44 s against 0.20 s for eq. 7 alone
(the exact layered residual in every step took 2.3 s).

**Scores (eq. 2).** With ``sigma^2`` = 1 (RGB) or 100 (depth) (sec. 5.3.1) and ``N`` the
present pixel-channels of the whole image, a hypothesis whose sub-parts are pasted at their
registered poses (overlaps and occlusions between sub-parts ignored, sec. 4.1.1) has

    log P(I | p*, s) = -(E_0 - sum_c G_c) / (2 sigma^2) - N/2 log(2 pi sigma^2),

where ``E_0 = sum_present I^2`` is the SSE of the empty scene (all background) and
``G_c = SSE_c(zero template) - SSE_c(T_c)`` the SSE the template of sub-part ``c`` removes at
its pose (both over its grid). So hypotheses with any number of sub-parts, the empty state
included (``G = 0``), are scored on the same pixels. The combined RGB-D score is the sum of the
two modalities' log-probabilities, each registered separately (sec. 5.3.2).

**Every sub-part is somewhere.** Eq. 2 renders the template of the *whole* state, so each
sub-part has a pose in the image, and the placements of a hypothesis' sub-parts are chosen
together (:func:`jaxpose.assembly.placement.best_placement`, the Hungarian assignment of sec.
5.3.2 without collisions between sub-parts) over a segment classified as blocks (registered
from its centroid), an *occluder* (a region classified as hands, registered from its centroid,
the gain capped at 0: a hidden sub-part explains no visible pixel, and pays for the part of its
template that sticks out onto the table or off the image) or the bare table (``G_c = -sum
T_c^2``, the template on the empty background). So a state cannot claim a sub-part that the
frame shows nowhere for free, nor explain a frame's pixels twice: with more sub-parts than
segments, the extra ones must fit under the hands or pay their whole template energy (the empty
table is present data). Each distinct sub-part is registered from every segment centroid, and
from an occluder's only when a placement needs it (the cap bounds it before).

Public API: ``SIGMA2``, ``NUM_ROTATIONS``, ``REFINE_STARTS``, ``PARALLAX_PASSES``,
``SOLVER_OPTIONS``, ``COARSE_TO_FINE_OPTIONS``, ``template_size_px``, ``GRID_LADDER``,
``grid_size_px``, ``render_parts``, ``template_offsets``, ``registration_starts``,
``warp_residuals``, ``layered_residuals``, ``Registration``, ``register``,
``HypothesisScores``, ``score_hypotheses``.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxpose._checks import check_array, check_choice, check_int, host_values, is_concrete
from jaxpose._programs import drop_programs_near_map_limit
from jaxpose._threads import available_cores, map_calls
from jaxpose.assembly.boxes import BlockBoxes, footprint_centroid_px
from jaxpose.assembly.parallax import (
    ParallaxLayers,
    check_layers,
    layer_heights,
    parallax_margin_px,
    parallax_model,
    render_layers,
)
from jaxpose.assembly.placement import best_placement
from jaxpose.assembly.rig import CAMERA_HEIGHT_MM, FOCAL_PX
from jaxpose.core.lsq import EarlyExit, multistart_least_squares
from jaxpose.kernels.bilinear import bilinear_sample
from jaxpose.render.templates import render_template

__all__ = [
    "SIGMA2",
    "NUM_ROTATIONS",
    "REFINE_STARTS",
    "PARALLAX_PASSES",
    "SOLVER_OPTIONS",
    "COARSE_TO_FINE_OPTIONS",
    "template_size_px",
    "GRID_LADDER",
    "grid_size_px",
    "render_parts",
    "template_offsets",
    "registration_starts",
    "warp_residuals",
    "layered_residuals",
    "Registration",
    "register",
    "HypothesisScores",
    "score_hypotheses",
]

SIGMA2: dict[str, float] = {"rgb": 1.0, "depth": 100.0}
"""Observation variances of eq. 2 (sec. 5.3.1): RGB in [0, 1], depth in mm."""
NUM_ROTATIONS = 25
"""Rotation starts per segment centroid (sec. 5.3.2)."""
REFINE_STARTS = 4
"""Starts refined at full resolution after the coarse level (module docstring)."""
PARALLAX_PASSES = 2
"""Composite-then-solve passes of the layered refinement (``parallax``, :func:`register`)."""
SOLVER_OPTIONS: dict[str, Any] = {
    "rtol": 1e-4,
    "atol": 1e-4,
    "max_steps": 300,
    "early_exit": EarlyExit(patience=10, min_steps=25, margin=1.0, wait_for_best=False),
    "lanes": (16, 8, 4, 2, 1),
    "lower": -np.inf,
    "upper": np.inf,
}
"""Options of :func:`multistart_least_squares` for the search of sec. 5.3.2 (every start at
full resolution, ``coarse_to_fine=False``), meant to find scipy ``trf``'s minima from the same
starts. Tolerances are in the problem's units (px, rad, intensities). The infinite box selects
core.lsq's own trust-region Levenberg-Marquardt (scipy ``trf``'s radius rules, 3 x 3 normal
equations, no box active), about 4x faster per frame on CPU than optimistix's
``LevenbergMarquardt`` here (``benchmarks/assembly/registration.py``). Patience 10: with 5, the
best start of a problem whose Gauss-Newton steps are short (sharp template edges) stopped on a
plateau 0.1% above scipy's minimum. Step budget and rule 3: on the benchmark frame the winning
start of one problem (a wrong hypothesis's template on a segment) creeps along for 80 steps at
1.5x the best converged cost, then drops below it and converges after about 300 steps (scipy:
217 evaluations); ``max_steps = 100`` or ``margin = 0.1`` leave that problem 25% above scipy's
minimum, 300 and 1.0 put every problem within 1e-4 of it. Rule 3 compares with the best start's
current cost from step 25 on (``wait_for_best=False``): the starts more than twice above it
stop there instead of when the best start converges, 1.2x faster on the benchmark frame with
the same costs; from step 10 the creeping start above is still more than twice the running
best and is lost (1.001 above scipy). ``lanes`` halves the batch as starts finish, so the few
long runs cost little (the same results)."""
COARSE_TO_FINE_OPTIONS: dict[str, Any] = {
    **SOLVER_OPTIONS,
    "max_steps": 100,
    "early_exit": EarlyExit(patience=10, margin=0.1),
    "lanes": (4,),
}
"""Options of both pyramid levels of the coarse-to-fine search (module docstring): a tighter
budget, since the coarse level ranks the starts and only the best few are refined. One lane
stage: each stage is another compiled copy of the solver step, and with the short budget the
narrower ones save no run time. On the benchmark frame (25 rotations) the first call, compiles
included, took 7.7-8.9 s instead of 20-25 s with the full search's lanes, and the repeated
call 0.37-0.39 s against 0.34-0.44 s, with the same poses and costs."""


def template_size_px(
    parts: Sequence[BlockBoxes],
    *,
    margin_px: int = 4,
    multiple: int = 8,
    focal_px: float = FOCAL_PX,
    camera_height_mm: float = CAMERA_HEIGHT_MM,
) -> int:
    """Side ``S`` of a square grid that holds every part's template at any rotation.

    Twice the largest distance of a face corner from its part's footprint centroid, plus
    ``margin_px`` on each side, rounded up to a multiple of ``multiple`` (fewer distinct shapes,
    fewer compilations).
    """
    if not parts:
        raise ValueError("parts: expected at least one BlockBoxes")
    check_int("margin_px", margin_px, minimum=0)
    check_int("multiple", multiple, minimum=1)
    radius = 0.0
    for boxes in parts:
        centre = np.asarray(
            footprint_centroid_px(boxes, focal_px=focal_px, camera_height_mm=camera_height_mm)
        )
        s = focal_px / (camera_height_mm - np.asarray(boxes.top_mm))
        reach = np.hypot(*np.asarray(boxes.half_size_mm).T) * s
        uv = np.asarray(boxes.centre_mm) * np.array([1.0, -1.0]) * s[:, None]
        dist = np.linalg.norm(uv - centre, axis=1) + reach
        radius = max(radius, float(np.max(dist[np.asarray(boxes.present)])))
    size = 2 * (int(np.ceil(radius)) + margin_px) + 1
    return int(-(-size // multiple) * multiple)


GRID_LADDER = (24, 32, 48, 64, 96, 128, 192, 256)
"""Template grid sides (px) of :func:`grid_size_px`: few sizes, so the scorer's buckets (and
their compiled shapes) recur from frame to frame."""


def grid_size_px(boxes: BlockBoxes, reach_px: float = 0.0) -> int:
    """The smallest :data:`GRID_LADDER` side that holds ``boxes``' template at any rotation
    (:func:`template_size_px`), with room for the parallax shifts of its layers when the
    template origin may lie up to ``reach_px`` from the principal point
    (:func:`jaxpose.assembly.parallax.parallax_margin_px`; 0: no parallax); beyond the ladder,
    that size rounded up to a multiple of 64.

    The grid of a sub-part depends on the sub-part (and the camera) alone, so its registration
    (and every hypothesis score built from it) does not depend on which other hypotheses are
    scored.
    """
    if not isinstance(boxes, BlockBoxes):
        raise ValueError(f"boxes: expected a BlockBoxes, got {type(boxes).__name__}")
    size = template_size_px([boxes], margin_px=4 + parallax_margin_px(boxes, reach_px))
    return next((s for s in GRID_LADDER if s >= size), -(-size // 64) * 64)


def render_parts(parts: Sequence[BlockBoxes], size: int, modality: str) -> Float[Array, "T S S C"]:
    """The canonical templates of ``parts`` on ``size x size`` grids, stacked.

    ``modality`` ``"rgb"`` gives ``C = 3`` colours in [0, 1], ``"depth"`` ``C = 1`` heights in
    mm (:class:`jaxpose.render.Template`).
    """
    check_choice("modality", modality, ("rgb", "depth"))
    size = check_int("size", size, minimum=1)
    if not parts:
        raise ValueError("parts: expected at least one BlockBoxes")
    out = []
    for boxes in parts:
        t = render_template(
            boxes,
            (size, size),
            focal_px=FOCAL_PX,
            camera_height_mm=CAMERA_HEIGHT_MM,
            origin_px=footprint_centroid_px(boxes),
        )
        out.append(t.rgb if modality == "rgb" else t.depth[..., None])
    return jnp.stack(out)


def template_offsets(size: int) -> Float[Array, "S2 2"]:
    """``(size * size, 2)`` offsets ``(u, v)`` of the grid's pixels from its centre, row-major."""
    size = check_int("size", size, minimum=1)
    c = (size - 1) / 2
    rows, cols = jnp.mgrid[0:size, 0:size]
    return jnp.stack([cols.ravel() - c, rows.ravel() - c], -1).astype(float)


def registration_starts(
    centroids: Float[Array, "K 2"], num_rotations: int = NUM_ROTATIONS
) -> Float[Array, "K R 3"]:
    """Starts ``(theta, tx, ty)``: ``theta = 2 pi j / R`` at every centroid ``(x, y)`` px."""
    centroids = check_array("centroids", centroids, (None, 2))
    num_rotations = check_int("num_rotations", num_rotations, minimum=1)
    angles = 2 * jnp.pi * jnp.arange(num_rotations) / num_rotations
    k = centroids.shape[0]
    return jnp.concatenate(
        [
            jnp.broadcast_to(angles[None, :, None], (k, num_rotations, 1)),
            jnp.broadcast_to(centroids[:, None], (k, num_rotations, 2)),
        ],
        -1,
    )


def _sample(pose, image, present, offsets):
    """Image values ``(S2, C)`` and present weights ``(S2,)`` at ``R(theta) u + tau``; outside
    the image, the bare table (value 0, present: module docstring)."""
    cos, sin = jnp.cos(pose[0]), jnp.sin(pose[0])
    x = cos * offsets[:, 0] - sin * offsets[:, 1] + pose[1]
    y = sin * offsets[:, 0] + cos * offsets[:, 1] + pose[2]
    coords = jnp.stack([x, y], -1)
    values, inside = bilinear_sample(image, coords)
    weight, _ = bilinear_sample(present, coords)
    return jnp.where(inside[:, None], values, 0.0), jnp.where(inside, weight, 1.0)


def warp_residuals(pose: Float[Array, 3], args: tuple) -> Float[Array, " S2C"]:
    """Residuals of eq. 7 (module docstring), flattened ``(S * S * C,)``.

    Args:
        pose: ``(theta [rad], tx [px], ty [px])``.
        args: ``(image (H, W, C), present (H, W) float in [0, 1], template (S*S, C),
            offsets (S*S, 2))`` (:func:`template_offsets`).
    """
    image, present, template, offsets = args
    values, weight = _sample(pose, image, present, offsets)
    return (weight[:, None] * (values - template)).ravel()


def layered_residuals(pose: Float[Array, 3], args: tuple) -> Float[Array, " S2C"]:
    """Residuals ``w(x) (I(x) - M(u))`` of eq. 7 with the layered parallax model ``M``
    (:func:`jaxpose.assembly.parallax.parallax_model`) in place of the template, flattened.

    Args:
        pose: ``(theta [rad], tx [px], ty [px])``, ``tau`` at the reference height.
        args: ``(image (H, W, C), present (H, W) float, layers (L, S, S, C + 1),
            factors (L,), origin (2,), principal_point (2,) (x, y) px, offsets (S*S, 2))``.
    """
    image, present, layers, factors, origin, principal, offsets = args
    values, weight = _sample(pose, image, present, offsets)
    model = parallax_model(pose, layers, factors, origin, principal, offsets)
    return (weight[:, None] * (values - model)).ravel()


class Registration(NamedTuple):
    """Best poses and SSEs of every (template, segment) pair.

    Attributes:
        pose: ``(T, K, 3)`` best ``(theta, tx, ty)`` of template ``t`` started at segment ``k``.
        sse: ``(T, K)`` ``sum r^2`` of eq. 7 at ``pose`` (twice the least-squares cost).
        sse_zero: ``(T, K)`` the same sum with a zero template (background only) at ``pose``;
            ``sse_zero - sse`` is the gain ``G`` of the module docstring.
        num_steps: ``(T, K, M)`` full-resolution solver steps of each start run there: all
            ``M = R`` starts, or with the coarse level the ``M = min(R, REFINE_STARTS)``
            refined ones (with ``parallax``: summed over the passes).
        coarse_steps: ``(T, K, R)`` coarse-level steps of every start (0 without it).
    """

    pose: Float[Array, "T K 3"]
    sse: Float[Array, "T K"]
    sse_zero: Float[Array, "T K"]
    num_steps: Int[Array, "T K M"]
    coarse_steps: Int[Array, "T K R"]


def _capacity(n: int) -> int:
    """``n`` rounded up to a power of two: few distinct compiled shapes across frames."""
    return 1 << max(n - 1, 0).bit_length()


def _halve(x: Float[Array, "N H W *C"]) -> Float[Array, "N H2 W2 *C"]:
    """2 x 2 block means over axes 1-2 (odd sizes padded with one zero row / column)."""
    pad = [(0, 0), (0, x.shape[1] % 2), (0, x.shape[2] % 2)] + [(0, 0)] * (x.ndim - 3)
    x = jnp.pad(x, pad)
    n, h, w = x.shape[0], x.shape[1] // 2, x.shape[2] // 2
    return x.reshape(n, h, 2, w, 2, *x.shape[3:]).mean((2, 4))


def _coarse_level(image, present, templates):
    """The coarse pyramid level: ``(image, present, templates, offsets)`` halved.

    The image is the block mean of its present pixels (0 where none is present), so missing
    (hand) pixels do not darken it; the present weight is the share of present pixels.
    """
    size = round(templates.shape[1] ** 0.5)
    weight = _halve(present[None])[0]
    total = _halve((image * present[..., None])[None])[0]
    coarse = total / jnp.maximum(weight, 1e-6)[..., None]
    grids = templates.reshape(templates.shape[0], size, size, -1)
    halved = _halve(grids).reshape(templates.shape[0], -1, templates.shape[2])
    return coarse, weight, halved, template_offsets(size // 2)


_TO_COARSE = (np.array([1.0, 0.5, 0.5]), np.array([0.0, -0.25, -0.25]))
"""Pose map ``(scale, shift)`` to the coarse level: ``x_coarse = (x - 1/2) / 2``."""


def _each_problem(solve, size: int, count):
    """``solve(p)`` (a tuple of arrays) for ``p < count`` stacked into rows of ``size``-row
    outputs (rows from ``count`` on stay zero), one problem after the other in a loop with the
    traced trip count ``count``: a vmapped batch of problems steps until the slowest start of
    *all* of them has stopped (computing every finished one meanwhile), whereas here each
    problem stops with its own slowest start, measured 2.4x faster per frame on CPU."""
    shapes = jax.eval_shape(solve, jnp.zeros((), jnp.int32))
    out = tuple(jnp.zeros((size, *a.shape), a.dtype) for a in shapes)

    def body(p, out):
        return tuple(o.at[p].set(v) for o, v in zip(out, solve(p), strict=True))

    return jax.lax.fori_loop(0, count, body, out)


@jax.jit
def _coarse_search(image, present, templates, starts, template_of, start_of, count):
    """The coarse level of problems ``(templates[template_of[p]], starts[start_of[p]])``,
    ``p < count``: their :data:`REFINE_STARTS` best starts, mapped back to full resolution,
    ``(P, M, 3)``, and the ``(P, R)`` coarse steps of every start.

    The problems loop (:func:`_each_problem`; padding rows of the index arrays cost nothing),
    each problem's R starts vmapped. One program per template grid side (and image shape),
    whichever full-resolution model (:func:`_solve_full`) follows it.
    """
    keep = min(REFINE_STARTS, starts.shape[1])
    coarse_image, coarse_present, coarse_templates, coarse_offsets = _coarse_level(
        image, present, templates
    )
    scale, shift = _TO_COARSE

    def solve(p):
        args = (coarse_image, coarse_present, coarse_templates[template_of[p]], coarse_offsets)
        coarse = multistart_least_squares(
            warp_residuals, starts[start_of[p]] * scale + shift, args, **COARSE_TO_FINE_OPTIONS
        )
        _, best = jax.lax.top_k(-coarse.cost, keep)
        return (coarse.value[best] - shift) / scale, coarse.num_steps

    return _each_problem(solve, template_of.shape[0], count)


@partial(jax.jit, static_argnames="coarse_to_fine")
def _solve_full(image, present, model, offsets, starts, template_of, count, coarse_to_fine,
                principal):  # fmt: skip
    """The full-resolution solves of problems ``p < count``: starts ``starts[p]`` ``(M, 3)``,
    template ``model[template_of[p]]``; returns their best poses, SSEs, zero-template SSEs and
    ``(P, M)`` steps.

    ``model`` is either the ``(T, S*S, C)`` canonical templates (eq. 7) or their
    :class:`~jaxpose.assembly.parallax.ParallaxLayers` (:func:`_refine_layered` about the
    principal point ``principal``), on the grid of ``offsets``; problems loop
    (:func:`_each_problem`). With ``coarse_to_fine`` the starts are the coarse level's best and
    take its options (:data:`COARSE_TO_FINE_OPTIONS`), else :data:`SOLVER_OPTIONS`. One
    program per grid side, model kind (and, with layers, layer count): the coarse level's grid
    is not part of it.
    """
    options = COARSE_TO_FINE_OPTIONS if coarse_to_fine else SOLVER_OPTIONS

    def solve(p):
        t = template_of[p]
        if isinstance(model, ParallaxLayers):
            layer_args = (*(a[t] for a in model), principal, offsets)
            pose, sse, steps = _refine_layered(image, present, layer_args, starts[p], options)
        else:
            res = multistart_least_squares(
                warp_residuals, starts[p], (image, present, model[t], offsets), **options
            )
            pose, sse, steps = res.best_value, 2 * res.best_cost, res.num_steps
        values, weight = _sample(pose, image, present, offsets)
        return pose, sse, jnp.sum(weight[:, None] ** 2 * values**2), steps

    return _each_problem(solve, starts.shape[0], count)


def _register_pairs(image, present, templates, offsets, starts, template_of, start_of, count,
                    coarse_to_fine, parallax, principal):  # fmt: skip
    """The problems ``(templates[template_of[p]], starts[start_of[p]])`` for ``p < count``:
    ``(pose, sse, sse_zero, num_steps, coarse_steps)``, each with a leading ``P`` axis.

    Two compiled programs, each a loop over the problems: with ``coarse_to_fine`` the coarse
    level (:func:`_coarse_search`, on the canonical templates' grid), then the full-resolution
    solve from its best starts (:func:`_solve_full`; with ``parallax``, the layers on their own
    grid, whose ``offsets`` are given). Split in two, the programs of the two levels do not
    multiply: one coarse program per template grid and one full-resolution program per layer
    grid, instead of one per pair of them.
    """
    if coarse_to_fine:
        full_starts, coarse_steps = _coarse_search(image, present, templates, starts,
                                                   template_of, start_of, count)  # fmt: skip
    else:
        full_starts = starts[start_of]
        coarse_steps = jnp.zeros(full_starts.shape[:2], jnp.int32)
    model = templates if parallax is None else parallax
    full = _solve_full(image, present, model, offsets, full_starts, template_of, count,
                       coarse_to_fine, principal)  # fmt: skip
    return (*full, coarse_steps)


def _refine_layered(image, present, layer_args, starts, options):
    """Refine ``starts`` (M, 3) with the layered model (``layer_args = (layers, factors,
    origin, principal, offsets)``); returns the best pose, its layered SSE and the (M,) steps.

    Each start alternates :data:`PARALLAX_PASSES` times between compositing the layers at its
    current pose into one template (:func:`~jaxpose.assembly.parallax.parallax_model`, held
    fixed) and solving eq. 7 with that template (:func:`warp_residuals`). Within a pass the
    layer shifts ``k_l R^T (tau - c - R o)`` stay those of the pass's first pose; they change
    by ``k_l`` (about 0.1-0.3) times the pose change, so the second pass, starting next to the
    minimum, leaves a sub-pixel error while each step costs one image sample instead of one
    per layer as :func:`layered_residuals` does. The starts are ranked by the exact layered
    SSE at their final poses.
    """
    *_, offsets = layer_args

    def one_pass(_, carry):
        pose, steps = carry
        template = jax.lax.stop_gradient(parallax_model(pose, *layer_args))
        args = (image, present, template, offsets)
        res = multistart_least_squares(warp_residuals, pose[None], args, **options)
        return res.best_value, steps + res.num_steps[0]

    def refine(start):  # a loop, not unrolled: one copy of the solver in the compiled program
        return jax.lax.fori_loop(0, PARALLAX_PASSES, one_pass, (start, jnp.zeros((), jnp.int32)))

    poses, steps = jax.vmap(refine)(starts)
    sse = jax.vmap(lambda q: jnp.sum(layered_residuals(q, (image, present, *layer_args)) ** 2))(
        poses
    )
    best = jnp.argmin(sse)
    return poses[best], sse[best], steps


MIN_LAYER_CAPACITY = 4
"""Layers of a multi-level sub-part are padded to at least this many (:func:`_layer_capacity`):
the test world's tallest sub-parts have four levels, so one compiled program per layer grid
serves all of them. A padded layer (zero weight) costs one sample of the layer grid each time
the layers are composited, a few per start against tens of solver steps."""


def _layer_capacity(n: int) -> int:
    """``n`` layers rounded up to a power of two, at least :data:`MIN_LAYER_CAPACITY`."""
    return max(MIN_LAYER_CAPACITY, _capacity(n))


def _pad_problems(templates, starts, parallax, num_t: int, num_k: int):
    """``templates``, ``starts`` and ``parallax`` padded to ``num_t`` templates, ``num_k``
    segments and :func:`_layer_capacity` layers."""
    templates = jnp.pad(templates, ((0, num_t - templates.shape[0]), (0, 0), (0, 0)))
    if parallax is not None:
        extra_t = num_t - parallax.layers.shape[0]
        num_layers = parallax.layers.shape[1]
        extra = ((0, extra_t), (0, _layer_capacity(num_layers) - num_layers))
        parallax = ParallaxLayers(
            jnp.pad(parallax.layers, extra + ((0, 0),) * 3),
            jnp.pad(parallax.factors, extra),
            jnp.pad(parallax.origin, ((0, extra_t), (0, 0))),
        )
    starts = jnp.pad(starts, ((0, num_k - starts.shape[0]), (0, 0), (0, 0)))
    return templates, starts, parallax


def _register_all(image, present, templates, offsets, starts, problems, coarse_to_fine,
                  parallax, principal, threads) -> Registration:  # fmt: skip
    """The template (T) x segment (K) problems ``problems`` (flat indices ``t K + k``), R
    starts each; the other pairs of the result are NaN (poses, SSEs) with 0 steps.

    One call solves them one after the other, with the template and segment counts padded to
    powers of two (:func:`_capacity`) and the problem list to their product, so frames of
    similar counts share the programs. With ``threads > 1`` and concrete inputs each problem
    is a call of its own on the one template and the one segment it needs (``T = K = 1``: one
    program for every count, fewer programs to compile and keep loaded), and the calls run on
    host threads, each thread taking the next problem when its last one is done
    (``jaxpose._threads.map_calls``)."""
    num_t, num_k = templates.shape[0], starts.shape[0]
    count = len(problems)
    inputs = (image, present, templates, starts, *jax.tree.leaves(parallax), principal)
    if threads > 1 and count > 1 and all(is_concrete(x) for x in inputs):
        # pad the layers once; each call then takes host slices of its template and segment
        padded = jax.tree.map(np.asarray, _pad_problems(templates, starts, parallax, num_t, num_k))
        host_templates, host_starts, host_parallax = padded
        first = np.zeros(1, np.int32)

        def solve_one(p: int) -> tuple[Array, ...]:
            t, k = divmod(int(p), num_k)
            cut = jax.tree.map(lambda a: a[t : t + 1], host_parallax)
            return _register_pairs(image, present, host_templates[t : t + 1], offsets,
                                   host_starts[k : k + 1], first, first, 1, coarse_to_fine, cut,
                                   principal)  # fmt: skip

        rows = map_calls(solve_one, problems, threads)
        out = [np.concatenate([np.asarray(r[i]) for r in rows]) for i in range(len(rows[0]))]
    else:
        cap_t, cap_k = _capacity(num_t), _capacity(num_k)
        padded = _pad_problems(templates, starts, parallax, cap_t, cap_k)
        index = np.full(cap_t * cap_k, problems[-1] if count else 0)  # padding rows: not run
        index[:count] = problems
        template_of, start_of = np.divmod(index, num_k)
        out = _register_pairs(image, present, padded[0], offsets, padded[1],
                              template_of.astype(np.int32), start_of.astype(np.int32), count,
                              coarse_to_fine, padded[2], principal)  # fmt: skip
        out = [field[:count] for field in out]
    if count < num_t * num_k:  # the pairs not solved: NaN poses and SSEs, no steps
        out = [jnp.full((num_t * num_k, *f.shape[1:]), fill, f.dtype).at[problems].set(f)
               for f, fill in zip(out, (np.nan, np.nan, np.nan, 0, 0), strict=True)]  # fmt: skip
    shapes = ((num_t, num_k, 3), (num_t, num_k), (num_t, num_k), (num_t, num_k, -1),
              (num_t, num_k, -1))  # fmt: skip
    return Registration(*(jnp.asarray(f).reshape(s) for f, s in zip(out, shapes, strict=True)))


def _check_image(image: Any, missing: Any) -> tuple[Array, Array]:
    image = check_array("image", image)
    if image.ndim == 2:
        image = image[..., None]
    if image.ndim != 3:
        raise ValueError(f"image: expected shape (H, W) or (H, W, C), got {image.shape}")
    dims = {"H": image.shape[0], "W": image.shape[1]}
    missing = check_array("missing", missing, ("H", "W"), dims=dims, dtype="bool")
    return image, (~missing).astype(image.dtype)


def register(
    image: Float[Array, "H W C"],
    missing: Any,
    templates: Float[Array, "T S S C"],
    centroids: Float[Array, "K 2"],
    *,
    num_rotations: int = NUM_ROTATIONS,
    coarse_to_fine: bool = True,
    parallax: ParallaxLayers | None = None,
    principal_point: Any = None,
    threads: int | None = None,
    pairs: Any = None,
) -> Registration:
    """Register every template from every segment centroid (eq. 7, sec. 5.3.2), compiled.

    Args:
        image: ``(H, W, C)`` (or ``(H, W)``) pre-processed image: RGB in [0, 1] or depth as
            height above the table in mm, zero on the background.
        missing: ``(H, W)`` bool, True where a pixel is missing data (hands, masked regions).
        templates: ``(T, S, S, C)`` canonical templates (:func:`render_parts`), S even.
        centroids: ``(K, 2)`` segment centroids ``(x, y)`` px, the translation starts.
        num_rotations: rotation starts per centroid.
        coarse_to_fine: run the starts on the coarse level first and refine the best
            :data:`REFINE_STARTS` (module docstring); ``False`` runs every start at full
            resolution, as sec. 5.3.2.
        parallax: the templates' height layers (:func:`jaxpose.assembly.parallax.render_layers`,
            on a grid of any side, usually wider for the layer shifts): the full-resolution
            residual then moves each layer by its own parallax (:mod:`jaxpose.assembly.parallax`)
            on that grid, and ``templates`` serve the coarse level only; ``None``: eq. 7's
            single rigid motion.
        principal_point: ``(2,)`` ``(x, y)`` px, required with ``parallax``.
        threads: host threads to solve the (template, segment) problems on (default: every
            core this process may use). With ``threads > 1`` and concrete inputs each problem
            is one call of the compiled programs, taken by whichever thread is free; the
            problems are solved exactly as in one call, so the result is the same.
            ``threads=1``, or inputs traced inside a user's jit or vmap, run them all in one
            call, one after the other. Measured on the registration benchmark's frame (12
            problems, 25 starts, 2 cores, 2026-12-21, several runs): every start at full
            resolution 3.3-4.2 s against 3.95-5.8 s in one call (1.1-1.45x), coarse to fine
            0.37-0.41 s against 0.57-0.67 s.
        pairs: ``(T, K)`` bool (concrete), the (template, centroid) pairs to register;
            ``None``: all of them. The other pairs are not solved: NaN poses and SSEs, 0 steps.
            A pair's result does not depend on which other pairs are solved.

    Returns:
        A :class:`Registration`. Two compiled programs, the coarse level's (keyed by the
        template grid) and the full-resolution solve's (keyed by its grid: the templates', or
        the layers' with ``parallax``, and the padded layer count); template and segment
        counts are padded to powers of two (with threads: one template and one segment per
        call), so a frame with the same ``(H, W, C, S, R)`` and counts in the same
        power-of-two ranges does not trace again.

    Raises:
        ValueError: naming the argument, on wrong shapes, NaN/inf, a non-bool ``missing``,
            non-square or channel-mismatched templates, an odd template side with
            ``coarse_to_fine``, ``num_rotations < 1``, ``parallax`` / ``principal_point``
            missing one another or not matching the templates, ``threads`` not a positive
            integer, or ``pairs`` not a concrete ``(T, K)`` bool array.
    """
    image, present = _check_image(image, missing)
    dims = {"C": image.shape[2]}
    templates = check_array("templates", templates, (None, "S", "S", "C"), dims=dims)
    if not isinstance(coarse_to_fine, bool):
        raise ValueError(f"coarse_to_fine: expected a bool, got {coarse_to_fine!r}")
    if coarse_to_fine and dims["S"] % 2:
        raise ValueError(
            f"templates: expected an even grid side S (the coarse level halves "
            f"it), got S = {dims['S']}"
        )
    if (parallax is None) != (principal_point is None):
        raise ValueError("parallax, principal_point: give both or neither")
    if parallax is not None:
        check_layers(parallax, templates.shape[0], dims["C"])
        principal_point = check_array("principal_point", principal_point, (2,)).astype(
            image.dtype
        )
    threads = available_cores() if threads is None else check_int("threads", threads, minimum=1)
    starts = registration_starts(centroids, num_rotations)
    if pairs is None:
        problems = np.arange(templates.shape[0] * starts.shape[0])
    else:
        shape = (templates.shape[0], starts.shape[0])
        mask = host_values(check_array("pairs", pairs, shape, dtype="bool", allow_empty=True))
        if mask is None:
            raise ValueError("pairs: expected concrete values (the problem list is static)")
        problems = np.flatnonzero(mask)
    offsets = template_offsets(dims["S"] if parallax is None else parallax.layers.shape[2])
    flat = templates.reshape(templates.shape[0], -1, dims["C"])
    return _register_all(image, present, flat, offsets, starts, problems, coarse_to_fine,
                         parallax, principal_point, threads)  # fmt: skip


class HypothesisScores(NamedTuple):
    """Scores of a frame's state hypotheses.

    Attributes:
        log_lik: ``(N_h,)`` log P(I | p*, s) of eq. 2 (module docstring); with
            ``modality="combined"`` the sum of the RGB and depth values.
        segments: per hypothesis, where each sub-part was placed: ``k < K`` the segment
            ``k``, ``K + j`` the occluder ``j``, ``-1`` the bare table.
        poses: per hypothesis, ``(C_h, 3)`` registered ``(theta, tx, ty)`` of each sub-part
            (NaN on the bare table); for ``"combined"``, the RGB poses.
    """

    log_lik: np.ndarray
    segments: list[np.ndarray]
    poses: list[np.ndarray]


def _part_key(boxes: BlockBoxes) -> tuple:
    """A hashable key equal for equal sub-parts (every field's dtype, shape and bytes)."""
    return tuple((a.dtype.str, a.shape, a.tobytes()) for a in map(np.asarray, boxes))


PARALLAX_DRIFT_PX = 16.0
"""How far (px) a registered template origin may end from its segment centroid for the grid
margin of the parallax shifts (:func:`_reach_px`); beyond it the outer layers may be cut."""


def _reach_px(boxes: BlockBoxes, centroids: np.ndarray, principal: np.ndarray) -> float:
    """A bound on ``|tau - c - R o|`` (:mod:`jaxpose.assembly.parallax`) for registrations
    started at ``centroids``: the farthest centroid from the principal point, plus
    :data:`PARALLAX_DRIFT_PX` and the template origin's ``|o|``."""
    origin = np.asarray(footprint_centroid_px(boxes), np.float64)
    farthest = float(np.max(np.linalg.norm(np.asarray(centroids) - principal, axis=1)))
    return farthest + PARALLAX_DRIFT_PX + float(np.linalg.norm(origin))


class _DistinctParts:
    """The distinct sub-parts of a frame's hypotheses, registered on demand from its starts.

    Attributes:
        gain: ``(D, K)`` gains ``G`` of the ``D`` parts registered from the ``K`` starts (NaN
            where not registered yet).
        pose: ``(D, K, 3)`` their registered poses (NaN likewise).
        done: ``(D, K)`` bool, the pairs registered so far.
        energy: ``(D,)`` template energies (the sum of squares of each canonical template,
            :func:`_placements`).

    The parts are grouped by grid size (:func:`grid_size_px`) and rendered once per group;
    each :meth:`register` is one :func:`register` call per group with pairs to solve. With a
    ``principal`` point the layers of multi-level parts move with their parallax, on grids
    wide enough for every start (so a pair's result does not depend on when it is solved).
    """

    def __init__(self, image, missing, parts, starts, modality, options, principal):
        self._frame = (image, missing, starts, options)
        self.gain = np.full((len(parts), len(starts)), np.nan)
        self.pose = np.full((len(parts), len(starts), 3), np.nan)
        self.done = np.zeros((len(parts), len(starts)), bool)
        self._support: dict[int, np.ndarray] = {}  # per part: offsets of its template's pixels
        self.energy = np.zeros(len(parts))
        buckets: dict[tuple[int, int], list[int]] = {}
        for i, boxes in enumerate(parts):
            size = grid_size_px(boxes)
            layered = principal is not None and len(layer_heights(boxes)) > 1 and len(starts) > 0
            wide = grid_size_px(boxes, _reach_px(boxes, starts, principal)) if layered else 0
            buckets.setdefault((size, wide), []).append(i)
        self._groups = []
        for (size, wide), members in sorted(buckets.items()):
            chosen = [parts[i] for i in members]
            templates = render_parts(chosen, size, modality)
            self.energy[members] = np.sum(np.asarray(templates, np.float64) ** 2, axis=(1, 2, 3))
            camera = {}
            if wide:
                camera = {"parallax": render_layers(chosen, wide, modality),
                          "principal_point": principal}  # fmt: skip
            self._groups.append((np.array(members), templates, camera))
            covered = np.asarray(templates).reshape(len(members), size * size, -1).any(-1)
            offsets = np.asarray(template_offsets(size))
            for i, row in zip(members, covered, strict=True):
                self._support[i] = offsets[row]
        self._shape = np.asarray(image).shape[:2]
        self._pixels: dict[tuple[int, int], np.ndarray] = {}

    def register(self, wanted: np.ndarray) -> None:
        """Register the ``(D, K)`` bool ``wanted`` pairs not registered yet."""
        image, missing, starts, options = self._frame
        todo = wanted & ~self.done
        for members, templates, camera in self._groups:
            pairs = todo[members]
            if not pairs.any():
                continue
            drop_programs_near_map_limit()  # long runs over many shape buckets (jaxpose._programs)
            reg = register(image, missing, templates, starts, **options, **camera, pairs=pairs)
            rows, cols = np.nonzero(pairs)
            gain = np.asarray(reg.sse_zero - reg.sse, np.float64)
            self.gain[members[rows], cols] = gain[rows, cols]
            self.pose[members[rows], cols] = np.asarray(reg.pose)[rows, cols]
        self.done |= todo

    def pixels(self, part: int, start: int) -> np.ndarray:
        """Sorted unique codes of the image pixels (rounded, off the image included) that the
        template of ``part`` covers at its registered pose from ``start``."""
        key = (part, start)
        if key not in self._pixels:
            theta, tx, ty = self.pose[part, start]
            u = self._support[part]
            x = np.rint(np.cos(theta) * u[:, 0] - np.sin(theta) * u[:, 1] + tx).astype(np.int64)
            y = np.rint(np.sin(theta) * u[:, 0] + np.cos(theta) * u[:, 1] + ty).astype(np.int64)
            span = 4 * max(self._shape)  # codes stay distinct well past the image
            self._pixels[key] = np.unique((y + span) * 3 * span + (x + span))
        return self._pixels[key]


def _score_modality(image, missing, hypotheses, centroids, occluders, modality, options,
                    principal):  # fmt: skip
    image, present = _check_image(image, missing)
    sigma2 = SIGMA2[modality]
    num = float(np.asarray(present).sum()) * image.shape[2]
    e0 = float(np.sum(np.asarray(present)[..., None] * np.asarray(image) ** 2))
    const = -0.5 * num * np.log(2 * np.pi * sigma2)
    # Sub-parts repeat across states (a lone 2x2 is a sub-part of many): register each once.
    index: dict[tuple, int] = {}
    parts: list[BlockBoxes] = []
    which = []  # per hypothesis: the row in ``parts`` of each sub-part
    for hyp in hypotheses:
        rows = []
        for boxes in hyp:
            key = _part_key(boxes)
            if key not in index:
                index[key] = len(parts)
                parts.append(boxes)
            rows.append(index[key])
        which.append(np.array(rows, int))
    num_k = len(centroids)
    starts = np.concatenate([np.asarray(centroids, np.float64).reshape(-1, 2),
                             np.asarray(occluders, np.float64).reshape(-1, 2)])  # fmt: skip
    distinct = _DistinctParts(image, missing, parts, starts, modality, options, principal)
    on_segments = np.zeros(distinct.done.shape, bool)
    on_segments[:, :num_k] = True
    distinct.register(on_segments)
    # each hypothesis' placement search asks for the occluder gains it needs (placement
    # module); the requests of all searches are registered together, then they resume
    placed: dict[int, tuple[np.ndarray, float]] = {}
    searches = {}
    for h, rows_of in enumerate(which):
        if len(rows_of):
            searches[h] = best_placement(
                lambda rows_of=rows_of: (distinct.gain[rows_of], distinct.done[rows_of]),
                distinct.energy[rows_of],
                num_k,
                lambda c, col, rows_of=rows_of: distinct.pixels(rows_of[c], col),
            )
    while searches:
        wanted = np.zeros(distinct.done.shape, bool)
        for h, search in list(searches.items()):
            try:
                for c, col in next(search):
                    wanted[which[h][c], col] = True
            except StopIteration as finished:
                placed[h] = finished.value
                del searches[h]
        distinct.register(wanted)
    log_lik, segments, poses = [], [], []
    for h, rows_of in enumerate(which):
        seg, total = placed.get(h, (np.full(0, -1), 0.0))
        pose = np.full((len(rows_of), 3), np.nan)
        on = seg >= 0
        pose[on] = distinct.pose[rows_of[on], seg[on]]
        log_lik.append(-(e0 - total) / (2 * sigma2) + const)
        segments.append(seg)
        poses.append(pose)
    return np.array(log_lik), segments, poses


def score_hypotheses(
    hypotheses: Sequence[Sequence[BlockBoxes]],
    centroids: Float[Array, "K 2"],
    missing: Any,
    *,
    rgb: Any = None,
    depth: Any = None,
    modality: str = "rgb",
    num_rotations: int = NUM_ROTATIONS,
    coarse_to_fine: bool = True,
    principal_point: Any = None,
    occluders: Any = None,
) -> HypothesisScores:
    """Score a frame's state hypotheses by registration (sec. 4.2.2) and eq. 2.

    Args:
        hypotheses: per hypothesis, the :class:`BlockBoxes` of each sub-part (an empty
            sequence for the empty state).
        centroids: ``(K, 2)`` centroids ``(x, y)`` px of the segments classified as blocks
            (``K`` may be 0).
        missing: ``(H, W)`` bool mask of missing (hand) pixels.
        rgb: ``(H, W, 3)`` pre-processed colour image in [0, 1] (for ``"rgb"``/``"combined"``).
        depth: ``(H, W)`` height above the table in mm (for ``"depth"``/``"combined"``).
        modality: ``"rgb"``, ``"depth"`` or ``"combined"`` (sum of the two log-probabilities).
        num_rotations: rotation starts per centroid.
        coarse_to_fine: :func:`register`'s option.
        principal_point: ``(2,)`` ``(x, y)`` px of the camera: multi-level sub-parts are then
            registered with the parallax of their layers (:mod:`jaxpose.assembly.parallax`);
            ``None``: eq. 7's single rigid motion for every sub-part.
        occluders: ``(J, 2)`` centroids ``(x, y)`` px of the regions classified as hands,
            where a sub-part may lie hidden (module docstring); ``None``: no such region.

    Returns:
        A :class:`HypothesisScores`. Each distinct sub-part (equal :class:`BlockBoxes`) is
        registered once however many hypotheses share it, on the grid of
        :func:`grid_size_px`; the distinct sub-parts of one grid size are registered in one
        compiled call per modality.

    Raises:
        ValueError: naming the argument, for a missing image of the chosen modality, no
            hypotheses, entries that are not ``BlockBoxes`` or bad images / centroids.
    """
    check_choice("modality", modality, ("rgb", "depth", "combined"))
    if (
        isinstance(hypotheses, str | bytes)
        or not isinstance(hypotheses, Sequence)
        or not (hypotheses)
    ):
        raise ValueError("hypotheses: expected a non-empty sequence of sequences of BlockBoxes")
    for i, hyp in enumerate(hypotheses):
        if not isinstance(hyp, Sequence) or not all(isinstance(b, BlockBoxes) for b in hyp):
            raise ValueError(f"hypotheses[{i}]: expected a sequence of BlockBoxes")
    check_array("centroids", centroids, (None, 2), allow_empty=True)
    if occluders is None:
        occluders = np.zeros((0, 2))
    check_array("occluders", occluders, (None, 2), allow_empty=True)
    used = ("rgb", "depth") if modality == "combined" else (modality,)
    images = {"rgb": rgb, "depth": depth}
    for name in used:
        if images[name] is None:
            raise ValueError(f"{name}: required for modality={modality!r}")
    options = {"num_rotations": num_rotations, "coarse_to_fine": coarse_to_fine}
    principal = None
    if principal_point is not None:
        principal = np.asarray(check_array("principal_point", principal_point, (2,)), np.float64)
    results = [
        _score_modality(images[name], missing, hypotheses, centroids, occluders, name, options,
                        principal)
        for name in used
    ]
    log_lik = sum(r[0] for r in results)
    return HypothesisScores(log_lik, results[0][1], results[0][2])
