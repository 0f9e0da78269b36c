"""Diagonal-covariance Gaussian mixtures with a static component mask (paper 000 secs. 2-3).

Paper 000 (Daubney & Xie) models each limb conditional by a joint GMM
``p(x_i, x_j | theta_ij)`` over the child state ``x_i`` and the parent state ``x_j`` with
partitioned diagonal covariances ``Sigma^k = diag(Lambda_ii^k, Lambda_jj^k)`` (sec. 2). The
hierarchical search (sec. 3) conditions it on parent samples, samples child states tagged with
their component, re-estimates every component from its weighted samples, blends the estimate
with the current model by the KL-weighted rule of eq. 8, and prunes components whose weight
falls below a threshold. Everything here is jit- and vmap-able with static shapes: a mixture
always has ``K`` slots, and a boolean mask marks the active ones (pruning only clears bits).

* :class:`GMM` and :meth:`GMM.create` (validating constructor);
* :func:`component_log_prob`, :func:`log_prob`, :func:`sample`, :func:`marginal`;
* :func:`condition` and :func:`sample_conditional` (sec. 2, the conditional ``p(x_i | x_j)``);
* :func:`moment_match` (eqs. 6-7), :func:`gaussian_entropy`, :func:`entropy` (sec. 3);
* :func:`kl_diag`, :func:`kl_full` (closed-form ``KL(f || g)`` between Gaussians);

The update from tagged samples (:func:`~jaxpose.core.gmm_update.reestimate`,
:func:`~jaxpose.core.gmm_update.kl_update` of eq. 8, :func:`~jaxpose.core.gmm_update.prune`)
lives in :mod:`jaxpose.core.gmm_update`, EM fitting in :mod:`jaxpose.core.gmm_fit`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import partial
from typing import Any, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxpose._checks import (
    check_array,
    check_int,
    check_key,
    check_positive,
    host_values,
)

__all__ = [
    "GMM",
    "Gaussian",
    "component_log_prob",
    "log_prob",
    "sample",
    "marginal",
    "condition",
    "sample_conditional",
    "moment_match",
    "gaussian_entropy",
    "entropy",
    "kl_diag",
    "kl_full",
]

_LOG_2PI = math.log(2.0 * math.pi)
Scalar = float | int | Array


class GMM(eqx.Module):
    """A Gaussian mixture with diagonal covariances and ``K`` component slots.

    Attributes:
        weights: ``(K,)`` mixture weights ``lambda^k``, normalised to sum to 1 over the active
            components and exactly 0 where ``mask`` is False. (Linear, not log, weights: eq. 8
            blends them linearly. An active component may have weight 0 after conditioning
            underflows; it then never gets sampled.)
        means: ``(K, D)`` component means ``mu^k``.
        variances: ``(K, D)`` diagonal covariances ``diag(Sigma^k)``, in squared state units.
        mask: ``(K,)`` bool, True for active components.

    A batch of mixtures (e.g. the output of ``jax.vmap``) has leading batch axes on every field;
    the functions below take one mixture and are batched with ``jax.vmap``. Build mixtures with
    :meth:`create`, which validates and normalises.
    """

    weights: Float[Array, "*batch K"]
    means: Float[Array, "*batch K D"]
    variances: Float[Array, "*batch K D"]
    mask: Bool[Array, "*batch K"]

    @classmethod
    def create(
        cls,
        weights: Float[ArrayLike, " K"],
        means: Float[ArrayLike, "K D"],
        variances: Float[ArrayLike, "K D"],
        mask: Bool[ArrayLike, " K"] | None = None,
    ) -> GMM:
        """Validate the parameters and return a mixture with normalised weights.

        Args:
            weights: ``(K,)`` non-negative weights; normalised over the active components.
            means: ``(K, D)`` finite means.
            variances: ``(K, D)`` positive diagonal variances.
            mask: ``(K,)`` bool, default all True; at least one component must be active.

        Raises:
            ValueError: naming the argument, for wrong shapes, non-finite values, non-positive
                variances, negative weights, an empty mask or active weights summing to 0.
        """
        dims: dict[str, int] = {}
        means = check_array("means", means, ("K", "D"), dims=dims)
        variances = check_array("variances", variances, ("K", "D"), dims=dims, positive=True)
        weights = check_array("weights", weights, ("K",), dims=dims, nonnegative=True)
        if mask is None:
            mask = np.ones(weights.shape, dtype=bool)
        mask = check_array("mask", mask, ("K",), dims=dims, dtype="bool")
        mask_np, weights_np = host_values(mask), host_values(weights)
        if mask_np is not None and not mask_np.any():
            raise ValueError("mask: expected at least one active (True) component")
        if mask_np is not None and weights_np is not None and not weights_np[mask_np].sum() > 0:
            raise ValueError("weights: the active components' weights must sum to > 0")
        return cls(_renormalise(weights, mask), means, variances, mask)

    @property
    def num_components(self) -> int:
        """``K``, the number of component slots (active or not)."""
        return self.weights.shape[-1]

    @property
    def dim(self) -> int:
        """``D``, the dimension of the state."""
        return self.means.shape[-1]

    @property
    def log_weights(self) -> Float[Array, "*batch K"]:
        """``log lambda^k`` for active components, ``-inf`` for masked ones."""
        return jnp.where(self.mask, jnp.log(self.weights), -jnp.inf)


class Gaussian(NamedTuple):
    """One Gaussian with full covariance.

    Attributes:
        mean: ``(D,)`` mean, eq. 6's ``mu_hat`` when produced by :func:`moment_match`.
        cov: ``(D, D)`` covariance, eq. 7's ``Lambda_hat``.
    """

    mean: Float[Array, " D"]
    cov: Float[Array, "D D"]


# --------------------------------------------------------------------------------------------
# Validation helpers.


def _check_gmm(gmm: GMM, dims: dict[str, int]) -> None:
    """Shape checks of a mixture argument (values were validated by :meth:`GMM.create`)."""
    check_array("gmm.means", gmm.means, ("K", "D"), dims=dims, finite=False)
    check_array("gmm.variances", gmm.variances, ("K", "D"), dims=dims, finite=False)
    check_array("gmm.weights", gmm.weights, ("K",), dims=dims, finite=False)
    check_array("gmm.mask", gmm.mask, ("K",), dims=dims, dtype="bool")


def _check_dims(name: str, dims: Any, size: int, *, proper: bool = False) -> tuple[int, ...]:
    """A non-empty tuple of distinct indices into ``range(size)`` (a proper subset if asked)."""
    if isinstance(dims, int | str) or not isinstance(dims, Sequence):
        raise ValueError(f"{name}: expected a tuple of dimension indices, got {dims!r}")
    out = tuple(check_int(name, d, minimum=0) for d in dims)
    if not out:
        raise ValueError(f"{name}: expected at least one dimension index")
    if max(out) >= size:
        raise ValueError(f"{name}: indices must be < D = {size}, got {out}")
    if len(set(out)) != len(out):
        raise ValueError(f"{name}: indices must be distinct, got {out}")
    if proper and len(out) == size:
        raise ValueError(f"{name}: must leave at least one of the D = {size} dimensions free")
    return out


def _check_var_floor(var_floor: Scalar) -> Array:
    check_positive("var_floor", var_floor)
    return jnp.asarray(var_floor, dtype=jnp.result_type(float))


# --------------------------------------------------------------------------------------------
# Kernels shared by the public functions (and by jaxpose.core.gmm_fit).


def _renormalise(weights: Array, mask: Array) -> Array:
    """Weights normalised over ``mask`` (0 elsewhere); uniform over ``mask`` if they sum to 0."""
    w = jnp.where(mask, weights, 0.0)
    total = jnp.sum(w, axis=-1, keepdims=True)
    uniform = mask / jnp.maximum(jnp.sum(mask, axis=-1, keepdims=True), 1)
    return jnp.where(total > 0, w / jnp.where(total > 0, total, 1.0), uniform)


def _maha(x: Array, means: Array, variances: Array) -> Array:
    """Squared Mahalanobis distances of x (..., D) to (K, D) diagonal components: (..., K)."""
    return jnp.sum((x[..., None, :] - means) ** 2 / variances, axis=-1)


def _diag_log_normal(x: Array, means: Array, variances: Array) -> Array:
    """``log N(x; mu^k, diag(var^k))`` for x (..., D) against (K, D) components: (..., K)."""
    log_det = jnp.sum(jnp.log(variances), axis=-1)
    return -0.5 * (_maha(x, means, variances) + log_det + means.shape[-1] * _LOG_2PI)


def _component_log_prob(gmm: GMM, x: Array) -> Array:
    return jnp.where(
        gmm.mask, gmm.log_weights + _diag_log_normal(x, gmm.means, gmm.variances), -jnp.inf
    )


def _weighted_moments(
    x: Array, resp: Array, var_floor: Array, component: Array | None = None
) -> tuple[Array, Array, Array]:
    """Per-component weighted moments of samples ``x`` (N, d) under weights ``resp`` (N, K).

    Returns ``(mass (K,), mean (K, d), variance (K, d))``; the variance is two-pass (no
    cancellation) and floored; components with zero mass get mean 0 and variance ``var_floor``.
    With hard tags (``component`` (N,), each row of ``resp`` non-zero only there) the second
    pass needs one mean per sample instead of all K.
    """
    mass = jnp.sum(resp, axis=0)
    safe = jnp.where(mass > 0, mass, 1.0)[:, None]
    mean = (resp.T @ x) / safe
    if component is None:
        sq = jnp.einsum("nk,nkd->kd", resp, (x[:, None, :] - mean[None]) ** 2)
    else:
        sq = resp.T @ (x - mean[component]) ** 2
    return mass, mean, jnp.maximum(sq / safe, var_floor)


def _categorical(key: Array, logits: Array, shape: tuple[int, ...]) -> Array:
    """Component indices drawn with probabilities ``softmax(logits)`` (..., K), by inverse CDF.

    One uniform per draw instead of the K Gumbels of ``jax.random.categorical`` (random bits
    dominate the cost at K ~ 10-50); components with zero probability are never returned.
    """
    p = jnp.exp(logits - jnp.max(logits, axis=-1, keepdims=True))
    cdf = jnp.cumsum(p, axis=-1)
    u = jax.random.uniform(key, shape, dtype=cdf.dtype) * cdf[..., -1]
    index = jnp.sum(cdf <= u[..., None], axis=-1)
    last = p.shape[-1] - 1 - jnp.argmax(jnp.flip(p > 0, axis=-1), axis=-1)  # guards rounding
    return jnp.minimum(index, last)


def _draw(key: Array, logits: Array, means: Array, variances: Array, shape: tuple[int, ...]):
    """Pick components by ``logits`` (..., K), then draw from the picked diagonal Gaussians."""
    key_c, key_x = jax.random.split(key)
    comp = _categorical(key_c, logits, shape)
    eps = jax.random.normal(key_x, shape + means.shape[-1:], dtype=means.dtype)
    return means[comp] + jnp.sqrt(variances[comp]) * eps, comp


def _conditional_log_weights(gmm: GMM, x_obs: Array, observed: tuple[int, ...]) -> Array:
    """Unnormalised ``log lambda^k N(x_j; mu_j^k, Lambda_jj^k)`` (..., K), with a fallback.

    The quadratic terms are shifted by their maximum over the active components before the
    (small) log weights are added, so that far from the data float32 rounding of the large
    terms does not swamp the weights. Where no active component has a finite value (x_j so far
    away that the Mahalanobis term overflows, or NaN), the prior log weights are used instead,
    so the result is never NaN.
    """
    idx = jnp.asarray(observed)
    means, variances = gmm.means[:, idx], gmm.variances[:, idx]
    quad = jnp.where(gmm.mask, -0.5 * _maha(x_obs, means, variances), -jnp.inf)
    quad = quad - jnp.max(quad, axis=-1, keepdims=True)  # all -inf or NaN -> NaN -> fallback
    lw = jnp.where(
        gmm.mask, gmm.log_weights - 0.5 * jnp.sum(jnp.log(variances), axis=-1) + quad, -jnp.inf
    )
    ok = jnp.isfinite(jnp.max(lw, axis=-1, keepdims=True))
    return jnp.where(ok, lw, gmm.log_weights)


def _free_dims(observed: tuple[int, ...], size: int) -> tuple[int, ...]:
    return tuple(d for d in range(size) if d not in observed)


# --------------------------------------------------------------------------------------------
# Densities, sampling, marginals and conditionals.


_component_log_prob_jit = jax.jit(_component_log_prob)


@jax.jit
def _log_prob(gmm: GMM, x: Array) -> Array:
    return jax.nn.logsumexp(_component_log_prob(gmm, x), axis=-1)


def component_log_prob(gmm: GMM, x: Float[ArrayLike, "*batch D"]) -> Float[Array, "*batch K"]:
    """``log lambda^k + log N(x; mu^k, diag(var^k))`` per component; ``-inf`` where masked.

    Args:
        gmm: the mixture (K components, dimension D).
        x: points (..., D).
    """
    dims: dict[str, int] = {}
    _check_gmm(gmm, dims)
    x = check_array("x", x, (..., "D"), dims=dims)
    return _component_log_prob_jit(gmm, x)


def log_prob(gmm: GMM, x: Float[ArrayLike, "*batch D"]) -> Float[Array, "*batch"]:
    """Mixture log-density ``log sum_k lambda^k N(x; mu^k, diag(var^k))`` by logsumexp.

    Args:
        gmm: the mixture.
        x: points (..., D).

    Returns:
        ``(...)`` log-densities (natural log, per unit state volume).
    """
    dims: dict[str, int] = {}
    _check_gmm(gmm, dims)
    x = check_array("x", x, (..., "D"), dims=dims)
    return _log_prob(gmm, x)


@partial(jax.jit, static_argnames="n")
def _sample(gmm: GMM, key: Array, n: int) -> tuple[Array, Array]:
    return _draw(key, gmm.log_weights, gmm.means, gmm.variances, (n,))


def sample(gmm: GMM, key: Array, n: int) -> tuple[Float[Array, "n D"], Int[Array, " n"]]:
    """Draw ``n`` samples: a component ``k ~ lambda`` (active ones only), then ``N(mu^k, var^k)``.

    Returns:
        ``(samples (n, D), component (n,))``, the component each sample came from.
    """
    _check_gmm(gmm, {})
    key = check_key("key", key)
    n = check_int("n", n, minimum=1)
    return _sample(gmm, key, n)


@partial(jax.jit, static_argnames="dims")
def _marginal(gmm: GMM, dims: tuple[int, ...]) -> GMM:
    idx = jnp.asarray(dims)
    return GMM(gmm.weights, gmm.means[:, idx], gmm.variances[:, idx], gmm.mask)


def marginal(gmm: GMM, dims: Sequence[int]) -> GMM:
    """The marginal mixture over the dimensions ``dims`` (a static tuple of indices, in order).

    With diagonal covariances this keeps every weight and selects the columns of the means and
    variances (for the joint model of paper 000 sec. 2, ``marginal(gmm, child_dims)`` is
    ``p(x_i | theta_ij)``).
    """
    _check_gmm(gmm, {})
    return _marginal(gmm, _check_dims("dims", dims, gmm.dim))


@partial(jax.jit, static_argnames="observed_dims")
def _condition(gmm: GMM, x_obs: Array, observed_dims: tuple[int, ...]) -> GMM:
    lw = _conditional_log_weights(gmm, x_obs, observed_dims)
    weights = _renormalise(jnp.exp(lw - jnp.max(lw)), gmm.mask)
    free = jnp.asarray(_free_dims(observed_dims, gmm.dim))
    return GMM(weights, gmm.means[:, free], gmm.variances[:, free], gmm.mask)


def condition(gmm: GMM, x_obs: Float[ArrayLike, " d_j"], observed_dims: Sequence[int]) -> GMM:
    """The conditional ``p(x_i | x_j)`` of a joint mixture ``p(x_i, x_j)`` (paper 000 sec. 2).

    With ``Sigma^k = diag(Lambda_ii^k, Lambda_jj^k)`` the conditional is again a mixture with the
    components' ``(mu_i^k, Lambda_ii^k)`` and weights
    ``lambda_i^k propto lambda^k N(x_j; mu_j^k, Lambda_jj^k)``, computed in log space. If x_j is
    so far from every component that all these underflow past float range, the prior weights
    are kept (never NaN). Masked components stay masked. Batch over many ``x_obs`` with
    ``jax.vmap(condition, in_axes=(None, 0, None))``, or draw from the batch directly with
    :func:`sample_conditional`.

    Args:
        gmm: the joint mixture over D dimensions.
        x_obs: ``(d_j,)`` observed values of the dimensions ``observed_dims``, in that order.
        observed_dims: static tuple of ``d_j`` distinct indices, a proper subset of range(D).

    Returns:
        A mixture over the remaining ``D - d_j`` dimensions, in increasing index order.
    """
    _check_gmm(gmm, {})
    observed = _check_dims("observed_dims", observed_dims, gmm.dim, proper=True)
    x_obs = check_array("x_obs", x_obs, (len(observed),))
    return _condition(gmm, x_obs, observed)


@partial(jax.jit, static_argnames="observed_dims")
def _sample_conditional(gmm: GMM, key: Array, x_obs: Array, observed_dims: tuple[int, ...]):
    lw = _conditional_log_weights(gmm, x_obs, observed_dims)
    free = jnp.asarray(_free_dims(observed_dims, gmm.dim))
    return _draw(key, lw, gmm.means[:, free], gmm.variances[:, free], x_obs.shape[:1])


def sample_conditional(
    gmm: GMM, key: Array, x_obs: Float[ArrayLike, "N d_j"], observed_dims: Sequence[int]
) -> tuple[Float[Array, "N d_i"], Int[Array, " N"]]:
    """One draw from ``p(x_i | x_j^n)`` for each of ``N`` parent states (paper 000 sec. 3).

    This is the ancestral-sampling step of the outward messages: for every parent sample the
    component is drawn from the conditional weights of :func:`condition`, then the child state
    from ``N(mu_i^k, Lambda_ii^k)``, without materialising ``N`` conditional mixtures.

    Returns:
        ``(samples (N, d_i), component (N,))``; ``d_i = D - d_j`` in increasing index order.
    """
    _check_gmm(gmm, {})
    key = check_key("key", key)
    observed = _check_dims("observed_dims", observed_dims, gmm.dim, proper=True)
    x_obs = check_array("x_obs", x_obs, (None, len(observed)))
    return _sample_conditional(gmm, key, x_obs, observed)


# --------------------------------------------------------------------------------------------
# Moment matching, entropy and KL divergences.


@jax.jit
def _moment_match(gmm: GMM) -> Gaussian:
    w = gmm.weights
    means = jnp.where(gmm.mask[:, None], gmm.means, 0.0)
    mean = w @ means
    diff = means - mean
    cov = jnp.diag(w @ jnp.where(gmm.mask[:, None], gmm.variances, 0.0))
    return Gaussian(mean, cov + jnp.einsum("k,ki,kj->ij", w, diff, diff))


def moment_match(gmm: GMM) -> Gaussian:
    """The single Gaussian with the mixture's mean and covariance (paper 000 eqs. 6-7).

    ``mu_hat = sum_k lambda^k mu^k`` and
    ``Lambda_hat = sum_k lambda^k (Lambda^k + (mu^k - mu_hat)(mu^k - mu_hat)^T)`` (full).
    """
    _check_gmm(gmm, {})
    return _moment_match(gmm)


def _entropy(cov: Array) -> Array:
    d = cov.shape[-1]
    return 0.5 * (d * (1.0 + _LOG_2PI) + jnp.linalg.slogdet(cov)[1])


_entropy_jit = jax.jit(_entropy)


@jax.jit
def _gmm_entropy(gmm: GMM) -> Array:
    return _entropy(_moment_match(gmm).cov)


def gaussian_entropy(cov: Float[ArrayLike, "*batch d d"]) -> Float[Array, "*batch"]:
    """Differential entropy ``h = ln sqrt((2 pi e)^d |Lambda|)`` of a Gaussian (nats).

    Args:
        cov: ``(..., d, d)`` symmetric positive-definite covariance(s).
    """
    cov = check_array("cov", cov, (..., "d", "d"))
    return _entropy_jit(cov)


def entropy(gmm: GMM) -> Float[Array, ""]:
    """Approximate mixture entropy: that of its moment-matched Gaussian (paper 000 sec. 3).

    Paper 000 uses ``h(theta_ij)`` of the child marginal to allocate samples
    (``N_i propto exp(h)``); call ``entropy(marginal(gmm, child_dims))`` for that.
    """
    _check_gmm(gmm, {})
    return _gmm_entropy(gmm)


def _kl_diag(mean_f: Array, var_f: Array, mean_g: Array, var_g: Array) -> Array:
    ratio = var_f / var_g
    return 0.5 * jnp.sum(ratio + (mean_g - mean_f) ** 2 / var_g - 1.0 - jnp.log(ratio), axis=-1)


_kl_diag_jit = jax.jit(_kl_diag)


def kl_diag(
    mean_f: Float[ArrayLike, "*batch d"],
    var_f: Float[ArrayLike, "*batch d"],
    mean_g: Float[ArrayLike, "*batch d"],
    var_g: Float[ArrayLike, "*batch d"],
) -> Float[Array, "*batch"]:
    """``KL(f || g) = E_f[ln f - ln g]`` between diagonal Gaussians (nats).

    ``f = N(mean_f, diag(var_f))`` is the reference (the expectation is under ``f``),
    ``g = N(mean_g, diag(var_g))``:
    ``0.5 sum_d [var_f/var_g + (mean_g - mean_f)^2/var_g - 1 - ln(var_f/var_g)]``.
    Leading batch axes are allowed (all four arguments share one shape).
    """
    dims: dict[str, int] = {}
    spec = (..., "d")
    mean_f = check_array("mean_f", mean_f, spec, dims=dims)
    var_f = check_array("var_f", var_f, spec, dims=dims, positive=True)
    mean_g = check_array("mean_g", mean_g, spec, dims=dims)
    var_g = check_array("var_g", var_g, spec, dims=dims, positive=True)
    shapes = {a.shape for a in (mean_f, var_f, mean_g, var_g)}
    if len(shapes) != 1:
        raise ValueError(f"mean_f, var_f, mean_g, var_g: expected one common shape, got {shapes}")
    return _kl_diag_jit(mean_f, var_f, mean_g, var_g)


@jax.jit
def _kl_full(mean_f: Array, cov_f: Array, mean_g: Array, cov_g: Array) -> Array:
    chol_f = jnp.linalg.cholesky(cov_f)
    chol_g = jnp.linalg.cholesky(cov_g)
    solve = partial(jax.scipy.linalg.solve_triangular, chol_g, lower=True)
    trace = jnp.sum(solve(chol_f) ** 2)  # tr(cov_g^-1 cov_f)
    maha = jnp.sum(solve(mean_g - mean_f) ** 2)
    logdet = 2.0 * jnp.sum(jnp.log(jnp.diag(chol_g)) - jnp.log(jnp.diag(chol_f)))
    return 0.5 * (trace + maha - mean_f.shape[-1] + logdet)


def kl_full(
    mean_f: Float[ArrayLike, " d"],
    cov_f: Float[ArrayLike, "d d"],
    mean_g: Float[ArrayLike, " d"],
    cov_g: Float[ArrayLike, "d d"],
) -> Float[Array, ""]:
    """``KL(f || g) = E_f[ln f - ln g]`` between full-covariance Gaussians (nats).

    ``0.5 [tr(cov_g^-1 cov_f) + (mean_g - mean_f)^T cov_g^-1 (mean_g - mean_f) - d
    + ln|cov_g| - ln|cov_f|]`` via Cholesky factors. Batch with ``jax.vmap``.

    Raises:
        ValueError: for mismatched shapes, non-finite values or a covariance that is not
            symmetric positive definite.
    """
    dims: dict[str, int] = {}
    mean_f = check_array("mean_f", mean_f, ("d",), dims=dims)
    cov_f = check_array("cov_f", cov_f, ("d", "d"), dims=dims)
    mean_g = check_array("mean_g", mean_g, ("d",), dims=dims)
    cov_g = check_array("cov_g", cov_g, ("d", "d"), dims=dims)
    for name, cov in (("cov_f", cov_f), ("cov_g", cov_g)):
        values = host_values(cov)
        if values is not None:
            symmetric = np.allclose(values, values.T, rtol=1e-5, atol=1e-6)
            if not symmetric or np.any(np.linalg.eigvalsh(values.astype(np.float64)) <= 0):
                raise ValueError(f"{name}: expected a symmetric positive-definite matrix")
    return _kl_full(mean_f, cov_f, mean_g, cov_g)
