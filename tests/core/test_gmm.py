"""Masked diagonal GMMs (paper 000 secs. 2-3) against scipy, brute-force Bayes and Monte Carlo."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.special import logsumexp

from jaxpose.core import gmm as gmm_module
from jaxpose.core.gmm import (
    GMM,
    component_log_prob,
    condition,
    entropy,
    gaussian_entropy,
    kl_diag,
    kl_full,
    log_prob,
    marginal,
    moment_match,
    sample,
    sample_conditional,
)
from jaxpose.core.gmm_update import kl_update, prune, reestimate


def _params(seed, k=4, d=3):
    rng = np.random.default_rng(seed)
    weights = rng.uniform(0.2, 1.0, size=k)
    means = rng.normal(scale=2.0, size=(k, d))
    variances = rng.uniform(0.2, 1.5, size=(k, d))
    return weights, means, variances


def _ref_log_joint(weights, means, variances, mask, x):
    """float64 log density of a masked diagonal mixture from scipy.stats, at points x (n, D)."""
    w = np.where(mask, weights, 0.0) / np.sum(np.where(mask, weights, 0.0))
    terms = [
        np.log(w[k]) + stats.multivariate_normal(means[k], np.diag(variances[k])).logpdf(x)
        for k in range(len(w))
        if mask[k]
    ]
    return logsumexp(np.stack(terms, axis=-1), axis=-1)


def _stack(gmms):
    return jax.tree.map(lambda *leaves: jnp.stack(leaves), *gmms)


def test_create_normalises_over_active_components():
    w, m, v = _params(0)
    g = GMM.create(w, m, v, mask=np.array([True, False, True, True]))
    expected = np.where([True, False, True, True], w, 0.0)
    np.testing.assert_allclose(g.weights, expected / expected.sum(), rtol=1e-6)
    assert g.weights[1] == 0.0 and g.num_components == 4 and g.dim == 3
    assert g.log_weights[1] == -np.inf


def test_log_prob_and_component_log_prob_match_scipy():
    w, m, v = _params(1)
    mask = np.array([True, True, False, True])
    g = GMM.create(w, m, v, mask)
    x = np.random.default_rng(2).normal(scale=3.0, size=(50, 3))
    np.testing.assert_allclose(
        log_prob(g, x), _ref_log_joint(w, m, v, mask, x), rtol=1e-5, atol=1e-4
    )
    per = np.asarray(component_log_prob(g, x))
    wn = np.asarray(g.weights, dtype=np.float64)
    for k in (0, 1, 3):
        ref = np.log(wn[k]) + stats.multivariate_normal(m[k], np.diag(v[k])).logpdf(x)
        np.testing.assert_allclose(per[:, k], ref, rtol=1e-5, atol=1e-4)
    assert np.all(per[:, 2] == -np.inf)
    # Leading batch axes.
    assert log_prob(g, x.reshape(5, 10, 3)).shape == (5, 10)


def test_marginal_matches_numerical_integration():
    w, m, v = _params(3, k=3, d=2)
    g = GMM.create(w, m, v)
    grid = np.linspace(-15, 15, 6001)
    x0 = np.array([-2.0, 0.3, 1.7])
    pts = np.stack(np.broadcast_arrays(x0[:, None], grid[None, :]), axis=-1).reshape(-1, 2)
    joint = np.exp(_ref_log_joint(w, m, v, np.ones(3, bool), pts)).reshape(3, -1)
    ref = np.trapezoid(joint, grid, axis=1)
    ours = np.exp(np.asarray(log_prob(marginal(g, (0,)), x0[:, None])))
    np.testing.assert_allclose(ours, ref, rtol=1e-4)
    swapped = marginal(g, (1, 0))
    np.testing.assert_allclose(swapped.means, m[:, ::-1], rtol=1e-6)
    np.testing.assert_allclose(swapped.variances, v[:, ::-1], rtol=1e-6)


@pytest.mark.parametrize(
    ("d", "observed", "x_obs"),
    [(2, (1,), [0.4]), (2, (0,), [-1.5]), (3, (0, 2), [1.0, -0.5])],
)
def test_condition_matches_grid_bayes(d, observed, x_obs):
    w, m, v = _params(4 + d, k=4, d=d)
    mask = np.array([True, True, True, False])
    g = GMM.create(w, m, v, mask)
    free = [i for i in range(d) if i not in observed][0]
    grid = np.linspace(-20, 20, 8001)
    pts = np.zeros((grid.size, d))
    pts[:, free] = grid
    pts[:, list(observed)] = x_obs
    joint = np.exp(_ref_log_joint(w, m, v, mask, pts))
    ref = joint / np.trapezoid(joint, grid)  # Bayes: p(x_i | x_j) = p(x_i, x_j) / p(x_j)
    cond = condition(g, np.array(x_obs), observed)
    assert cond.dim == 1 and bool(cond.mask[3]) is False and cond.weights[3] == 0.0
    ours = np.exp(np.asarray(log_prob(cond, grid[:, None])))
    np.testing.assert_allclose(ours, ref, rtol=1e-3, atol=1e-6 * ref.max())


def test_condition_is_stable_far_from_every_component():
    # Components 0 and 1 share their observed-dimension Gaussian; 2 sits elsewhere; 3 masked.
    means = np.array([[0.0, 1.0], [2.0, 1.0], [-3.0, -4.0], [0.0, 900.0]])
    variances = np.array([[1.0, 0.5], [1.0, 0.5], [1.0, 0.5], [1.0, 0.5]])
    weights = np.array([0.2, 0.5, 0.3, 1.0])
    mask = np.array([True, True, True, False])
    g = GMM.create(weights, means, variances, mask)
    # x_j = 1000: every linear-space likelihood underflows, the log-space ratio is exact.
    x = 1000.0
    logw = np.log(weights[:3]) - 0.5 * (x - means[:3, 1]) ** 2 / variances[:3, 1]
    ref = np.exp(logw - logsumexp(logw))  # float64 reference
    far = condition(g, np.array([x]), (1,))
    np.testing.assert_allclose(far.weights[:3], ref, atol=1e-6)
    assert far.weights[3] == 0.0
    # x_j = 1e30: the Mahalanobis term overflows; fall back to the prior weights, never NaN.
    overflow = condition(g, np.array([1e30]), (1,))
    np.testing.assert_allclose(overflow.weights, [0.2, 0.5, 0.3, 0.0], rtol=1e-6)
    lp = log_prob(overflow, np.zeros((3, 1)))
    assert np.all(np.isfinite(lp))


def test_condition_vmaps_over_parent_samples_like_a_loop():
    w, m, v = _params(8, k=5, d=4)
    g = GMM.create(w, m, v)
    xj = np.random.default_rng(9).normal(size=(20, 2))
    batched = jax.jit(jax.vmap(condition, in_axes=(None, 0, None)), static_argnums=2)(g, xj, (2, 3))
    assert batched.means.shape == (20, 5, 2)
    for n in range(20):
        one = condition(g, xj[n], (2, 3))
        np.testing.assert_allclose(batched.weights[n], one.weights, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(batched.means[0], m[:, :2], rtol=1e-6)


def test_sample_conditional_draws_components_by_conditional_weights():
    w, m, v = _params(10, k=3, d=2)
    g = GMM.create(w, m, v)
    n = 3000
    xj = np.concatenate([np.full((n, 1), m[0, 1]), np.full((n, 1), m[2, 1])])
    samples, comp = sample_conditional(g, jax.random.key(11), xj, (1,))
    assert samples.shape == (2 * n, 1) and comp.shape == (2 * n,)
    for half, x_obs in enumerate((m[0, 1], m[2, 1])):
        expected = np.asarray(condition(g, np.array([x_obs]), (1,)).weights, dtype=np.float64)
        counts = np.bincount(np.asarray(comp[half * n : (half + 1) * n]), minlength=3)
        keep = expected > 0
        f_exp = n * expected[keep] / expected[keep].sum()
        assert stats.chisquare(counts[keep], f_exp).pvalue > 1e-3
    # Child samples of component k are N(mu_i^k, Lambda_ii^k).
    for k in range(3):
        sel = np.asarray(samples[:, 0])[np.asarray(comp) == k]
        if sel.size > 100:
            se = np.sqrt(v[k, 0] / sel.size)
            assert abs(sel.mean() - m[k, 0]) < 5 * se


def test_sample_moments_and_component_frequencies():
    w, m, v = _params(12, k=4, d=2)
    mask = np.array([True, False, True, True])
    g = GMM.create(w, m, v, mask)
    n = 20000
    x, comp = sample(g, jax.random.key(13), n)
    x, comp = np.asarray(x, dtype=np.float64), np.asarray(comp)
    wn = np.asarray(g.weights, dtype=np.float64)
    mean = wn @ m
    second = wn @ (v + m**2)
    var = second - mean**2
    se_mean = np.sqrt(var / n)
    fourth = np.mean((x - x.mean(0)) ** 4, axis=0)
    se_var = np.sqrt((fourth - x.var(0) ** 2) / n)
    assert np.all(np.abs(x.mean(0) - mean) < 5 * se_mean)
    assert np.all(np.abs(x.var(0) - var) < 5 * se_var)
    counts = np.bincount(comp, minlength=4)
    assert counts[1] == 0
    assert stats.chisquare(counts[mask], n * wn[mask] / wn[mask].sum()).pvalue > 1e-3


def _mc_kl(logf, logg, draws):
    diff = logf(draws) - logg(draws)
    return diff.mean(), diff.std(ddof=1) / np.sqrt(draws.shape[0])


def test_kl_diag_against_monte_carlo_and_zero():
    rng = np.random.default_rng(14)
    mf, vf = rng.normal(size=3), rng.uniform(0.3, 2.0, 3)
    mg, vg = rng.normal(size=3), rng.uniform(0.3, 2.0, 3)
    f, g = stats.multivariate_normal(mf, np.diag(vf)), stats.multivariate_normal(mg, np.diag(vg))
    mc, se = _mc_kl(f.logpdf, g.logpdf, f.rvs(size=100000, random_state=rng))
    ours = float(kl_diag(mf, vf, mg, vg))
    assert abs(ours - mc) < 5 * se
    assert abs(float(kl_diag(mf, vf, mf, vf))) < 1e-6
    # Batched arguments and agreement with the full-covariance formula.
    batch = kl_diag(np.stack([mf, mg]), np.stack([vf, vg]), np.stack([mg, mf]), np.stack([vg, vf]))
    np.testing.assert_allclose(batch[0], ours, rtol=1e-6)
    np.testing.assert_allclose(batch[1], kl_full(mg, np.diag(vg), mf, np.diag(vf)), rtol=1e-5)


def test_kl_full_against_monte_carlo_and_zero():
    rng = np.random.default_rng(15)
    a, b = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    cf, cg = a @ a.T + 0.5 * np.eye(3), b @ b.T + 0.5 * np.eye(3)
    mf, mg = rng.normal(size=3), rng.normal(size=3)
    f, g = stats.multivariate_normal(mf, cf), stats.multivariate_normal(mg, cg)
    mc, se = _mc_kl(f.logpdf, g.logpdf, f.rvs(size=100000, random_state=rng))
    assert abs(float(kl_full(mf, cf, mg, cg)) - mc) < 5 * se
    assert abs(float(kl_full(mf, cf, mf, cf))) < 1e-5


def test_moment_match_against_numpy_on_samples_and_entropy_against_scipy():
    w, m, v = _params(16, k=3, d=3)
    g = GMM.create(w, m, v)
    rng = np.random.default_rng(17)
    n = 50000
    wn = np.asarray(g.weights, dtype=np.float64)
    comp = rng.choice(3, size=n, p=wn / wn.sum())
    x = m[comp] + np.sqrt(v[comp]) * rng.normal(size=(n, 3))
    ours = moment_match(g)
    centred = x - x.mean(0)
    prod = centred[:, :, None] * centred[:, None, :]
    se_cov = np.sqrt(prod.var(axis=0) / n)
    assert np.all(np.abs(np.asarray(ours.mean) - x.mean(0)) < 5 * np.sqrt(x.var(0) / n))
    assert np.all(np.abs(np.asarray(ours.cov) - np.cov(x.T)) < 5 * se_cov)
    # Exact second moment: E[x x^T] - E[x] E[x]^T, in float64.
    exact_mean = wn @ m
    exact_cov = (
        np.einsum("k,ki,kj->ij", wn, m, m) + np.diag(wn @ v) - np.outer(exact_mean, exact_mean)
    )
    np.testing.assert_allclose(ours.cov, exact_cov, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(
        entropy(g), stats.multivariate_normal(exact_mean, exact_cov).entropy(), rtol=1e-5
    )
    np.testing.assert_allclose(
        gaussian_entropy(exact_cov), stats.multivariate_normal(cov=exact_cov).entropy(), rtol=1e-5
    )
    batch = gaussian_entropy(np.stack([exact_cov, np.eye(3)]))
    np.testing.assert_allclose(
        batch[1], stats.multivariate_normal(cov=np.eye(3)).entropy(), rtol=1e-6
    )


def test_reestimate_against_numpy_weighted_moments():
    rng = np.random.default_rng(18)
    n, k = 300, 4
    x = rng.normal(size=(n, 2)) * 2 + 1
    comp = rng.choice(3, size=n)  # component 3 receives nothing
    wts = rng.uniform(0.0, 1.0, size=n)
    est = reestimate(x, comp, wts, k, var_floor=1e-8)
    for j in range(3):
        sel = comp == j
        mean = np.average(x[sel], weights=wts[sel], axis=0)
        np.testing.assert_allclose(est.weight[j], wts[sel].sum() / wts.sum(), rtol=1e-5)
        np.testing.assert_allclose(est.mean[j], mean, rtol=1e-5)
        np.testing.assert_allclose(
            est.variance[j], np.average((x[sel] - mean) ** 2, weights=wts[sel], axis=0), rtol=1e-4
        )
        np.testing.assert_allclose(est.mean_uni[j], x[sel].mean(0), rtol=1e-5)
        np.testing.assert_allclose(est.variance_uni[j], x[sel].var(0), rtol=1e-4)
        assert est.count[j] == sel.sum()
    assert est.count[3] == 0 and est.weight[3] == 0
    # Tags outside [0, K) (padding) are ignored by every component.
    tags = np.concatenate([comp, [-1] * 3 + [k] * 4])
    padded = reestimate(
        np.concatenate([x, x[:7] + 50.0]),
        tags,
        np.concatenate([wts, np.zeros(7)]),
        k,
        var_floor=1e-8,
    )
    for field in ("weight", "mean", "variance", "mean_uni", "variance_uni", "count"):
        np.testing.assert_allclose(getattr(padded, field), getattr(est, field), rtol=1e-5)
    # A lone sample has zero spread: the variance floor applies.
    lone = reestimate(x[:1], np.array([0]), np.ones(1), 2, var_floor=1e-3)
    np.testing.assert_allclose(lone.variance_uni[0], [1e-3, 1e-3], rtol=1e-6)


def _joint():
    """A joint p(x_i, x_j) with a 2-D child block (dims 0, 1) and a 1-D parent (dim 2)."""
    weights = np.array([0.5, 0.3, 0.2])
    means = np.array([[0.0, 1.0, 2.0], [3.0, -1.0, 0.0], [-2.0, -2.0, 1.0]])
    variances = np.array([[0.5, 0.2, 1.0], [1.0, 1.0, 1.0], [0.3, 0.4, 0.5]])
    return GMM.create(weights, means, variances)


def test_kl_update_accepts_a_sample_set_that_represents_its_component():
    g = _joint()
    rng = np.random.default_rng(19)
    n = 20000
    x = g.means[0, :2] + np.sqrt(np.asarray(g.variances[0, :2])) * rng.normal(size=(n, 2))
    res = kl_update(g, x, np.zeros(n, np.int32), np.ones(n), dims=(0, 1))
    b = float(res.blend[0])
    assert b > 0.99 and res.blend[1] == 0 and res.blend[2] == 0
    new = res.gmm
    np.testing.assert_allclose(
        new.means[0, :2], (1 - b) * g.means[0, :2] + b * x.mean(0), rtol=1e-4, atol=1e-5
    )
    np.testing.assert_allclose(
        new.variances[0, :2], (1 - b) * g.variances[0, :2] + b * x.var(0), rtol=1e-4
    )
    # Parent block and the components without samples are untouched.
    np.testing.assert_array_equal(new.means[:, 2], g.means[:, 2])
    np.testing.assert_array_equal(new.variances[:, 2], g.variances[:, 2])
    np.testing.assert_array_equal(new.means[1:], g.means[1:])
    np.testing.assert_array_equal(new.variances[1:], g.variances[1:])
    # lambda_est = 1 for component 0; then renormalise (eq. 8 and the note below it).
    lam = np.array([(1 - b) * 0.5 + b * 1.0, 0.3, 0.2])
    np.testing.assert_allclose(new.weights, lam / lam.sum(), rtol=1e-5)
    np.testing.assert_allclose(float(jnp.sum(new.weights)), 1.0, rtol=1e-6)


def test_kl_update_ignores_a_wildly_mismatched_sample_set():
    g = _joint()
    rng = np.random.default_rng(20)
    n = 500
    x = np.asarray(g.means[1, :2]) + 100.0 + 0.01 * rng.normal(size=(n, 2))
    res = kl_update(g, x, np.ones(n, np.int32), rng.uniform(0.1, 1.0, n), dims=(0, 1))
    assert float(res.blend[1]) < 1e-6 and float(res.kl[1]) > 100
    np.testing.assert_allclose(res.gmm.means, g.means, atol=1e-4)
    np.testing.assert_allclose(res.gmm.variances, g.variances, rtol=1e-4)
    np.testing.assert_allclose(res.gmm.weights, g.weights, atol=1e-5)


def test_kl_update_keeps_masked_components_and_full_dims_default():
    g = prune(_joint(), 0.25)  # masks component 2 (weight 0.2)
    assert list(np.asarray(g.mask)) == [True, True, False]
    rng = np.random.default_rng(21)
    x = rng.normal(size=(400, 3))
    res = kl_update(g, x, rng.choice(3, size=400).astype(np.int32), np.ones(400))
    assert res.blend[2] == 0 and res.gmm.weights[2] == 0 and not bool(res.gmm.mask[2])
    np.testing.assert_array_equal(res.gmm.means[2], g.means[2])
    assert res.gmm.means.shape == (3, 3)
    np.testing.assert_allclose(float(jnp.sum(res.gmm.weights)), 1.0, rtol=1e-6)


def test_prune_masks_light_components_and_keeps_shapes():
    g = GMM.create(np.array([0.5, 0.3, 0.15, 0.05]), np.zeros((4, 2)), np.ones((4, 2)))
    p = prune(g, 0.1)
    assert p.means.shape == (4, 2) and p.weights.shape == (4,)
    assert list(np.asarray(p.mask)) == [True, True, True, False]
    np.testing.assert_allclose(p.weights, [0.5 / 0.95, 0.3 / 0.95, 0.15 / 0.95, 0.0], rtol=1e-6)
    only = prune(g, 0.6)  # nothing reaches the threshold: the heaviest survives
    assert list(np.asarray(only.mask)) == [True, False, False, False]
    np.testing.assert_allclose(only.weights, [1.0, 0, 0, 0])
    assert list(np.asarray(prune(p, 0.0).mask)) == [True, True, True, False]


def test_vmap_over_a_batch_of_gmms_matches_a_loop():
    gmms = [GMM.create(*_params(30 + i, k=3, d=2)) for i in range(3)]
    batch = _stack(gmms)
    x = np.random.default_rng(31).normal(size=(3, 7, 2))
    keys = jax.random.split(jax.random.key(32), 3)
    lp = jax.jit(jax.vmap(log_prob))(batch, x)
    draws, comps = jax.vmap(sample, in_axes=(0, 0, None))(batch, keys, 5)
    mm = jax.vmap(moment_match)(batch)
    pr = jax.vmap(prune, in_axes=(0, None))(batch, 0.3)
    upd = jax.vmap(kl_update)(batch, x, jnp.zeros((3, 7), jnp.int32), jnp.ones((3, 7)))
    for i, g in enumerate(gmms):
        np.testing.assert_allclose(lp[i], log_prob(g, x[i]), rtol=1e-6)
        d_i, c_i = sample(g, keys[i], 5)
        np.testing.assert_allclose(draws[i], d_i, rtol=1e-6)
        np.testing.assert_array_equal(comps[i], c_i)
        np.testing.assert_allclose(mm.cov[i], moment_match(g).cov, rtol=1e-6)
        np.testing.assert_array_equal(pr.mask[i], prune(g, 0.3).mask)
        one = kl_update(g, x[i], np.zeros(7, np.int32), np.ones(7)).gmm
        np.testing.assert_allclose(upd.gmm.means[i], one.means, rtol=1e-5, atol=1e-6)
        np.testing.assert_allclose(upd.gmm.weights[i], one.weights, rtol=1e-5)


def test_jitted_search_step_compiles_once(trace_counter):
    """Condition, sample, re-estimate, blend and prune inside one jit; new data: no retrace."""
    traces = trace_counter(gmm_module, "_conditional_log_weights")

    @jax.jit
    def step(g, key, parents, beliefs):
        child, comp = sample_conditional(g, key, parents, (2,))
        new = kl_update(g, child, comp, beliefs, dims=(0, 1)).gmm
        return prune(new, 0.01)

    g = _joint()
    rng = np.random.default_rng(33)
    parents, beliefs = rng.normal(size=(41, 1)), rng.uniform(0.1, 1.0, 41)
    out = step(g, jax.random.key(0), parents, beliefs)
    first = len(traces)
    assert first >= 1
    out = step(out, jax.random.key(1), parents + 1.0, beliefs[::-1].copy())
    # Outside jit too: the public functions' own kernels are compiled once per shape.
    sample_conditional(g, jax.random.key(2), rng.normal(size=(43, 1)), (2,))
    second = len(traces)
    sample_conditional(g, jax.random.key(3), rng.normal(size=(43, 1)), (2,))
    assert len(traces) == second == first + 1
    assert np.isclose(float(jnp.sum(out.weights)), 1.0, rtol=1e-5)


def _bad_cases():
    w, m, v = _params(40)
    g = GMM.create(w, m, v)
    ok = dict(weights=w, means=m, variances=v)
    key = jax.random.key(0)
    x2 = np.zeros((5, 2))
    return [
        (lambda: GMM.create(w[:3], m, v), "weights: expected shape"),
        (lambda: GMM.create(w, m, v[:, :2]), "variances: expected shape"),
        (lambda: GMM.create(**{**ok, "variances": -v}), "variances: expected positive"),
        (lambda: GMM.create(**{**ok, "means": np.full_like(m, np.nan)}), "means: contains NaN"),
        (lambda: GMM.create(-w, m, v), "weights: expected non-negative"),
        (lambda: GMM.create(0 * w, m, v), "weights: the active"),
        (lambda: GMM.create(w, m, v, np.zeros(4, bool)), "mask: expected at least one"),
        (lambda: log_prob(g, x2), "x: expected shape"),
        (lambda: log_prob(g, np.full((2, 3), np.inf)), "x: contains NaN"),
        (lambda: sample(g, key, 0), "n: expected an integer >= 1"),
        (lambda: sample(g, jnp.zeros(3), 4), "key: expected a jax.random key"),
        (lambda: marginal(g, (0, 3)), "dims: indices must be < D"),
        (lambda: marginal(g, (1, 1)), "dims: indices must be distinct"),
        (lambda: marginal(g, ()), "dims: expected at least one"),
        (lambda: condition(g, np.zeros(3), (0, 1, 2)), "observed_dims: must leave"),
        (lambda: condition(g, np.zeros(1), (5,)), "observed_dims: indices must be < D"),
        (lambda: condition(g, np.zeros(2), (0, 0)), "observed_dims: indices must be distinct"),
        (lambda: condition(g, np.zeros(2), (0,)), "x_obs: expected shape"),
        (lambda: sample_conditional(g, key, np.zeros(4), (0,)), "x_obs: expected shape"),
        (
            lambda: kl_diag(np.zeros(2), np.ones(2), np.zeros(3), np.ones(3)),
            "mean_g: expected shape",
        ),
        (
            lambda: kl_diag(np.zeros(2), np.zeros(2), np.zeros(2), np.ones(2)),
            "var_f: expected positive",
        ),
        (
            lambda: kl_diag(np.zeros((2, 2)), np.ones((2, 2)), np.zeros(2), np.ones(2)),
            "one common shape",
        ),
        (
            lambda: kl_full(np.zeros(2), np.eye(2), np.zeros(2), -np.eye(2)),
            "cov_g: expected a symmetric positive-definite",
        ),
        (
            lambda: kl_full(
                np.zeros(2), np.array([[1.0, 0.5], [0.0, 1.0]]), np.zeros(2), np.eye(2)
            ),
            "cov_f: expected a symmetric",
        ),
        (lambda: gaussian_entropy(np.ones((2, 3))), "cov: expected shape"),
        (
            lambda: reestimate(x2, np.zeros(5, int), -np.ones(5), 2),
            "sample_weights: expected non-negative",
        ),
        (
            lambda: reestimate(x2, np.zeros(5, int), np.zeros(5), 2),
            "sample_weights: expected a positive sum",
        ),
        (lambda: reestimate(x2, np.zeros(4, int), np.ones(5), 2), "component: expected shape"),
        (lambda: reestimate(x2, np.zeros(5, int), np.ones(5), 0), "num_components: expected"),
        (
            lambda: reestimate(x2, np.zeros(5, int), np.ones(5), 2, var_floor=0.0),
            "var_floor: expected a positive",
        ),
        (lambda: kl_update(g, x2, np.zeros(5, int), np.ones(5)), "samples: expected shape"),
        (
            lambda: kl_update(g, x2, np.zeros(5, int), np.ones(5), dims=(0, 4)),
            "dims: indices must be < D",
        ),
        (lambda: prune(g, 1.0), "threshold: expected a number in"),
        (lambda: prune(g, -0.1), "threshold: expected a non-negative"),
    ]


@pytest.mark.parametrize("case", range(len(_bad_cases())))
def test_bad_input_raises_named_value_error(case):
    call, message = _bad_cases()[case]
    with pytest.raises(ValueError, match=message):
        call()
