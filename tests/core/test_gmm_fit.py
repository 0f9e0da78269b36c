"""Weighted EM and k-means++ against scikit-learn, repeated rows and padded batches."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from sklearn.mixture import GaussianMixture

from jaxpose.core import gmm_fit as fit_module
from jaxpose.core.gmm import log_prob
from jaxpose.core.gmm_fit import fit_em, kmeans_plus_plus


def _blobs(centres, scales, n_per, seed):
    rng = np.random.default_rng(seed)
    centres, scales = np.asarray(centres, float), np.asarray(scales, float)
    noise = rng.normal(size=(len(centres), n_per, centres.shape[1]))
    parts = centres[:, None] + scales[:, None] * noise
    return rng.permutation(parts.reshape(-1, centres.shape[1]))


DATASETS = {
    "separated": lambda: _blobs(
        [[0, 0], [6, 1], [-3, 7]], [[1, 0.5], [0.7, 1.2], [0.5, 0.5]], 120, 0
    ),
    "overlapping": lambda: _blobs(
        [[0, 0], [1.2, 0.4], [-0.5, 1.0]], [[1, 0.8], [0.6, 1.0], [0.9, 0.4]], 150, 1
    ),
    "three_d": lambda: _blobs(
        [[0, 0, 0], [3, -2, 1], [1, 4, -3], [-4, 1, 2]],
        [[1, 1, 0.5], [0.5, 1, 1], [1, 0.3, 1], [0.8, 0.8, 0.8]],
        80,
        2,
    ),
}


@pytest.mark.parametrize("name", sorted(DATASETS))
def test_em_log_likelihood_matches_sklearn(name):
    x = DATASETS[name]()
    k = 4 if name == "three_d" else 3
    rng = np.random.default_rng(3)
    init = x[rng.choice(x.shape[0], k, replace=False)]
    gmm, res = fit_em(x, k, jax.random.key(0), init_means=init, max_iter=300, tol=1e-4)
    # The same start for scikit-learn: given means, equal weights, the data variance.
    sk = GaussianMixture(
        k,
        covariance_type="diag",
        means_init=init,
        weights_init=np.full(k, 1.0 / k),
        precisions_init=np.tile(1.0 / x.var(axis=0), (k, 1)),
        reg_covar=1e-6,
        tol=1e-4,
        max_iter=300,
        random_state=0,
    ).fit(x)
    ref = sk.score(x)
    assert bool(res.converged) and sk.converged_
    # Required: within 1%; with the same start the runs agree far closer (float32 rounding).
    assert abs(float(res.log_likelihood) - ref) < 1e-3 * abs(ref)
    np.testing.assert_allclose(
        float(jnp.mean(log_prob(gmm, x))), float(res.log_likelihood), rtol=1e-5
    )
    if name == "separated":
        order = np.argsort(np.asarray(gmm.means[:, 0]))
        sk_order = np.argsort(sk.means_[:, 0])
        np.testing.assert_allclose(gmm.means[order], sk.means_[sk_order], atol=1e-2)
        np.testing.assert_allclose(gmm.variances[order], sk.covariances_[sk_order], rtol=2e-2)
        np.testing.assert_allclose(gmm.weights[order], sk.weights_[sk_order], atol=1e-3)


def test_integer_weights_equal_repeated_rows():
    x = DATASETS["overlapping"]()[:90]
    counts = np.random.default_rng(4).integers(0, 4, size=90)
    init = x[[0, 1, 2]]
    kw = dict(init_means=init, max_iter=50, tol=1e-5)
    weighted, res_w = fit_em(x, 3, jax.random.key(0), sample_weights=counts.astype(float), **kw)
    repeated, res_r = fit_em(np.repeat(x, counts, axis=0), 3, jax.random.key(0), **kw)
    assert int(res_w.n_iter) == int(res_r.n_iter)
    np.testing.assert_allclose(res_w.log_likelihood, res_r.log_likelihood, rtol=1e-5)
    np.testing.assert_allclose(weighted.weights, repeated.weights, atol=1e-4)
    np.testing.assert_allclose(weighted.means, repeated.means, atol=1e-4)
    np.testing.assert_allclose(weighted.variances, repeated.variances, rtol=1e-3, atol=1e-5)


def test_vmap_over_padded_datasets_matches_a_loop():
    sizes = (40, 70)
    data = [DATASETS["separated"]()[:n] + i for i, n in enumerate(sizes)]
    inits = [d[:3] for d in data]
    x = np.zeros((2, 70, 2))
    w = np.zeros((2, 70))
    for i, d in enumerate(data):
        x[i, : len(d)] = d
        w[i, : len(d)] = 1.0
    keys = jax.random.split(jax.random.key(5), 2)

    def fit(xi, wi, key, init):
        return fit_em(xi, 3, key, sample_weights=wi, init_means=init, max_iter=100, tol=1e-5)

    batched, res = jax.vmap(fit)(x, w, keys, np.stack(inits))
    for i, d in enumerate(data):
        one, r1 = fit_em(d, 3, keys[i], init_means=inits[i], max_iter=100, tol=1e-5)
        assert int(res.n_iter[i]) == int(r1.n_iter)
        np.testing.assert_allclose(res.log_likelihood[i], r1.log_likelihood, rtol=1e-5)
        np.testing.assert_allclose(batched.means[i], one.means, atol=1e-4)
        np.testing.assert_allclose(batched.variances[i], one.variances, rtol=1e-3)
    # k-means++ seeding under vmap: the same as seeding each padded dataset alone.
    seeded = jax.vmap(lambda xi, wi, key: kmeans_plus_plus(xi, 3, key, sample_weights=wi))(
        x, w, keys
    )
    for i in range(2):
        np.testing.assert_array_equal(
            seeded[i], kmeans_plus_plus(x[i], 3, keys[i], sample_weights=w[i])
        )


def test_kmeans_plus_plus_picks_data_rows_covering_every_cluster():
    x = _blobs([[0, 0], [50, 0], [0, 50]], [[1, 1]] * 3, 60, 6)
    weights = np.ones(180)
    weights[:5] = 0.0  # rows with zero weight are never chosen
    centres = np.asarray(kmeans_plus_plus(x, 3, jax.random.key(7), sample_weights=weights))
    rows = [np.flatnonzero(np.all(np.isclose(x, c, atol=1e-6), axis=1)) for c in centres]
    assert all(r.size == 1 and r[0] >= 5 for r in rows)
    truth = np.array([[0, 0], [50, 0], [0, 50]])
    cluster = np.argmin(np.linalg.norm(centres[:, None] - truth, axis=-1), axis=1)
    assert sorted(cluster) == [0, 1, 2]
    gmm, res = fit_em(x, 3, jax.random.key(7))
    gap = np.linalg.norm(np.asarray(gmm.means)[:, None] - truth, axis=-1)
    assert np.all(gap.min(axis=0) < 0.5) and np.all(gap.min(axis=1) < 0.5)
    assert bool(res.converged)


def test_variance_floor_and_iteration_limit():
    rng = np.random.default_rng(8)
    x = np.stack([rng.normal(size=100), np.full(100, 2.0)], axis=1)
    gmm, res = fit_em(x, 2, jax.random.key(0), var_floor=1e-3)
    np.testing.assert_allclose(gmm.variances[:, 1], 1e-3, rtol=1e-6)
    _, limited = fit_em(x, 2, jax.random.key(0), max_iter=1, tol=0.0)
    assert int(limited.n_iter) == 1 and not bool(limited.converged)


def test_second_fit_with_new_data_does_not_retrace(trace_counter):
    traces = trace_counter(fit_module, "_e_step")
    rng = np.random.default_rng(9)
    fit_em(rng.normal(size=(47, 2)), 2, jax.random.key(0))
    first = len(traces)
    fit_em(rng.normal(size=(47, 2)) + 3.0, 2, jax.random.key(1), max_iter=20, tol=1e-2)
    assert first >= 1 and len(traces) == first


def _bad_cases():
    x = np.random.default_rng(10).normal(size=(6, 2))
    key = jax.random.key(0)
    return [
        (lambda: fit_em(x, 0, key), "k: expected an integer >= 1"),
        (lambda: fit_em(x, 7, key), "k: expected at most N = 6"),
        (lambda: fit_em(np.full((6, 2), np.nan), 2, key), "x: contains NaN"),
        (lambda: fit_em(x[0], 2, key), "x: expected shape"),
        (lambda: fit_em(x, 2, key, sample_weights=np.ones(5)), "sample_weights: expected shape"),
        (
            lambda: fit_em(x, 2, key, sample_weights=-np.ones(6)),
            "sample_weights: expected non-negative",
        ),
        (
            lambda: fit_em(x, 2, key, sample_weights=np.eye(6)[0]),
            "sample_weights: expected at least k = 2 rows",
        ),
        (lambda: fit_em(x, 2, key, init_means=np.zeros((3, 2))), "init_means: expected shape"),
        (lambda: fit_em(x, 2, key, max_iter=0), "max_iter: expected an integer >= 1"),
        (lambda: fit_em(x, 2, key, tol=-1.0), "tol: expected a non-negative"),
        (lambda: fit_em(x, 2, key, var_floor=0.0), "var_floor: expected a positive"),
        (lambda: fit_em(x, 2, jnp.zeros(3)), "key: expected a jax.random key"),
        (lambda: kmeans_plus_plus(x, 9, key), "k: expected at most N"),
    ]


@pytest.mark.parametrize("case", range(len(_bad_cases())))
def test_bad_input_raises_named_value_error(case):
    call, message = _bad_cases()[case]
    with pytest.raises(ValueError, match=message):
        call()
