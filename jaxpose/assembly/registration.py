"""Multi-start template registration of paper 003 (sec. 5.3.2, eq. 7).

Each template (:mod:`jaxpose.assembly.residuals`) is registered to the image by minimising the
residual of eq. 7 over a planar rigid motion ``(theta [rad], tx [px], ty [px])`` from many
starts; :func:`register` returns the best pose and SSE of every (template, segment) problem.

**Starts and batching (sec. 5.3.2).** Every template is registered from every segment
centroid with 25 rotations uniformly spaced on the circle; every (template, segment) pair is an
independent 25-start problem, solved by compiled loops over the pairs of
:func:`jaxpose.core.lsq.multistart_least_squares` (Levenberg-Marquardt on optimistix; the paper
used scipy's TRF) with the starts of each pair vmapped: one program per template grid size for
the coarse level below and one per grid (and model kind) for full resolution. On a multi-core
CPU the program runs once per pair, the pairs spread over host threads (:func:`register`'s
``threads``), since one call's loop runs on one core at a time. Sub-parts repeat
across a frame's hypotheses, so the scorer registers each distinct one once, on a grid sized
for it alone (:func:`jaxpose.assembly.residuals.grid_size_px`, from the fixed
:data:`~jaxpose.assembly.residuals.GRID_LADDER`: shapes recur from frame to frame), and the
distinct sub-parts of one grid size together.

**Coarse to fine (a deviation for speed).** All starts of a problem first run on a 2 x 2
block-mean image pyramid level (the image weighted by its present pixels, the present weights
and the template each halved, ``x_coarse = (x - 1/2) / 2``), a quarter of the pixels; the
:data:`REFINE_STARTS` lowest-cost coarse solutions then continue on the full-resolution residual
of eq. 7, and the best of those is the registration. The coarse level smooths away shallow
local minima, but may rank the full-resolution winner's basin below the kept starts; the
measured trade-off is in ``docs/benchmarks/assembly.md``.

**Parallax (an extension).** Eq. 7's single rigid motion is exact only for faces at one
height; given the camera's principal point (``principal_point``), multi-level sub-parts are
registered at full resolution with each height layer moved by its own parallax
(:mod:`jaxpose.assembly.parallax`) on grids widened for the layer shifts
(:func:`jaxpose.assembly.residuals.grid_size_px`; the coarse level keeps the canonical templates
on the usual grids). It ranks the true state of a tall tower far off the optical axis above the
top-brick-one-stud-off states, which the single rigid motion does not
(``tests/assembly/test_parallax.py``). The refinement alternates between compositing the layers
at the current pose into one template and solving eq. 7 with it (:data:`PARALLAX_PASSES`
passes, :func:`_refine_layered`), reaching a minimum of the exact layered residual (same test
file) at a fraction of the cost of the layered residual in every step.

Public API: ``NUM_ROTATIONS``, ``REFINE_STARTS``, ``PARALLAX_PASSES``, ``SOLVER_OPTIONS``,
``COARSE_TO_FINE_OPTIONS``, ``registration_starts``, ``Registration``,
``register``.
"""

from __future__ import annotations

from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float, Int

from jaxpose._checks import check_array, check_int, host_values, is_concrete
from jaxpose._threads import available_cores, map_calls
from jaxpose.assembly.parallax import (
    ParallaxLayers,
    check_layers,
    parallax_model,
)
from jaxpose.assembly.residuals import _sample, layered_residuals, template_offsets, warp_residuals
from jaxpose.core.lsq import EarlyExit, multistart_least_squares

__all__ = [
    "NUM_ROTATIONS",
    "REFINE_STARTS",
    "PARALLAX_PASSES",
    "SOLVER_OPTIONS",
    "COARSE_TO_FINE_OPTIONS",
    "registration_starts",
    "Registration",
    "register",
]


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
equations, no box active), faster here than optimistix's ``LevenbergMarquardt``
(``benchmarks/assembly/registration.py``). Patience 10: a shorter one stops the best start of a
problem whose Gauss-Newton steps are short (sharp template edges) on a plateau above scipy's
minimum. The step budget and rule 3's margin let a slow start that creeps along above the best
converged cost before dropping below it finish; rule 3 compares with the best start's current
cost from step 25 on (``wait_for_best=False``), so the starts far above it stop early.
``lanes`` halves the batch as starts finish, so the few long runs cost little (the same
results). The measurements behind these choices are in ``docs/benchmarks/assembly.md``."""
COARSE_TO_FINE_OPTIONS: dict[str, Any] = {
    **SOLVER_OPTIONS,
    "max_steps": 100,
    "early_exit": EarlyExit(patience=10, margin=0.1),
    "lanes": (4,),
}
"""Options of both pyramid levels of the coarse-to-fine search (module docstring): a tighter
budget, since the coarse level ranks the starts and only the best few are refined. One lane
stage: each stage is another compiled copy of the solver step, and with the short budget the
narrower ones save no run time while compiling more."""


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
        principal_point = check_array("principal_point", principal_point, (2,)).astype(image.dtype)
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
