"""Re-estimating a mixture from tagged weighted samples: the KL-weighted update and pruning.

The hierarchical search of paper 000 (sec. 3) draws child states from a limb mixture, each
tagged with the component it came from, weighs them by the image likelihood, and then updates
the mixture from its own samples: :func:`reestimate` computes every component's weighted and
uniform-weight estimates, :func:`kl_update` blends them into the current model by eq. 8 (each
component moves towards its estimate by ``exp(-KL)``, so a component whose samples already
describe it well moves most), and :func:`prune` masks components whose weight has fallen below
a threshold. Shapes stay static: pruning only clears bits of :attr:`GMM.mask`.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jaxtyping import Array, ArrayLike, Float, Int

from jaxpose._checks import check_array, check_int, check_nonnegative, host_values
from jaxpose.core.gmm import (
    GMM,
    Scalar,
    _check_dims,
    _check_gmm,
    _check_var_floor,
    _kl_diag,
    _renormalise,
    _weighted_moments,
)

__all__ = ["ComponentEstimate", "KLUpdate", "reestimate", "kl_update", "prune"]


class ComponentEstimate(NamedTuple):
    """Per-component estimates from tagged samples (paper 000 sec. 3).

    Attributes:
        weight: ``(K,)`` ``lambda_est^k``, the summed normalised sample weight of the samples
            drawn from component ``k`` (normalised over all ``N`` samples).
        mean: ``(K, d)`` weighted mean ``mu_est^k`` (0 where the component has no weight).
        variance: ``(K, d)`` weighted diagonal variance ``Lambda_est^k``, floored.
        mean_uni: ``(K, d)`` mean of the same samples with uniform weights, ``mu_uni^k``.
        variance_uni: ``(K, d)`` uniform-weight diagonal variance ``Lambda_uni^k``, floored.
        count: ``(K,)`` number of samples tagged with each component (float).
    """

    weight: Float[Array, " K"]
    mean: Float[Array, "K d"]
    variance: Float[Array, "K d"]
    mean_uni: Float[Array, "K d"]
    variance_uni: Float[Array, "K d"]
    count: Float[Array, " K"]


class KLUpdate(NamedTuple):
    """Result of :func:`kl_update` (paper 000 eq. 8).

    Attributes:
        gmm: the updated mixture (same shapes and mask as the input).
        blend: ``(K,)`` the factor ``w^k = exp(-KL(theta_t^k || theta_uni^k))`` used for each
            component, 0 for components that were masked or received no samples.
        kl: ``(K,)`` ``KL(theta_t^k || theta_uni^k)`` over the updated dimensions (nats);
            meaningless where ``blend`` was forced to 0.
    """

    gmm: GMM
    blend: Float[Array, " K"]
    kl: Float[Array, " K"]


def _reestimate(
    samples: Array, component: Array, sample_weights: Array, k: int, var_floor: Array
) -> ComponentEstimate:
    onehot = jax.nn.one_hot(component, k, dtype=samples.dtype)  # out-of-range tags: zero rows
    total = jnp.sum(sample_weights)
    normalised = sample_weights / jnp.where(total > 0, total, 1.0)
    weighted = onehot * normalised[:, None]
    weight, mean, variance = _weighted_moments(samples, weighted, var_floor, component)
    count, mean_uni, variance_uni = _weighted_moments(samples, onehot, var_floor, component)
    return ComponentEstimate(weight, mean, variance, mean_uni, variance_uni, count)


_reestimate_jit = jax.jit(_reestimate, static_argnums=3)


def _check_tagged(samples, component, sample_weights, d: int | None):
    dims: dict[str, int] = {}
    samples = check_array("samples", samples, ("N", d if d is not None else "d"), dims=dims)
    component = check_array("component", component, ("N",), dims=dims, dtype="int")
    sample_weights = check_array(
        "sample_weights", sample_weights, ("N",), dims=dims, nonnegative=True
    )
    weights_np = host_values(sample_weights)
    if weights_np is not None and not weights_np.sum() > 0:
        raise ValueError("sample_weights: expected a positive sum")
    return samples, component, sample_weights


def reestimate(
    samples: Float[ArrayLike, "N d"],
    component: Int[ArrayLike, " N"],
    sample_weights: Float[ArrayLike, " N"],
    num_components: int,
    *,
    var_floor: Scalar = 1e-6,
) -> ComponentEstimate:
    """Per-component ``{lambda, mu, Lambda}_est`` and ``{mu, Lambda}_uni`` (paper 000 sec. 3).

    Args:
        samples: ``(N, d)`` samples (e.g. child states ``x_i``).
        component: ``(N,)`` int, the component each sample was drawn from; tags outside
            ``[0, num_components)`` are ignored (use them, or weight 0, for padding rows).
        sample_weights: ``(N,)`` non-negative weights (beliefs), normalised here over all N.
        num_components: ``K``.
        var_floor: lower bound applied to both variance estimates.
    """
    samples, component, sample_weights = _check_tagged(samples, component, sample_weights, None)
    k = check_int("num_components", num_components, minimum=1)
    floor = _check_var_floor(var_floor)
    return _reestimate_jit(samples, component, sample_weights, k, floor)


@partial(jax.jit, static_argnames="dims")
def _kl_update(gmm, samples, component, sample_weights, var_floor, dims) -> KLUpdate:
    idx = jnp.asarray(dims)
    est = _reestimate(samples, component, sample_weights, gmm.num_components, var_floor)
    mean_t, var_t = gmm.means[:, idx], gmm.variances[:, idx]
    kl = _kl_diag(mean_t, var_t, est.mean_uni, est.variance_uni)
    update = gmm.mask & (est.count > 0)
    blend = jnp.where(update, jnp.exp(-kl), 0.0)
    # A component whose samples all have zero weight keeps its mean and variance (eq. 8 with
    # est = current); its weight still blends towards lambda_est = 0.
    has_mass = (est.weight > 0)[:, None]
    b = blend[:, None]
    mean = mean_t + b * (jnp.where(has_mass, est.mean, mean_t) - mean_t)
    var = (1.0 - b) * var_t + b * jnp.where(has_mass, est.variance, var_t)
    var = jnp.where(update[:, None], jnp.maximum(var, var_floor), var_t)
    weights = (1.0 - blend) * gmm.weights + blend * est.weight
    new = GMM(
        _renormalise(weights, gmm.mask),
        gmm.means.at[:, idx].set(mean),
        gmm.variances.at[:, idx].set(var),
        gmm.mask,
    )
    return KLUpdate(new, blend, kl)


def kl_update(
    gmm: GMM,
    samples: Float[ArrayLike, "N d"],
    component: Int[ArrayLike, " N"],
    sample_weights: Float[ArrayLike, " N"],
    *,
    dims: Sequence[int] | None = None,
    var_floor: Scalar = 1e-6,
) -> KLUpdate:
    """The KL-weighted model update of paper 000 eq. 8.

    For every active component ``k`` that received samples, the estimates of
    :func:`reestimate` are blended with the current parameters ``theta_t^k``:
    ``theta_{t+1}^k = (1 - w^k) theta_t^k + w^k theta_est^k`` for ``lambda^k``, the means and the
    variances, with ``w^k = exp(-KL(theta_t^k || theta_uni^k))`` (the current component is the
    first argument of the KL, as in the paper). Components that are masked or received no
    samples keep their parameters; the weights are renormalised afterwards, and the variance
    floor is applied to the updated variances.

    Args:
        gmm: the mixture, e.g. the joint ``p(x_i, x_j)`` over D dimensions.
        samples: ``(N, d)`` samples of the updated dimensions only (the child block ``x_i``).
        component: ``(N,)`` int, the component each sample came from.
        sample_weights: ``(N,)`` non-negative sample weights (beliefs, after annealing).
        dims: static tuple of the ``d`` dimensions of ``gmm`` that ``samples`` hold; only
            these means/variances change (paper 000 updates ``{lambda_ij, mu_i, Lambda_ii}``).
            Default: all D dimensions.
        var_floor: lower bound for the updated variances.
    """
    _check_gmm(gmm, {})
    dims = tuple(range(gmm.dim)) if dims is None else _check_dims("dims", dims, gmm.dim)
    samples, component, sample_weights = _check_tagged(
        samples, component, sample_weights, len(dims)
    )
    floor = _check_var_floor(var_floor)
    return _kl_update(gmm, samples, component, sample_weights, floor, dims)


@jax.jit
def _prune(gmm: GMM, threshold: Array) -> GMM:
    keep = gmm.mask & (gmm.weights >= threshold)
    best = jnp.argmax(jnp.where(gmm.mask, gmm.weights, -jnp.inf))
    keep = jnp.where(jnp.any(keep), keep, jnp.arange(gmm.num_components) == best)
    return GMM(_renormalise(gmm.weights, keep), gmm.means, gmm.variances, keep)


def prune(gmm: GMM, threshold: Scalar) -> GMM:
    """Mask components whose normalised weight is below ``threshold`` (paper 000 sec. 3).

    Shapes are unchanged; the surviving weights are renormalised. If every active component
    falls below the threshold, the heaviest one is kept, so a mixture is never emptied.

    Args:
        threshold: in ``[0, 1)``.
    """
    _check_gmm(gmm, {})
    check_nonnegative("threshold", threshold)
    threshold_np = host_values(threshold)
    if threshold_np is not None and float(threshold_np) >= 1:
        raise ValueError(f"threshold: expected a number in [0, 1), got {float(threshold_np)}")
    return _prune(gmm, jnp.asarray(threshold, dtype=gmm.weights.dtype))
