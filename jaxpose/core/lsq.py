"""Batched multi-start nonlinear least squares on optimistix, with box bounds and early exit.

Solves ``min_theta 0.5 * ||r(theta, args)||^2`` from ``M`` starting points at once. Unbounded
steps are optimistix's Gauss-Newton-family solvers (``LevenbergMarquardt``, ``GaussNewton``,
``Dogleg``, ``IndirectLevenbergMarquardt``); bounded steps are this module's projected
trust-region Levenberg-Marquardt (below). This module owns the batching over starts, the box
bounds, the stopping rules and the result handling. Users:

* planar template registration, paper 003 section 4.2.2 eq. 7 / section 5.3.2: the rigid motion
  ``(R, tau)`` of a template, ``tau`` initialised at a segment centroid and 25 rotations uniformly
  on the circle as starts;
* joint angles from end-effector targets, paper 002 section 5 eq. 7: Levenberg-Marquardt with
  ``theta_min <= theta <= theta_max``.

Cost convention: ``cost = 0.5 * sum(r ** 2)``, the same as ``scipy.optimize.least_squares``'s
``cost`` and optimistix's objective.

Why a plain ``jax.vmap(optimistix.least_squares)`` over the starts is slow. Under ``vmap`` the
solver's ``while_loop`` keeps running until *every* start has terminated, and each masked step of
a finished start costs a full step. In float32 several starts never meet optimistix's Cauchy
criterion (``|dy| < atol + rtol |y|`` *and* ``|dr_i| < atol + rtol |r_i|`` for every residual):
near the minimum the residuals jitter at rounding level, steps get rejected, the trust region
shrinks and rejected steps never terminate, so the batch runs to ``max_steps``. Starts caught in
a poor local minimum or a flat valley also take long. This module therefore runs the
optimistix ``init``/``step``/``terminate`` protocol in its own batched loop and stops a start
when (documented rule, see :class:`EarlyExit`):

1. optimistix's Cauchy criterion holds (``status == CONVERGED``; bounded: its counterpart
   below), or
2. its cost has not decreased by more than a factor ``(1 - rtol)`` for ``patience`` consecutive
   steps (the cost stopped decreasing, cf. scipy's ``ftol``; ``CONVERGED``), or
3. after ``min_steps`` steps, the best start (lowest cost) has converged and this start's cost
   exceeds ``(1 + margin)`` times the best cost (``DOMINATED``). Levenberg-Marquardt never
   increases a start's cost, so such a start can only still win by descending past the best
   later; ``margin`` and ``min_steps`` bound how aggressive this is and ``early_exit=None``
   switches rules 2-3 off (then only the Cauchy criterion and ``max_steps`` stop a start).
   With ``EarlyExit(wait_for_best=False)`` the best start need not have converged: its cost
   only falls, so a start above ``(1 + margin)`` times its current cost is also above that
   multiple of its final cost, and the dominated starts stop as soon as ``min_steps`` allows
   instead of waiting for the best one to finish,
4. or it runs out of steps (``MAX_STEPS``) or produces non-finite values or a failed linear
   solve (``FAILED``).

The batch stops when every start has stopped. A masked step of a finished start costs as much
as a real one, so with ``lanes`` the last few running starts are gathered into a smaller batch
that goes on alone (the same per-start results at a fraction of the cost of the long tail).

Box bounds (paper 002 eq. 7). optimistix 0.1.0 has no bounded least squares, so bounded
problems take jaxpose's own projected trust-region Levenberg-Marquardt steps (in the same batched
loop with the same stopping rules), working on ``theta`` directly from the start:

* active set: a component on a bound whose steepest-descent direction leaves the box is held
  there; the step solves the damped Gauss-Newton system of the free components,
  ``(J_F^T J_F + mu I) p = -J_F^T r``, with ``mu`` chosen so that ``|p|`` fits a trust-region
  radius (Moré 1978, the method of MINPACK's ``lmder``), by Cholesky of the ``P x P`` normal
  equations (unrolled into vector operations for small ``P``, see :func:`_cholesky`);
* the step is truncated at the first bound an interior component meets, which puts that
  component exactly on the bound; components already on a bound are projected onto it. So at
  most one more component reaches a bound per step: a long Gauss-Newton step cannot jump to a
  corner of the box, which for far inverse-kinematics targets is often a spurious constrained
  minimum;
* acceptance and radius as scipy's ``trf``: accept a step that lowers the cost; shrink the radius
  to a quarter of the step when the gain ratio (actual / Gauss-Newton-predicted decrease) is
  below 0.25, double it when above 0.75 with the step on the radius (Nocedal & Wright 2006,
  algorithm 4.1); the initial radius is ``|theta_0|`` (1 when zero), as scipy's;
* stop (rule 1's counterpart): the untruncated step and the residual change are below
  ``atol + rtol |.|`` in every component. A trial point with non-finite residuals or a failed
  (non-finite) Cholesky is a rejected step, not ``FAILED``.

Starts must lie inside the box (``ValueError`` otherwise); starts on a bound are fine. The
steps are in :mod:`jaxpose.core._bounded_lm`; ``tests/core/test_lsq.py`` checks them against
``scipy.optimize.least_squares(bounds=...)`` in float64 (active components exactly on their
bound).

Gradients. ``best_value`` and ``best_cost`` are differentiable with respect to ``args`` (and
``lower`` / ``upper``) by the implicit function theorem through optimistix's
``ImplicitAdjoint``: the optimality condition is ``grad_theta 0.5 ||r||^2 = 0`` for free
components and ``theta_i = bound_i`` for active ones (on a bound, gradient pointing outwards).
The per-start fields carry no gradient. Needs a non-singular reduced Hessian at the best start.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Sequence
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import lineax as lx
import numpy as np
import optimistix as optx
from jaxtyping import Array, Bool, Float, Int, PyTree

from jaxpose._checks import (
    check_array,
    check_choice,
    check_int,
    check_nonnegative,
    check_positive,
    host_values,
    is_concrete,
)
from jaxpose.core._bounded_lm import bounded_lm_stepper

__all__ = [
    "CONVERGED",
    "DOMINATED",
    "MAX_STEPS",
    "FAILED",
    "SOLVERS",
    "LINEAR_SOLVERS",
    "EarlyExit",
    "DEFAULT_EARLY_EXIT",
    "MultiStartResult",
    "multistart_least_squares",
]

CONVERGED = 0
"""Status: stopped by optimistix's Cauchy criterion or because the cost stopped decreasing."""
DOMINATED = 1
"""Status: stopped early because a converged start was better by more than the margin."""
MAX_STEPS = 2
"""Status: ran out of steps."""
FAILED = 3
"""Status: non-finite iterate or a failed linear solve."""
_RUNNING = -1

SOLVERS: dict[str, Callable[[float, float], optx.AbstractLeastSquaresSolver]] = {
    "lm": optx.LevenbergMarquardt,
    "gauss_newton": optx.GaussNewton,
    "dogleg": optx.Dogleg,
    "indirect_lm": optx.IndirectLevenbergMarquardt,
}
"""Solver names accepted by :func:`multistart_least_squares` and the optimistix class used."""

LINEAR_SOLVERS: dict[str, Callable[[], lx.AbstractLinearSolver]] = {
    "qr": lx.QR,
    "cholesky": lambda: lx.Normal(lx.Cholesky()),
    "svd": lx.SVD,
}
"""Linear solvers for the (damped) Gauss-Newton step: ``"qr"`` factorises the Jacobian (robust,
the optimistix default for LM); ``"cholesky"`` solves the normal equations ``J^T J`` (squares the
condition number; much faster for tall Jacobians with few parameters, e.g. image registration);
``"svd"`` takes the pseudo-inverse (rank-deficient Jacobians)."""


class EarlyExit(NamedTuple):
    """Stopping rules 2 and 3 of the module docstring.

    Attributes:
        patience: stop a start whose cost has not decreased by a factor ``(1 - rtol)`` for this
            many consecutive steps (rule 2).
        min_steps: rule 3 applies only after this many batch steps.
        margin: rule 3 stops starts whose cost exceeds ``(1 + margin) * best_cost``.
        wait_for_best: rule 3 applies only once the best start has converged (default);
            ``False`` compares with the best start's current cost at every step.
    """

    patience: int = 10
    min_steps: int = 10
    margin: float = 0.1
    wait_for_best: bool = True


DEFAULT_EARLY_EXIT = EarlyExit()
"""The default stopping rules of :func:`multistart_least_squares`."""


class MultiStartResult(NamedTuple):
    """Per-start solutions and the best one (leading batch axes added by an outer vmap).

    Attributes:
        value: ``(M, P)`` final parameters of each start (inside the bounds).
        cost: ``(M,)`` ``0.5 * sum(r ** 2)`` at ``value`` (scipy's ``cost`` convention).
        num_steps: ``(M,)`` steps taken (unbounded: optimistix steps, the first of which only
            evaluates the start; bounded: trial steps, accepted or rejected).
        success: ``(M,)`` whether the start converged (``status == CONVERGED``).
        status: ``(M,)`` one of ``CONVERGED``, ``DOMINATED``, ``MAX_STEPS``, ``FAILED``.
        best_index: index of the start with the lowest cost.
        best_value: ``(P,)`` ``value[best_index]``; differentiable (implicit function theorem).
        best_cost: ``cost`` at ``best_value``; differentiable.
    """

    value: Float[Array, "M P"]
    cost: Float[Array, " M"]
    num_steps: Int[Array, " M"]
    success: Bool[Array, " M"]
    status: Int[Array, " M"]
    best_index: Int[Array, ""]
    best_value: Float[Array, " P"]
    best_cost: Float[Array, ""]


class _Config(eqx.Module):
    """Static configuration of one solve (hashable, so it is a static jit argument)."""

    solver: str
    rtol: float
    atol: float
    max_steps: int
    early_exit: EarlyExit | None
    linear_solver: str
    lanes: tuple[int, ...] = ()

    def make_solver(self) -> optx.AbstractLeastSquaresSolver:
        linear = LINEAR_SOLVERS[self.linear_solver]()
        return SOLVERS[self.solver](rtol=self.rtol, atol=self.atol, linear_solver=linear)


class _Outcome(NamedTuple):
    """Per-start result of one batched run."""

    y: Float[Array, "M P"]
    cost: Float[Array, " M"]
    num_steps: Int[Array, " M"]
    status: Int[Array, " M"]


def _where(mask: Bool[Array, " M"], new: PyTree, old: PyTree) -> PyTree:
    """Leaf-wise ``where`` with ``mask`` broadcast over each leaf's trailing axes."""

    def pick(a, b):
        m = mask.reshape(mask.shape + (1,) * (jnp.ndim(a) - 1))
        return jnp.where(m, a, b)

    return jax.tree_util.tree_map(pick, new, old)


def _optimistix_stepper(fn, y0, args, cfg: _Config):
    """optimistix's ``init`` / ``step`` / ``terminate`` as ``(state0, step_one)`` for :func:`_run`.

    ``fn(y, args) -> (residual, None)``; ``state0`` holds the array leaves of every start's state.
    """
    solver = cfg.make_solver()
    tags: frozenset[object] = frozenset()
    f_struct = jax.eval_shape(lambda y: fn(y, args)[0], y0[0])
    state0 = eqx.filter_vmap(lambda y: solver.init(fn, y, args, {}, f_struct, None, tags))(y0)
    dynamic0, static = eqx.partition(state0, eqx.is_array)

    def step_one(y, dynamic):
        state = eqx.combine(dynamic, static)
        y_new, state_new, _ = solver.step(fn, y, args, {}, state, tags)
        terminate, result = solver.terminate(fn, y_new, args, {}, state_new, tags)
        ok = (result == optx.RESULTS.successful) & jnp.all(jnp.isfinite(y_new))
        # Cost at the last accepted point (AbstractGaussNewton keeps its residual in f_info).
        cost = 0.5 * jnp.sum(state_new.f_info.residual**2)
        return y_new, eqx.filter(state_new, eqx.is_array), terminate, ok, cost

    return dynamic0, step_one


def _run(step_one, y0, state0, cfg: _Config) -> _Outcome:
    """Step every row of ``y0`` in one batched loop until the stopping rules stop it.

    ``step_one(y, state) -> (y_new, state_new, terminate, ok, cost_new)`` advances one start
    (``cost_new`` at the last accepted point); it is vmapped over the starts. With
    ``cfg.lanes = (n1, n2, ...)``, once at most ``n1`` starts are still running they are
    gathered into a batch of ``n1`` rows that goes on alone (:func:`_gather`), then at most
    ``n2`` of those, and so on, so the long tail of a few slow starts no longer steps every
    finished one along.
    """
    step_all = jax.vmap(step_one)
    rule = cfg.early_exit
    num = y0.shape[0]
    inf = jnp.full((num,), jnp.inf, y0.dtype)
    zeros = jnp.zeros((num,), jnp.int32)
    carry0 = (
        jnp.array(0),
        y0,
        state0,
        jnp.full((num,), _RUNNING, jnp.int32),
        zeros,
        inf,
        inf,
        zeros,
    )

    def loop(carry, lanes, outside_cost, outside_converged):
        """The batched loop over ``carry``'s rows, while more than ``lanes`` of them run.

        ``outside_cost`` / ``outside_converged``: the best cost (and whether its start has
        converged) among starts not in ``carry``, for rule 3.
        """

        def cond(carry):
            k, _, _, status, *_ = carry
            running = jnp.sum(status == _RUNNING)
            return (k < cfg.max_steps) & (running > lanes)

        def body(carry):
            k, y, state, status, steps, cost, ref, stall = carry
            running = status == _RUNNING
            y_new, state_new, terminate, ok, cost_new = step_all(y, state)
            cost_new = jnp.where(jnp.isfinite(cost_new), cost_new, jnp.inf)
            improved = cost_new < ref * (1 - cfg.rtol)
            stall_new = jnp.where(improved, 0, stall + 1)
            ref_new = jnp.where(improved, cost_new, ref)
            steps_new = steps + 1
            converged = terminate
            if rule is not None:
                converged = converged | (stall_new >= rule.patience)
            status_new = jnp.where(
                ~ok,
                FAILED,
                jnp.where(
                    converged, CONVERGED, jnp.where(steps_new >= cfg.max_steps, MAX_STEPS, _RUNNING)
                ),
            )
            keep = running & ok
            y, state, cost = _where(keep, (y_new, state_new, cost_new), (y, state, cost))
            status, steps, ref, stall = _where(
                running, (status_new, steps_new, ref_new, stall_new), (status, steps, ref, stall)
            )
            if rule is not None:
                best_cost, best_converged = _best(cost, status, outside_cost, outside_converged)
                dominated = (
                    (status == _RUNNING)
                    & (best_converged | (not rule.wait_for_best))
                    & (k + 1 >= rule.min_steps)
                    & (cost > (1 + rule.margin) * best_cost)
                )
                status = jnp.where(dominated, DOMINATED, status)
            return k + 1, y, state, status, steps, cost, ref, stall

        return jax.lax.while_loop(cond, body, carry)

    def run_stages(carry, stages, outside_cost, outside_converged):
        """``loop`` until at most ``stages[0]`` run, then the rest on those rows gathered."""
        if not stages:
            return loop(carry, 0, outside_cost, outside_converged)
        carry = loop(carry, stages[0], outside_cost, outside_converged)
        return _gather(carry, stages[0], outside_cost, outside_converged,
                       lambda c, *o: run_stages(c, stages[1:], *o))  # fmt: skip

    stages = tuple(n for n in cfg.lanes if n < num)
    carry = run_stages(carry0, stages, jnp.array(jnp.inf, y0.dtype), jnp.array(False))
    _, y, _, status, steps, cost, _, _ = carry
    status = jnp.where(status == _RUNNING, MAX_STEPS, status)
    return _Outcome(y, cost, steps, status)


def _best(cost, status, outside_cost, outside_converged):
    """The lowest of ``cost`` and ``outside_cost``, and whether its start has converged (ties
    go to ``cost``, the rows an ungathered loop would have seen first)."""
    best = jnp.argmin(cost)
    inside = cost[best] <= outside_cost
    return (jnp.where(inside, cost[best], outside_cost),
            jnp.where(inside, status[best] == CONVERGED, outside_converged))  # fmt: skip


def _gather(carry, lanes: int, outside_cost, outside_converged, finish):
    """Run ``finish`` on the ``lanes`` rows of ``carry`` that hold every running start.

    The rows are the running starts first (then finished ones as padding, which stay as they
    are); ``finish(rows, best_cost, best_converged)`` gets the best cost outside its rows (the
    other rows' and ``outside_cost``) and whether that start converged, and its rows are
    scattered back. Each start's steps are unchanged, so the result equals the ungathered
    loop's (up to exact ties between best costs).
    """
    k, y, state, status, steps, cost, ref, stall = carry
    rows = jnp.argsort(status != _RUNNING, stable=True)[:lanes]
    left = jnp.where(jnp.ones(status.shape, bool).at[rows].set(False), cost, jnp.inf)
    best_cost, best_converged = _best(left, status, outside_cost, outside_converged)
    per_start = (y, state, status, steps, cost, ref, stall)
    picked = jax.tree_util.tree_map(lambda a: a[rows], per_start)
    k, *done = finish((k, *picked), best_cost, best_converged)
    merged = jax.tree_util.tree_map(lambda a, b: a.at[rows].set(b), per_start, tuple(done))
    return (k, *merged)


def _safe_bounds(lower, upper):
    """Finite stand-ins for infinite bounds (so that ``where`` never meets ``inf - inf``)."""
    has_lo, has_hi = jnp.isfinite(lower), jnp.isfinite(upper)
    lo = jnp.where(has_lo, lower, 0.0)
    hi = jnp.where(has_hi, upper, jnp.where(has_lo, lo + 1.0, 1.0))
    return has_lo, has_hi, lo, hi


def _cost(fn, theta, args):
    return 0.5 * jnp.sum(fn(theta, args) ** 2)


def _solve_all(fn, starts, args, lower, upper, cfg: _Config):
    """Every start to its stop; returns per-start values, costs, steps and statuses."""
    if lower is None:
        state0, step_one = _optimistix_stepper(lambda y, a: (fn(y, a), None), starts, args, cfg)
    else:
        state0, step_one = bounded_lm_stepper(fn, starts, args, lower, upper, cfg.rtol, cfg.atol)
    out = _run(step_one, starts, state0, cfg)
    return out.y, out.cost, out.num_steps, out.status


class _Aux(NamedTuple):
    value: Array
    cost: Array
    num_steps: Array
    status: Array
    best_index: Array
    active_lo: Array
    active_hi: Array


def _primal(inputs):
    """``inputs -> (best theta, per-start aux)``; the primal of the implicit adjoint."""
    fn, starts, args, lower, upper, cfg, _ = inputs
    value, cost, steps, status = _solve_all(fn, starts, args, lower, upper, cfg)
    cost = jnp.where(jnp.isfinite(cost), cost, jnp.inf)
    best = jnp.argmin(cost)
    theta = value[best]
    if lower is None:
        active_lo = active_hi = jnp.zeros(theta.shape, bool)
    else:
        grad = jax.grad(_cost, argnums=1)(fn, theta, args)
        tol = 1e-5 * (1 + jnp.abs(theta))
        active_lo = (theta - lower <= tol) & (grad > 0)
        active_hi = (upper - theta <= tol) & (grad < 0)
    return theta, _Aux(value, cost, steps, status, best, active_lo, active_hi)


def _rewrite(theta, aux: _Aux, inputs):
    """Optimality condition at the best start: zero gradient, or on the active bound."""
    fn, _, args, lower, upper, _, _ = inputs
    grad = jax.grad(_cost, argnums=1)(fn, theta, args)
    if lower is None:
        return grad
    _, _, lo, hi = _safe_bounds(lower, upper)
    return jnp.where(aux.active_lo, theta - lo, jnp.where(aux.active_hi, theta - hi, grad))


# jaxtyping's import hook wraps functions; optimistix's implicit_jvp wants plain global ones.
_primal = inspect.unwrap(_primal)
_rewrite = inspect.unwrap(_rewrite)


@eqx.filter_jit
def _solve(residual_fn, starts, args, lower, upper, cfg: _Config) -> MultiStartResult:
    def flat(theta, a):
        return jnp.ravel(residual_fn(theta, a))

    fn = eqx.filter_closure_convert(flat, starts[0], args)
    inputs = (fn, jax.lax.stop_gradient(starts), args, lower, upper, cfg)
    theta, aux = optx.ImplicitAdjoint().apply(_primal, _rewrite, inputs, frozenset())
    aux = jax.lax.stop_gradient(aux)
    status = aux.status
    return MultiStartResult(
        value=aux.value,
        cost=aux.cost,
        num_steps=aux.num_steps,
        success=status == CONVERGED,
        status=status,
        best_index=aux.best_index,
        best_value=theta,
        best_cost=_cost(fn, theta, args),
    )


@eqx.filter_jit
def _start_residuals(residual_fn, starts, args):
    return jax.vmap(lambda s: jnp.ravel(residual_fn(s, args)))(starts)


def _check_bound(name: str, bound: Any, num_params: int, dtype) -> Array:
    bound = check_array(name, bound, finite=False)
    if bound.ndim == 0:
        bound = jnp.full((num_params,), bound)
    check_array(name, bound, (num_params,), finite=False)
    values = host_values(bound)
    if values is not None and np.any(np.isnan(values)):
        raise ValueError(f"{name}: contains NaN")
    return bound.astype(dtype)


def multistart_least_squares(
    residual_fn: Callable[[Array, Any], Array],
    starts: Float[Array, "M P"] | np.ndarray,
    args: Any = None,
    *,
    solver: str = "lm",
    rtol: float = 1e-5,
    atol: float = 1e-6,
    max_steps: int = 256,
    lower: Any = None,
    upper: Any = None,
    early_exit: EarlyExit | None = DEFAULT_EARLY_EXIT,
    linear_solver: str = "qr",
    lanes: int | Sequence[int] = (),
) -> MultiStartResult:
    """Minimise ``0.5 * ||residual_fn(theta, args)||^2`` from every row of ``starts`` at once.

    Implements the multi-start registration of paper 003 eq. 7 (section 5.3.2: 25 starts) and
    the bounded joint-angle solve of paper 002 eq. 7 (``lower <= theta <= upper``). Compiled
    once per ``residual_fn`` object, shapes and static options; works under ``jax.vmap`` over
    independent problems (batched ``args`` / ``starts``) and under ``jax.grad`` (with respect to
    ``args`` through ``best_value`` / ``best_cost``, module docstring).

    Args:
        residual_fn: ``(theta (P,), args) -> residuals`` (any shape, flattened), pure JAX.
        starts: ``(M, P)`` starting points, inside the bounds when bounds are given.
        args: pytree passed to ``residual_fn``.
        solver: one of :data:`SOLVERS` (``"lm"``, ``"gauss_newton"``, ``"dogleg"``,
            ``"indirect_lm"``); with bounds only ``"lm"`` (the projected trust-region
            Levenberg-Marquardt of the module docstring).
        rtol, atol: optimistix's Cauchy tolerances (> 0), also the relative cost decrease that
            counts as progress for ``early_exit.patience``. The defaults suit float32.
        max_steps: step budget per start (>= 1).
        lower, upper: ``(P,)`` (or scalar) box bounds, ``-inf`` / ``inf`` where unbounded;
            give both or neither (use ``-inf`` / ``inf`` for a one-sided box).
        early_exit: stopping rules 2-3 (module docstring), or ``None`` to stop starts only by
            optimistix's criterion and ``max_steps``.
        linear_solver: one of :data:`LINEAR_SOLVERS` for unbounded problems; bounded steps
            always solve the ``P x P`` normal equations by Cholesky.
        lanes: batch sizes for the tail, decreasing: once at most ``lanes[0]`` starts are
            still running, step only those in a batch of ``lanes[0]`` rows, then
            ``lanes[1]``, ... (an int is one size; empty: every start steps, masked, until the
            last stops). The same per-start results, less work when a few starts run much
            longer than the rest (a batch's step costs the same for finished rows).

    Returns:
        A :class:`MultiStartResult`.

    Raises:
        ValueError: naming the argument, for a non-callable ``residual_fn``, ``starts`` not
            ``(M, P)`` or not finite, an unknown ``solver``, non-positive ``rtol`` / ``atol``,
            ``max_steps < 1``, bounds with a ``solver`` other than ``"lm"``, bounds of the wrong
            shape, NaN or with ``lower >= upper``, starts
            outside the bounds, residuals that are NaN/inf at a start, bad ``early_exit`` or
            ``lanes`` not decreasing positive ints.
    """
    if not callable(residual_fn):
        raise ValueError(f"residual_fn: expected a callable, got {type(residual_fn).__name__}")
    starts = check_array("starts", starts, ("M", "P"), finite=False)
    starts_np = host_values(starts)
    if starts_np is not None and not np.all(np.isfinite(starts_np)):
        raise ValueError("starts: contains NaN or infinite values")
    check_choice("solver", solver, tuple(SOLVERS))
    check_choice("linear_solver", linear_solver, tuple(LINEAR_SOLVERS))
    check_positive("rtol", rtol)
    check_positive("atol", atol)
    max_steps = check_int("max_steps", max_steps, minimum=1)
    lanes = (lanes,) if isinstance(lanes, int) else tuple(lanes)
    for n in lanes:
        check_int("lanes", n, minimum=1)
    if any(a <= b for a, b in zip(lanes[:-1], lanes[1:], strict=True)):
        raise ValueError(f"lanes: expected decreasing batch sizes, got {lanes}")
    if early_exit is not None:
        if not isinstance(early_exit, EarlyExit):
            raise ValueError(f"early_exit: expected EarlyExit or None, got {early_exit!r}")
        check_int("early_exit.patience", early_exit.patience, minimum=1)
        check_int("early_exit.min_steps", early_exit.min_steps, minimum=0)
        check_nonnegative("early_exit.margin", early_exit.margin)
        if not isinstance(early_exit.wait_for_best, bool):
            raise ValueError(
                f"early_exit.wait_for_best: expected a bool, got {early_exit.wait_for_best!r}"
            )
    if (lower is None) != (upper is None):
        raise ValueError("lower, upper: give both bounds or neither (use -inf / inf)")
    if lower is not None:
        if solver != "lm":
            raise ValueError(
                f"solver: bounds take projected Levenberg-Marquardt steps; use "
                f"solver='lm', got {solver!r}"
            )
        num_params = starts.shape[1]
        lower = _check_bound("lower", lower, num_params, starts.dtype)
        upper = _check_bound("upper", upper, num_params, starts.dtype)
        lo, hi = host_values(lower), host_values(upper)
        if lo is not None and hi is not None:
            if np.any(lo >= hi):
                raise ValueError(f"lower, upper: expected lower < upper, got {lo} and {hi}")
            if starts_np is not None:
                outside = np.any((starts_np < lo) | (starts_np > hi), axis=1)
                if np.any(outside):
                    rows = np.flatnonzero(outside).tolist()
                    raise ValueError(f"starts: rows {rows} lie outside [lower, upper]")
    if starts_np is not None and all(is_concrete(x) for x in jax.tree_util.tree_leaves(args)):
        residuals = _start_residuals(residual_fn, starts, args)  # compiled once, cached
    else:
        residuals = eqx.filter_eval_shape(residual_fn, starts[0], args)
    if not isinstance(residuals, jax.Array | jax.ShapeDtypeStruct) or not jnp.issubdtype(
        residuals.dtype, jnp.floating
    ):
        raise ValueError(f"residual_fn: expected one floating array of residuals, got {residuals}")
    if isinstance(residuals, jax.Array):
        bad = ~np.all(np.isfinite(np.asarray(residuals)), axis=1)
        if np.any(bad):
            rows = np.flatnonzero(bad).tolist()
            raise ValueError(f"residual_fn: returned NaN or inf at starts rows {rows}")
    cfg = _Config(solver, float(rtol), float(atol), max_steps, early_exit, linear_solver, lanes)
    return _solve(residual_fn, starts, args, lower, upper, cfg)
