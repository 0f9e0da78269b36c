"""PCA against scikit-learn, and the ridge map of paper 002 eq. 1 against closed-form lstsq."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.decomposition import PCA as SkPCA
from sklearn.linear_model import Ridge

from jaxpose.core.pca import PCA, fit_pca, n_components_for_variance, ridge_map


def _correlated_data(n=200, d=6, seed=0):
    rng = np.random.default_rng(seed)
    mixing = rng.normal(size=(d, d)) * np.array([3.0, 2.0, 1.0, 0.5, 0.2, 0.1])[:d]
    return rng.normal(size=(n, d)) @ mixing.T + rng.normal(size=d)


def test_fit_matches_sklearn_up_to_sign():
    x = _correlated_data()
    ours = fit_pca(x, 4)
    ref = SkPCA(n_components=4, svd_solver="full").fit(x)
    signs = np.sign(np.sum(np.asarray(ours.components) * ref.components_, axis=1))
    np.testing.assert_allclose(
        np.asarray(ours.components) * signs[:, None], ref.components_, atol=1e-4
    )
    np.testing.assert_allclose(ours.explained_variance, ref.explained_variance_, rtol=1e-4)
    np.testing.assert_allclose(
        ours.explained_variance_ratio, ref.explained_variance_ratio_, rtol=1e-4
    )
    np.testing.assert_allclose(ours.project(x) * signs, ref.transform(x), rtol=1e-3, atol=1e-3)


def test_components_orthonormal_and_signs_deterministic():
    x = _correlated_data(seed=1)
    pca = fit_pca(x)
    np.testing.assert_allclose(pca.components @ pca.components.T, np.eye(6), atol=1e-5)
    pivots = np.take_along_axis(
        np.asarray(pca.components), np.argmax(np.abs(pca.components), axis=1)[:, None], axis=1
    )
    assert np.all(pivots > 0)


def test_full_rank_reconstruction_is_exact_and_truncated_matches_sklearn():
    x = _correlated_data(seed=2)
    full = fit_pca(x)
    np.testing.assert_allclose(full.reconstruct(full.project(x)), x, atol=1e-4)
    ours = fit_pca(x, 2)
    ref = SkPCA(n_components=2, svd_solver="full").fit(x)
    np.testing.assert_allclose(
        ours.reconstruct(ours.project(x)), ref.inverse_transform(ref.transform(x)), atol=1e-3
    )


@pytest.mark.parametrize("fraction", [0.5, 0.8, 0.94, 0.99])
def test_variance_fraction_matches_sklearn(fraction):
    x = _correlated_data(seed=3)
    ref = SkPCA(n_components=fraction, svd_solver="full").fit(x)
    assert fit_pca(x, variance_fraction=fraction).n_components == ref.n_components_
    assert n_components_for_variance(ref.explained_variance_ratio_, fraction) == ref.n_components_


def test_clamp_to_k_standard_deviations():
    x = _correlated_data(seed=4)
    pca = fit_pca(x, 3)
    coeffs = jnp.array([[10.0, -10.0, 0.1], [-100.0, 0.0, 100.0]]) * pca.std
    clamped = pca.clamp(coeffs, 2.0)
    expected = np.clip(np.asarray(coeffs), -2 * np.asarray(pca.std), 2 * np.asarray(pca.std))
    np.testing.assert_allclose(clamped, expected, rtol=1e-6)


def test_project_works_under_jit_and_vmap():
    x = _correlated_data(seed=5)
    pca = fit_pca(x, 3)
    batched = jax.jit(jax.vmap(pca.project))(jnp.asarray(x[:7]))
    np.testing.assert_allclose(batched, pca.project(x[:7]), atol=1e-5)


def test_pca_is_a_pytree():
    pca = fit_pca(_correlated_data(seed=6), 2)
    leaves = jax.tree_util.tree_leaves(pca)
    assert len(leaves) == 4 and isinstance(pca, PCA)


def test_ridge_map_zero_lambda_is_least_squares():
    rng = np.random.default_rng(7)
    inputs = rng.uniform(0.1, 0.6, size=(50, 3))  # [l, r1, r2] in metres
    true_m = rng.normal(size=(4, 4))
    targets = np.c_[inputs, np.ones(50)] @ true_m.T + 0.01 * rng.normal(size=(50, 4))
    m = ridge_map(targets, inputs)
    design = np.c_[inputs, np.ones(50)]
    ref = np.linalg.lstsq(design, targets, rcond=None)[0].T
    np.testing.assert_allclose(m, ref, rtol=2e-3, atol=2e-3)


@pytest.mark.parametrize("lam", [0.1, 5.0])
def test_ridge_map_matches_augmented_lstsq_and_sklearn(lam):
    rng = np.random.default_rng(8)
    inputs = rng.normal(size=(40, 3))
    targets = rng.normal(size=(40, 5))
    m = np.asarray(ridge_map(targets, inputs, lam))
    design = np.c_[inputs, np.ones(40)]
    # min ||design M^T - targets||^2 + lam ||M||^2  ==  lstsq on [design; sqrt(lam) I].
    stacked = np.r_[design, np.sqrt(lam) * np.eye(4)]
    ref = np.linalg.lstsq(stacked, np.r_[targets, np.zeros((4, 5))], rcond=None)[0].T
    np.testing.assert_allclose(m, ref, rtol=1e-4, atol=1e-5)
    sk = Ridge(alpha=lam, fit_intercept=False).fit(design, targets)
    np.testing.assert_allclose(m, sk.coef_, rtol=1e-4, atol=1e-5)
    # The paper's use: predict coefficients from [l, r1, r2, 1].
    np.testing.assert_allclose(m @ np.r_[inputs[0], 1.0], sk.predict(design[:1])[0], atol=1e-4)


def test_bad_input():
    x = _correlated_data(n=10, d=3)
    with pytest.raises(ValueError, match="x: expected shape"):
        fit_pca(x[:, 0])
    with pytest.raises(ValueError, match="x: expected at least 2 samples"):
        fit_pca(x[:1])
    with pytest.raises(ValueError, match="x: contains NaN"):
        fit_pca(np.where(np.eye(10, 3) > 0, np.nan, x))
    with pytest.raises(ValueError, match="n_components: expected at most"):
        fit_pca(x, 4)
    with pytest.raises(ValueError, match="n_components: expected an integer >= 1"):
        fit_pca(x, 0)
    with pytest.raises(ValueError, match="give at most one"):
        fit_pca(x, 2, variance_fraction=0.9)
    with pytest.raises(ValueError, match="fraction: expected a number in"):
        fit_pca(x, variance_fraction=1.5)
    pca = fit_pca(x, 2)
    with pytest.raises(ValueError, match=r"x: expected shape \(\.\.\., 3\)"):
        pca.project(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"coefficients: expected shape \(\.\.\., 2\)"):
        pca.reconstruct(np.zeros(3))
    with pytest.raises(ValueError, match="num_std: expected a positive number"):
        pca.clamp(np.zeros(2), -1.0)
    with pytest.raises(ValueError, match="inputs: expected shape"):
        ridge_map(np.zeros((10, 2)), np.zeros((9, 3)))
    with pytest.raises(ValueError, match="regularization: expected a non-negative"):
        ridge_map(np.zeros((10, 2)), np.zeros((10, 3)), -1.0)
    with pytest.raises(ValueError, match="inputs: ordinary least squares"):
        ridge_map(np.zeros((3, 2)), np.ones((3, 3)))
