"""Weighted EM fitting of diagonal-covariance mixtures, with k-means++ initialisation.

Paper 000 (sec. 5) learns each limb-conditional mixture ``p(x_i, x_j | theta_ij)`` from motion
capture with EM; the sample weights also let one fit to weighted particle sets. The fit is one
``lax.while_loop`` with static shapes, so it compiles once per ``(N, D, k)`` and batches over
several datasets with ``jax.vmap`` (pad every dataset to the same ``N`` with zero-weight rows).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxpose._checks import check_array, check_int, check_key, check_nonnegative, host_values
from jaxpose.core.gmm import (
    GMM,
    Scalar,
    _check_var_floor,
    _component_log_prob,
    _renormalise,
    _weighted_moments,
)

__all__ = ["EMResult", "kmeans_plus_plus", "fit_em"]


class EMResult(NamedTuple):
    """Diagnostics of :func:`fit_em`.

    Attributes:
        n_iter: int scalar, the number of EM iterations (M-steps) performed.
        log_likelihood: the weighted mean log-likelihood
            ``sum_n w_n log p(x_n) / sum_n w_n`` of the returned mixture (nats per sample).
        converged: bool scalar, True when the change of the mean log-likelihood between two
            successive E-steps fell below ``tol`` before ``max_iter`` iterations.
    """

    n_iter: Int[Array, ""]
    log_likelihood: Float[Array, ""]
    converged: Bool[Array, ""]


def _check_data(x, sample_weights, k: int):
    dims: dict[str, int] = {}
    x = check_array("x", x, ("N", "D"), dims=dims)
    if sample_weights is None:
        sample_weights = jnp.ones(x.shape[:1], dtype=x.dtype)
    sample_weights = check_array(
        "sample_weights", sample_weights, ("N",), dims=dims, nonnegative=True
    )
    k = check_int("k", k, minimum=1)
    if k > x.shape[0]:
        raise ValueError(f"k: expected at most N = {x.shape[0]} components, got {k}")
    weights_np = host_values(sample_weights)
    if weights_np is not None:
        positive = int(np.sum(weights_np > 0))
        if positive < k:
            raise ValueError(
                f"sample_weights: expected at least k = {k} rows with positive weight, "
                f"got {positive}"
            )
    return x, sample_weights, k


def _kmeans_plus_plus(x: Array, w: Array, key: Array, k: int) -> Array:
    """Weighted k-means++ seeding: each new centre is a row drawn with prob ``w_n d_n^2``."""
    keys = jax.random.split(key, k)
    log_w = jnp.log(w)
    first = x[jax.random.categorical(keys[0], log_w)]
    centres = jnp.zeros((k, x.shape[1]), x.dtype).at[0].set(first)
    d2 = jnp.sum((x - first) ** 2, axis=-1)

    def body(i, carry):
        centres, d2 = carry
        score = w * d2
        # Fewer distinct rows than k: fall back to drawing by weight alone.
        logits = jnp.where(jnp.any(score > 0), jnp.log(score), log_w)
        centre = x[jax.random.categorical(keys[i], logits)]
        return centres.at[i].set(centre), jnp.minimum(d2, jnp.sum((x - centre) ** 2, axis=-1))

    return jax.lax.fori_loop(1, k, body, (centres, d2))[0]


_kmeans_plus_plus_jit = jax.jit(_kmeans_plus_plus, static_argnums=3)


def kmeans_plus_plus(
    x: Float[ArrayLike, "N D"],
    k: int,
    key: Array,
    *,
    sample_weights: Float[ArrayLike, " N"] | None = None,
) -> Float[Array, "k D"]:
    """``k`` initial centres (rows of ``x``) by weighted k-means++ (Arthur & Vassilvitskii).

    The first centre is drawn with probability proportional to ``sample_weights``, each next one
    proportional to ``w_n`` times the squared distance to the nearest centre chosen so far.
    """
    x, sample_weights, k = _check_data(x, sample_weights, k)
    key = check_key("key", key)
    return _kmeans_plus_plus_jit(x, sample_weights, key, k)


def _e_step(gmm: GMM, x: Array, wn: Array) -> tuple[Array, Array]:
    """Responsibilities (N, K) and the weighted mean log-likelihood under ``gmm``."""
    lp = _component_log_prob(gmm, x)
    ll = jax.nn.logsumexp(lp, axis=-1)
    return jnp.exp(lp - ll[:, None]), jnp.sum(wn * ll)


def _m_step(gmm: GMM, x: Array, resp: Array, wn: Array, var_floor: Array) -> GMM:
    """Weighted M-step; a component left with no responsibility keeps its mean and variance."""
    mass, mean, var = _weighted_moments(x, resp * wn[:, None], var_floor)
    alive = (mass > 0)[:, None]
    return GMM(
        _renormalise(mass, gmm.mask),
        jnp.where(alive, mean, gmm.means),
        jnp.where(alive, var, gmm.variances),
        gmm.mask,
    )


@jax.jit
def _fit(x, w, means0, max_iter, tol, var_floor) -> tuple[GMM, EMResult]:
    wn = w / jnp.sum(w)
    k = means0.shape[0]
    # Start: the given means, equal weights, every variance the data's (weighted) variance.
    data_var = jnp.maximum(wn @ (x - wn @ x) ** 2, var_floor)
    gmm = GMM(
        jnp.full((k,), 1.0 / k, x.dtype),
        means0,
        jnp.broadcast_to(data_var, means0.shape),
        jnp.ones((k,), bool),
    )

    def cond(state):
        _, _, it, converged = state
        return (it < max_iter) & ~converged

    def body(state):
        gmm, prev, it, _ = state
        resp, ll = _e_step(gmm, x, wn)
        return _m_step(gmm, x, resp, wn, var_floor), ll, it + 1, jnp.abs(ll - prev) < tol

    init = (gmm, jnp.asarray(-jnp.inf, x.dtype), jnp.asarray(0, jnp.int32), jnp.asarray(False))
    gmm, _, n_iter, converged = jax.lax.while_loop(cond, body, init)
    return gmm, EMResult(n_iter, _e_step(gmm, x, wn)[1], converged)


def fit_em(
    x: Float[ArrayLike, "N D"],
    k: int,
    key: Array,
    *,
    sample_weights: Float[ArrayLike, " N"] | None = None,
    init_means: Float[ArrayLike, "k D"] | None = None,
    max_iter: int = 100,
    tol: Scalar = 1e-3,
    var_floor: Scalar = 1e-6,
) -> tuple[GMM, EMResult]:
    """Fit a ``k``-component diagonal mixture to ``x`` by (weighted) EM.

    Initialisation: ``init_means`` if given, else :func:`kmeans_plus_plus` with ``key``; equal
    weights and, for every component, the data's weighted per-dimension variance. Each
    iteration computes responsibilities ``r_nk`` (E-step), multiplies them by the per-sample
    weights, and re-estimates weights, means and diagonal variances (M-step, variances floored
    at ``var_floor``). It stops after ``max_iter`` iterations or when the weighted mean
    log-likelihood changes by less than ``tol`` between two E-steps (the criterion of
    scikit-learn's ``GaussianMixture``). Integer weights are equivalent to repeating rows.

    Batch over datasets of one padded shape with ``jax.vmap`` (padding rows: weight 0); the
    value checks are then skipped, shape checks still run.

    Args:
        x: ``(N, D)`` data.
        k: number of components, ``1 <= k <= N`` (static).
        key: PRNG key for the k-means++ seeding (unused with ``init_means``).
        sample_weights: ``(N,)`` non-negative weights (default all 1), at least ``k`` positive.
        init_means: ``(k, D)`` initial means.
        max_iter: at least 1.
        tol: convergence threshold on the change of the mean log-likelihood (nats), >= 0.
        var_floor: positive lower bound on every variance.

    Returns:
        ``(gmm, EMResult)``; all ``k`` components active (one whose responsibility vanished
        keeps weight 0).
    """
    x, sample_weights, k = _check_data(x, sample_weights, k)
    key = check_key("key", key)
    if init_means is None:
        init_means = _kmeans_plus_plus_jit(x, sample_weights, key, k)
    init_means = check_array("init_means", init_means, (k, x.shape[1]))
    max_iter = check_int("max_iter", max_iter, minimum=1)
    check_nonnegative("tol", tol)
    floor = _check_var_floor(var_floor)
    return _fit(
        x, sample_weights, init_means, jnp.asarray(max_iter), jnp.asarray(tol, x.dtype), floor
    )
