"""Principal component analysis and the ridge-regression map of paper 002.

Paper 002 (Kanaujia et al.) models skeletons, coarse cylinder shapes and detailed part shapes
with PCA subspaces (sec. 3: "a 5 dimensional PCA subspace, capturing 94% of the variability"),
keeps shape coefficients within a range of variance (sec. 6) and maps coarse cylinder dimensions
``[l, r1, r2, 1]`` of a part to its detailed-shape PCA coefficients with a ridge regression
(eq. 1). This module provides those three pieces:

* :func:`fit_pca` -> :class:`PCA`: fit by SVD of the centred data; ``project``, ``reconstruct``,
  ``clamp`` (coefficients to +-k standard deviations) and the explained variance;
* :func:`n_components_for_variance`: the smallest number of components that explains a
  given fraction of the variance;
* :func:`ridge_map`: the regression matrix ``M`` of eq. 1.
"""

from __future__ import annotations

from functools import partial

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float

from jaxpose._checks import check_array, check_int, check_nonnegative, check_positive

__all__ = ["PCA", "fit_pca", "n_components_for_variance", "ridge_map"]


class PCA(eqx.Module):
    """A fitted PCA subspace.

    Attributes:
        mean: ``(D,)`` data mean.
        components: ``(k, D)`` orthonormal principal axes, rows sorted by decreasing variance;
            the sign of each row is fixed so that its largest-magnitude entry is positive.
        explained_variance: ``(k,)`` variance of the data along each axis (unbiased, divided by
            ``N - 1``), in squared data units.
        total_variance: scalar, the summed variance of all ``D`` dimensions.
    """

    mean: Float[Array, " D"]
    components: Float[Array, "k D"]
    explained_variance: Float[Array, " k"]
    total_variance: Float[Array, ""]

    @property
    def n_components(self) -> int:
        return self.components.shape[0]

    @property
    def explained_variance_ratio(self) -> Float[Array, " k"]:
        """Fraction of the total variance explained by each component."""
        return self.explained_variance / self.total_variance

    @property
    def std(self) -> Float[Array, " k"]:
        """Standard deviation of the data along each component."""
        return jnp.sqrt(self.explained_variance)

    def project(self, x: Float[ArrayLike, "*batch D"]) -> Float[Array, "*batch k"]:
        """PCA coefficients ``(x - mean) @ components.T`` of data ``x`` (..., D)."""
        x = check_array("x", x, (..., self.mean.shape[0]))
        return (x - self.mean) @ self.components.T

    def reconstruct(self, coefficients: Float[ArrayLike, "*batch k"]) -> Float[Array, "*batch D"]:
        """Data-space points ``mean + coefficients @ components`` from coefficients (..., k)."""
        coefficients = check_array("coefficients", coefficients, (..., self.n_components))
        return self.mean + coefficients @ self.components

    def clamp(
        self, coefficients: Float[ArrayLike, "*batch k"], num_std: float | int = 3.0
    ) -> Float[Array, "*batch k"]:
        """Clip coefficients to ``+- num_std`` standard deviations of each component.

        This is how paper 002 sec. 6 keeps a fitted shape valid: "ensuring the PCA coefficients
        of the shape (when projected to the subspace) to lie within a range of variance".
        """
        coefficients = check_array("coefficients", coefficients, (..., self.n_components))
        check_positive("num_std", num_std)
        bound = num_std * self.std
        return jnp.clip(coefficients, -bound, bound)


@partial(jax.jit, static_argnames="n_components")
def _fit(x: Float[Array, "N D"], n_components: int) -> PCA:
    mean = x.mean(axis=0)
    centred = x - mean
    _, singular_values, vt = jnp.linalg.svd(centred, full_matrices=False)
    # Deterministic signs: the largest-magnitude entry of every axis is positive.
    pivot = jnp.take_along_axis(vt, jnp.argmax(jnp.abs(vt), axis=1)[:, None], axis=1)
    vt = vt * jnp.where(pivot < 0, -1.0, 1.0)
    dof = max(x.shape[0] - 1, 1)
    variance = singular_values**2 / dof
    total = jnp.sum(centred**2) / dof
    return PCA(mean, vt[:n_components], variance[:n_components], total)


def fit_pca(
    x: Float[ArrayLike, "N D"],
    n_components: int | None = None,
    *,
    variance_fraction: float | None = None,
) -> PCA:
    """Fit PCA to data ``x`` (N, D) by the SVD of the centred data.

    Give at most one of ``n_components`` (an integer in ``[1, min(N, D)]``) and
    ``variance_fraction`` (keep the fewest components whose explained variance reaches that
    fraction, in ``(0, 1]``, as paper 002 sec. 3 does with 94% for skeletons). With neither, all
    ``min(N, D)`` components are kept.

    Raises:
        ValueError: if ``x`` is not a finite (N, D) array with N >= 2, or the component count or
            fraction is impossible.
    """
    x = check_array("x", x, ("N", "D"))
    n, d = x.shape
    if n < 2:
        raise ValueError(f"x: expected at least 2 samples (rows), got {n}")
    max_components = min(n, d)
    if n_components is not None and variance_fraction is not None:
        raise ValueError("n_components, variance_fraction: give at most one of them")
    if n_components is not None:
        check_int("n_components", n_components, minimum=1)
        if n_components > max_components:
            raise ValueError(
                f"n_components: expected at most min(N, D) = {max_components}, got {n_components}"
            )
    full = _fit(x, max_components)
    if variance_fraction is not None:
        n_components = n_components_for_variance(full.explained_variance_ratio, variance_fraction)
    if n_components is None or n_components == max_components:
        return full
    return PCA(
        full.mean,
        full.components[:n_components],
        full.explained_variance[:n_components],
        full.total_variance,
    )


def n_components_for_variance(
    explained_variance_ratio: Float[ArrayLike, " k"], fraction: float
) -> int:
    """Fewest leading components whose cumulative explained-variance ratio reaches ``fraction``.

    Args:
        explained_variance_ratio: ``(k,)`` per-component ratios in decreasing order.
        fraction: target in ``(0, 1]``; a tiny tolerance absorbs float32 rounding at 1.

    Returns:
        A Python ``int`` in ``[1, k]`` (``k`` when the ratios never reach ``fraction``).
    """
    ratio = np.asarray(check_array("explained_variance_ratio", explained_variance_ratio, (None,)))
    check_positive("fraction", fraction)
    if fraction > 1:
        raise ValueError(f"fraction: expected a number in (0, 1], got {fraction}")
    cumulative = np.cumsum(ratio, dtype=np.float64)
    reached = np.nonzero(cumulative >= fraction - 1e-6)[0]
    return int(reached[0] + 1) if reached.size else int(ratio.size)


@jax.jit
def _ridge(targets: Float[Array, "N k"], design: Float[Array, "N m"], lam: Array) -> Array:
    gram = design.T @ design + lam * jnp.eye(design.shape[1], dtype=design.dtype)
    # M = P^T L^T (L L^T + lam I)^-1 with L = design^T; solve instead of inverting.
    return jnp.linalg.solve(gram, design.T @ targets).T


def ridge_map(
    targets: Float[ArrayLike, "N k"],
    inputs: Float[ArrayLike, "N m"],
    regularization: float = 0.0,
    *,
    add_bias: bool = True,
) -> Float[Array, "k m_out"]:
    """Ridge-regression map from ``inputs`` to ``targets`` (paper 002 eq. 1).

    Paper 002 learns, for each body part ``i``, the linear map ``M`` with
    ``M [l, r1, r2, 1]^T = [P_1 ... P_k]^T`` from the part's cylinder dimensions to its detailed
    shape PCA coefficients, "as a pseudo-inverse: M = P (L L^T + lambda I)^-1". Written with the
    dimensions spelt out (the printed equation drops a transpose of ``L``): with the ``N``
    training inputs as the columns of ``L`` (m+1, N), augmented by the constant 1, and the
    targets as the columns of ``P^T`` (k, N),

        M = P^T L^T (L L^T + lambda I)^-1,      shape (k, m+1),

    the minimiser of ``||M L - P^T||_F^2 + lambda ||M||_F^2``. The bias column is regularised
    like the others, exactly as in the paper's formula.

    Args:
        targets: ``(N, k)`` rows ``P_n`` (e.g. PCA coefficients of part shapes).
        inputs: ``(N, m)`` rows ``L_n`` (e.g. ``[l, r1, r2]`` in metres).
        regularization: ``lambda >= 0``. With 0 this is ordinary least squares and needs
            ``L L^T`` to be invertible.
        add_bias: append the constant 1 to every input (the paper's ``[l r1 r2 1]``).

    Returns:
        ``M`` of shape ``(k, m + 1)`` (or ``(k, m)`` without bias); predict with
        ``M @ [l, r1, r2, 1]``.
    """
    dims: dict[str, int] = {}
    targets = check_array("targets", targets, ("N", "k"), dims=dims)
    inputs = check_array("inputs", inputs, ("N", "m"), dims=dims)
    check_nonnegative("regularization", regularization)
    if add_bias:
        inputs = jnp.concatenate([inputs, jnp.ones_like(inputs[:, :1])], axis=1)
    if regularization == 0 and inputs.shape[0] < inputs.shape[1]:
        raise ValueError(
            f"inputs: ordinary least squares (regularization=0) needs at least {inputs.shape[1]} "
            f"samples for {inputs.shape[1]} input columns, got {inputs.shape[0]}"
        )
    return _ridge(targets, inputs, jnp.asarray(regularization, dtype=inputs.dtype))
