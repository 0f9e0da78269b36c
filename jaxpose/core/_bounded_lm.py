"""Projected trust-region Levenberg-Marquardt steps for box-bounded least squares.

The bounded step of :func:`jaxpose.core.lsq.multistart_least_squares` (paper 002 eq. 7,
``theta_min <= theta <= theta_max``), written as the ``(state0, step_one)`` pair that the
batched multi-start loop drives; the rules (active set, truncation at the first bound, scipy
``trf``'s radius update, the stopping test) are stated in :mod:`jaxpose.core.lsq`. The normal
equations ``J^T J`` of the few parameters of a bounded problem are factorised by Cholesky,
unrolled into scalar operations for small ``P`` so that under ``vmap`` each becomes one vector
operation over the batch of starts.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, Float

__all__ = ["bounded_lm_stepper"]

_LM_PAR_ITERATIONS = 3  # Newton iterations for the Levenberg-Marquardt parameter per step
_MU_MIN = 1e-5  # smallest Levenberg-Marquardt parameter / max diag(J^T J) (float32 rounding)
_UNROLL_MAX = 16  # largest P whose Cholesky is unrolled into scalar operations


def _cholesky(a: Float[Array, "P P"]) -> Float[Array, "P P"]:
    """Lower Cholesky factor ``L`` of a symmetric positive definite ``a = L L^T``.

    For ``P <= _UNROLL_MAX`` it is unrolled over the static ``P`` into scalar operations (as
    are the triangular solves below): under ``vmap`` each becomes one vector operation over the
    batch, which for the handful of parameters of a bounded problem beats per-matrix LAPACK
    calls. The ``O(P^3)`` traced operations make larger ``P`` use LAPACK. An indefinite ``a``
    gives non-finite entries.
    """
    p = a.shape[0]
    if p > _UNROLL_MAX:
        return jnp.linalg.cholesky(a)
    low: dict[tuple[int, int], Array] = {}
    for j in range(p):
        low[j, j] = jnp.sqrt(a[j, j] - sum(low[j, k] ** 2 for k in range(j)))
        for i in range(j + 1, p):
            low[i, j] = (a[i, j] - sum(low[i, k] * low[j, k] for k in range(j))) / low[j, j]
    zero = jnp.zeros((), a.dtype)
    return jnp.stack([jnp.stack([low.get((i, j), zero) for j in range(p)]) for i in range(p)])


def _solve_lower(low: Float[Array, "P P"], b: Float[Array, " P"]) -> Float[Array, " P"]:
    """``L^-1 b`` by forward substitution (unrolled like :func:`_cholesky`)."""
    p = b.shape[0]
    if p > _UNROLL_MAX:
        return jax.scipy.linalg.solve_triangular(low, b, lower=True)
    y: list[Array] = []
    for i in range(p):
        y.append((b[i] - sum(low[i, k] * y[k] for k in range(i))) / low[i, i])
    return jnp.stack(y)


def _solve_upper(low: Float[Array, "P P"], y: Float[Array, " P"]) -> Float[Array, " P"]:
    """``L^-T y`` by back substitution (unrolled like :func:`_cholesky`)."""
    p = y.shape[0]
    if p > _UNROLL_MAX:
        return jax.scipy.linalg.solve_triangular(low, y, lower=True, trans=1)
    x: list[Array] = [jnp.zeros((), y.dtype)] * p
    for i in reversed(range(p)):
        x[i] = (y[i] - sum(low[k, i] * x[k] for k in range(i + 1, p))) / low[i, i]
    return jnp.stack(x)


def _trust_region_step(hess, grad, free, radius, mu, mu_min):
    """Levenberg-Marquardt step ``-(H + mu I)^-1 g`` on the free components with ``mu`` such
    that the step length is about ``radius`` (Moré 1978, MINPACK ``lmpar``; Moré & Sorensen
    1983 eq. 4.7 Newton iteration on ``1 / radius - 1 / |p(mu)|``, warm started at the previous
    ``mu``), and at least ``mu_min``; a step still longer than ``radius`` after
    ``_LM_PAR_ITERATIONS`` iterations is scaled back onto it. Returns ``(step, mu)``.
    """
    both = free[:, None] & free[None, :]
    eye = jnp.eye(grad.shape[0], dtype=bool)
    rhs = jnp.where(free, -grad, 0.0)

    def solve(mu):
        a = jnp.where(both, hess, 0.0) + jnp.where(eye, jnp.where(free, mu, 1.0), 0.0)
        low = _cholesky(a)
        return _solve_upper(low, _solve_lower(low, rhs)), low

    for _ in range(_LM_PAR_ITERATIONS):
        step, low = solve(mu)
        length = jnp.linalg.norm(step)
        q = _solve_lower(low, step)
        mu = jnp.maximum(mu + (length / radius - 1) * length**2 / (q @ q), mu_min)
    step, _ = solve(mu)
    length = jnp.linalg.norm(step)
    return step * jnp.minimum(1.0, radius / length), mu


class _LMState(NamedTuple):
    """Per-start state of the bounded trust-region Levenberg-Marquardt iteration."""

    residual: Float[Array, " N"]  # r(theta) at the current point
    grad: Float[Array, " P"]  # J^T r at the current point (J = dr/dtheta)
    hess: Float[Array, "P P"]  # J^T J at the current point (Gauss-Newton Hessian)
    radius: Float[Array, ""]  # trust-region radius (Euclidean, parameter units)
    mu: Float[Array, ""]  # last Levenberg-Marquardt parameter (warm start)


def _residual_and_normal(fn, theta, args):
    """``(r, J^T r, J^T J)`` at ``theta`` (``J = dr/dtheta``) in one pass; forward mode unless
    residuals are fewer. Only these ``P``-sized pieces of ``J`` are kept between steps, so the
    loop carries no ``N x P`` Jacobian (much less memory traffic for many residuals)."""
    num_residuals = jax.eval_shape(fn, theta, args).shape[0]
    jac_fn = jax.jacfwd if theta.shape[0] <= num_residuals else jax.jacrev

    def both(t):
        r = fn(t, args)
        return r, r

    jac, r = jac_fn(both, has_aux=True)(theta)
    return r, jac.T @ r, jac.T @ jac


def bounded_lm_stepper(fn, y0, args, lower, upper, rtol: float, atol: float):
    """Bounded trust-region Levenberg-Marquardt from every row of ``y0`` (M, P).

    ``fn(theta, args) -> (N,)`` residuals; ``lower`` / ``upper`` ``(P,)`` bounds (``inf``
    allowed); ``rtol`` / ``atol`` the stopping tolerances. Returns ``(state0, step_one)``:
    ``step_one(theta, state) -> (theta_new, state_new, small, ok, cost_new)`` advances one start
    by one trial step (accepted or rejected), ``small`` its stopping test and ``cost_new`` the
    cost ``0.5 |r|^2`` at the last accepted point.
    """
    r0, grad0, hess0 = jax.vmap(lambda y: _residual_and_normal(fn, y, args))(y0)
    norm0 = jnp.linalg.norm(y0, axis=1)
    state0 = _LMState(r0, grad0, hess0, jnp.where(norm0 > 0, norm0, 1.0), jnp.zeros_like(norm0))

    def step_one(theta, state: _LMState):
        r, grad, hess, radius, mu = state
        # Active set: on a bound with the steepest descent direction leaving the box.
        free = ~(((theta <= lower) & (grad > 0)) | ((theta >= upper) & (grad < 0)))
        mu_min = _MU_MIN * jnp.max(jnp.diag(hess)) + jnp.finfo(theta.dtype).tiny
        delta, mu_new = _trust_region_step(hess, grad, free, radius, mu, mu_min)
        # Truncate the step at the first bound that an interior component meets and put that
        # component exactly on it (one more active candidate per step); components already on
        # a bound are projected back onto it.
        inside = (theta > lower) & (theta < upper)
        room = jnp.where(delta > 0, upper - theta, lower - theta) / delta
        room = jnp.where(inside & (delta != 0), room, jnp.inf)
        fraction = jnp.minimum(1.0, jnp.min(room))
        hit = room <= fraction
        trial = jnp.where(
            hit,
            jnp.where(delta > 0, upper, lower),
            jnp.clip(theta + fraction * delta, lower, upper),
        )
        step = trial - theta
        r_trial, grad_trial, hess_trial = _residual_and_normal(fn, trial, args)
        cost, cost_trial = 0.5 * r @ r, 0.5 * r_trial @ r_trial
        predicted = -(grad @ step + 0.5 * step @ hess @ step)  # Gauss-Newton model decrease
        gain = (cost - cost_trial) / predicted
        accept = (predicted > 0) & (cost_trial < cost)  # False for a non-finite trial
        # Radius update of scipy's trf (Nocedal & Wright 2006, algorithm 4.1).
        length = jnp.linalg.norm(step)
        radius_new = jnp.where(
            ~accept | (gain < 0.25),
            0.25 * length,
            jnp.where((gain > 0.75) & (length >= 0.95 * radius), 2.0 * radius, radius),
        )
        small = jnp.all(jnp.abs(delta) <= atol + rtol * jnp.abs(theta)) & jnp.all(
            jnp.abs(r_trial - r) <= atol + rtol * jnp.abs(r)
        )
        theta_new, r_new, grad_new, hess_new, cost_new = jax.tree_util.tree_map(
            lambda n, o: jnp.where(accept, n, o),
            (trial, r_trial, grad_trial, hess_trial, cost_trial),
            (theta, r, grad, hess, cost),
        )
        state_new = _LMState(r_new, grad_new, hess_new, radius_new, mu_new)
        return theta_new, state_new, small, jnp.isfinite(cost_new), cost_new

    return state0, step_one
