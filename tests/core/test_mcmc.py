"""Tests for jaxpose.core.mcmc (paper 002 section 5, eq. 6; section 6 block updates).

References: analytic Gaussian / mixture distributions through scipy.stats (moments and
Kolmogorov-Smirnov tests on thinned samples of many independent chains), blackjax's random-walk
Metropolis (two-sample KS), scipy's Gaussian log density, and brute-force bookkeeping of the
chains (trace, best state, thinning, blocks). Samples are float32; KS thresholds are p > 1e-3 on
a few thousand samples, moment tolerances are several Monte Carlo standard errors.
"""

from __future__ import annotations

import functools

import blackjax
import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jax.scipy.special import logsumexp
from scipy import stats

from jaxpose.core import mcmc

CHAINS = 1000
MEAN = np.array([1.0, -2.0])
COV = np.array([[1.0, 0.6], [0.6, 2.0]])
PRECISION = np.linalg.inv(COV)

# Bimodal 1-D target: 0.3 N(-2, 0.5^2) + 0.7 N(1.5, 0.8^2).
MIX_W, MIX_MU, MIX_SD = np.array([0.3, 0.7]), np.array([-2.0, 1.5]), np.array([0.5, 0.8])


def gaussian_log_density(x):
    d = x - jnp.asarray(MEAN, jnp.float32)
    return -0.5 * d @ jnp.asarray(PRECISION, jnp.float32) @ d


def mixture_log_density(x):
    z = (x[0] - MIX_MU) / MIX_SD
    return logsumexp(jnp.log(MIX_W / MIX_SD) - 0.5 * z * z)


def mixture_cdf(x):
    return np.sum(MIX_W * stats.norm.cdf((np.asarray(x)[:, None] - MIX_MU) / MIX_SD), axis=1)


@functools.cache
def _chains_fn(step, init, thin):
    def chain(key, x, temperatures):
        return mcmc.anneal(key, step, init(x), temperatures, thin=thin)

    return jax.jit(jax.vmap(chain, in_axes=(0, 0, None)))


def run_chains(step, init, x0, temperatures, thin, seed=0):
    """anneal over many chains (vmap over keys and initial positions), jitted once per sampler."""
    keys = jax.random.split(jax.random.key(seed), x0.shape[0])
    return _chains_fn(step, init, thin)(keys, x0, temperatures)


def tail_samples(result, keep):
    """Last ``keep`` thinned positions of every chain, stacked: (chains * keep, D)."""
    positions = np.asarray(result.positions)
    return positions[:, -keep:].reshape(-1, positions.shape[-1])


def overdispersed(n, dim, seed=1, spread=4.0):
    return spread * jax.random.normal(jax.random.key(seed), (n, dim))


@pytest.fixture(scope="module")
def gaussian_chains():
    """(init, step) for N(MEAN, COV) with a per-dimension random walk, and a jitted runner."""
    init, step = mcmc.metropolis(gaussian_log_density, mcmc.random_walk(jnp.array([1.2, 1.6])))
    return lambda temperatures: run_chains(step, init, overdispersed(CHAINS, 2), temperatures, 50)


def test_gaussian_moments_and_ks(gaussian_chains):
    result = gaussian_chains(jnp.ones(300))
    x = tail_samples(result, keep=4)  # steps 150..300, 50 apart: 4,000 draws
    se = np.sqrt(np.diag(COV) / 1000)  # conservative: about one effective draw per chain
    np.testing.assert_array_less(np.abs(x.mean(0) - MEAN), 4 * se)
    np.testing.assert_allclose(np.cov(x.T), COV, atol=0.15)
    for d in range(2):
        p = stats.kstest(x[:, d], stats.norm(MEAN[d], np.sqrt(COV[d, d])).cdf).pvalue
        assert p > 1e-3, (d, p)
    assert 0.2 < float(result.acceptance_rate.mean()) < 0.7


def test_tempered_target_is_p_to_one_over_t(gaussian_chains):
    # p(x)^(1/T) for p = N(MEAN, COV) is N(MEAN, T COV): eq. 6 applied to the tempered target.
    x = tail_samples(gaussian_chains(jnp.full(300, 3.0)), keep=4)
    np.testing.assert_allclose(np.cov(x.T), 3.0 * COV, atol=0.45)
    for d in range(2):
        p = stats.kstest(x[:, d], stats.norm(MEAN[d], np.sqrt(3.0 * COV[d, d])).cdf).pvalue
        assert p > 1e-3, (d, p)


def test_bimodal_ks():
    init, step = mcmc.metropolis(mixture_log_density, mcmc.random_walk(2.0))
    # 600 steps of burn-in from the overdispersed starts (spread 4, so that chains must cross
    # between the modes), then 4 draws 50 apart per chain
    result = run_chains(step, init, overdispersed(CHAINS, 1), jnp.ones(800), thin=50)
    x = tail_samples(result, keep=4)[:, 0]
    assert stats.kstest(x, mixture_cdf).pvalue > 1e-3
    assert abs(np.mean(x < 0) - MIX_W[0]) < 0.03  # mass of the left mode
    mean = np.sum(MIX_W * MIX_MU)
    assert abs(x.mean() - mean) < 0.1


def exact_normal_proposal(mu, sd):
    return mcmc.independence(
        lambda key: mu + sd * jax.random.normal(key, (1,)),
        lambda x: jnp.sum(jax.scipy.stats.norm.logpdf(x, mu, sd)),
    )


def test_independence_with_exact_target_accepts_everything():
    # Unnormalised target N(0.5, 0.7^2); the proposal is the same law, normalised.
    mu, sd = 0.5, 0.7
    init, step = mcmc.metropolis(
        lambda x: -0.5 * jnp.sum(((x - mu) / sd) ** 2), exact_normal_proposal(mu, sd)
    )

    def chain(key, x):
        def body(state, k):
            state, info = step(k, state)
            return state, (info.accepted, info.acceptance_probability, state.position)

        return jax.lax.scan(body, init(x), jax.random.split(key, 100))[1]

    keys = jax.random.split(jax.random.key(3), 200)
    accepted, prob, positions = jax.jit(jax.vmap(chain))(keys, overdispersed(200, 1))
    assert bool(jnp.all(accepted))
    np.testing.assert_allclose(prob, 1.0, atol=1e-5)
    x = np.asarray(positions[:, -1, 0])
    assert stats.kstest(x, stats.norm(mu, sd).cdf).pvalue > 1e-3


def test_independence_hastings_correction():
    # A too-wide independence proposal N(0, 3^2) still samples N(1, 1) thanks to the q-ratio.
    init, step = mcmc.metropolis(
        lambda x: -0.5 * jnp.sum((x - 1.0) ** 2), exact_normal_proposal(0.0, 3.0)
    )
    result = run_chains(step, init, overdispersed(CHAINS, 1), jnp.ones(200), thin=25)
    x = tail_samples(result, keep=4)[:, 0]
    assert stats.kstest(x, stats.norm(1.0, 1.0).cdf).pvalue > 1e-3
    assert 0.2 < float(result.acceptance_rate.mean()) < 0.6


def rastrigin_log_density(x):
    return -(20.0 + jnp.sum(x * x - 10.0 * jnp.cos(2.0 * jnp.pi * x)))


def test_annealing_finds_global_maximum():
    # Rastrigin: global maximum 0 at the origin, a local maximum at every integer point.
    init, step = mcmc.metropolis(rastrigin_log_density, mcmc.random_walk(0.3))
    corners = jnp.array([[4, 4], [-4, 4], [4, -4], [-4, -4], [3, -5], [5, 0], [0, -5], [-3, 3]])
    starts = jnp.tile(corners.astype(jnp.float32), (2, 1))
    annealed = run_chains(step, init, starts, jnp.geomspace(50.0, 0.05, 3000), thin=100)
    frozen = run_chains(step, init, starts, jnp.full(3000, 0.05), thin=100)
    hit = np.linalg.norm(annealed.best_position, axis=1) < 0.1
    assert hit.sum() >= 6, hit
    # Stuck without it: a cold chain leaves a local maximum only through a rare long jump
    # straight into a better basin (uphill, so accepted at any temperature). Over 12 seeds each,
    # both jax.random.normal and the current draws had such an escape in 4-5 runs of 16 chains
    # and never more than one chain per run, against >= 4 annealed hits in every run.
    assert np.sum(np.linalg.norm(frozen.best_position, axis=1) < 0.5) <= 1
    best = int(np.argmax(annealed.best_log_density))
    assert np.linalg.norm(annealed.best_position[best]) < 0.05
    assert float(annealed.best_log_density[best]) > -0.5
    np.testing.assert_allclose(
        jax.vmap(rastrigin_log_density)(annealed.best_position),
        annealed.best_log_density,
        rtol=1e-5,
        atol=1e-4,
    )


BLOCKS = ((0, 2), (1,))  # dimension 3 is in no block
COV3 = np.array([[1.0, 0.5, 0.2], [0.5, 1.5, -0.4], [0.2, -0.4, 0.8]])


@pytest.fixture(scope="module")
def block_chains():
    """Full traces (thin 1) of 1,000 block-wise chains on N(0, COV3) x N(0, 1), and their starts."""
    precision = jnp.asarray(np.linalg.inv(COV3), jnp.float32)

    def log_density(x):
        return -0.5 * x[:3] @ precision @ x[:3] - 0.5 * x[3] ** 2

    proposals = [mcmc.random_walk(jnp.array([1.0, 0.9])), mcmc.random_walk(1.3)]
    init, step = mcmc.metropolis(log_density, proposals, blocks=BLOCKS)
    x0 = overdispersed(CHAINS, 4)
    return x0, run_chains(step, init, x0, jnp.ones(300), thin=1)


def test_blocks_leave_target_invariant(block_chains):
    _, result = block_chains
    assert result.acceptance_rate.shape == (CHAINS, 2)
    x = np.asarray(result.positions[:, 150::50, :3]).reshape(-1, 3)  # 3 draws per chain
    np.testing.assert_array_less(np.abs(x.mean(0)), 4 * np.sqrt(np.diag(COV3) / 1000))
    np.testing.assert_allclose(np.cov(x.T), COV3, atol=0.12)
    for d in range(3):
        assert stats.kstest(x[:, d], stats.norm(0, np.sqrt(COV3[d, d])).cdf).pvalue > 1e-3


def test_each_block_substep_moves_only_its_block(block_chains):
    # Dims {0, 2} move together, exactly as often as block 0 accepts; dim 1 as often as block 1
    # accepts (a sub-step leaking into another block would move it more often); dim 3 never.
    x0, result = block_chains
    trace = np.concatenate([np.asarray(x0)[:, None], np.asarray(result.positions)], axis=1)
    changed = trace[:, 1:] != trace[:, :-1]  # (chains, steps, 4)
    np.testing.assert_array_equal(changed[..., 0], changed[..., 2])
    assert not changed[..., 3].any()
    np.testing.assert_array_equal(trace[:, :, 3], np.asarray(x0)[:, None, 3].repeat(301, 1))
    rate = np.asarray(result.acceptance_rate)
    np.testing.assert_allclose(changed[..., 0].mean(1), rate[:, 0], atol=1e-6)
    np.testing.assert_allclose(changed[..., 1].mean(1), rate[:, 1], atol=1e-6)
    assert 0.1 < rate.mean() < 0.9


def test_agrees_with_blackjax_random_walk(gaussian_chains):
    ours = tail_samples(gaussian_chains(jnp.ones(300)), keep=2)
    rmh = blackjax.additive_step_random_walk(
        gaussian_log_density, blackjax.mcmc.random_walk.normal(jnp.array([1.2, 1.6]))
    )

    def chain(key, x):
        def body(state, k):
            return rmh.step(k, state)[0], None

        state = jax.lax.scan(body, rmh.init(x), jax.random.split(key, 300))[0]
        return state.position

    keys = jax.random.split(jax.random.key(11), 2 * CHAINS)
    theirs = np.asarray(jax.jit(jax.vmap(chain))(keys, overdispersed(2 * CHAINS, 2, seed=12)))
    for d in range(2):
        assert stats.ks_2samp(ours[:, d], theirs[:, d]).pvalue > 1e-3


def test_random_walk_log_prob_matches_scipy():
    scale = np.array([0.3, 1.7, 2.0])
    x_to, x_from = np.array([0.2, -1.0, 3.0]), np.array([0.0, 0.5, 1.0])
    want = stats.norm.logpdf(x_to, x_from, scale).sum()
    got = mcmc.random_walk(scale).log_prob(jnp.asarray(x_to), jnp.asarray(x_from))
    np.testing.assert_allclose(got, want, rtol=1e-5)
    got = mcmc.random_walk(0.7).log_prob(jnp.asarray(x_to), jnp.asarray(x_from))
    np.testing.assert_allclose(got, stats.norm.logpdf(x_to, x_from, 0.7).sum(), rtol=1e-5)


def test_random_walk_draws_are_standard_normal():
    # the random walk's own N(0, 1) draws (threefry words through split): marginal KS test and
    # no correlation between components or with the step's acceptance uniform
    keys = jax.random.split(jax.random.key(5), 100_000)
    proposal_keys, uniforms = jax.vmap(lambda k: mcmc._move_keys_and_uniforms(k, 1))(keys)
    z = jax.vmap(lambda k: mcmc._standard_normal(k, (3,), jnp.float32))(proposal_keys[:, 0])
    z, uniforms = np.asarray(z), np.asarray(uniforms[:, 0])
    assert z.dtype == np.float32 and np.all(np.isfinite(z))
    assert stats.kstest(z.ravel(), "norm").pvalue > 1e-3
    assert stats.kstest(uniforms, "uniform").pvalue > 1e-3
    corr = np.corrcoef(np.column_stack([z, uniforms]).T)
    np.testing.assert_array_less(np.abs(corr[np.triu_indices(4, 1)]), 4 / np.sqrt(z.shape[0]))
    # other dtypes fall back to jax.random.normal
    key = jax.random.key(6)
    half = mcmc._standard_normal(key, (4,), jnp.float16)
    np.testing.assert_array_equal(half, jax.random.normal(key, (4,), jnp.float16))


def test_words_take_both_outputs_of_each_split_hash():
    key = jax.random.key(7)
    data = np.asarray(jax.random.key_data(jax.random.split(key, 3)))  # (3, 2)
    np.testing.assert_array_equal(mcmc._words(key, 5), data.T.ravel()[:5])


@pytest.fixture(scope="module")
def gaussian_sampler():
    return mcmc.metropolis(gaussian_log_density, mcmc.random_walk(1.0))


def test_trace_best_state_and_thinning(gaussian_sampler):
    init, step = gaussian_sampler
    state = init(jnp.array([6.0, 6.0]))
    temperatures = jnp.geomspace(3.0, 0.5, 47)
    full = mcmc.anneal(jax.random.key(2), step, state, temperatures)
    thinned = mcmc.anneal(jax.random.key(2), step, state, temperatures, thin=5)
    assert full.positions.shape == (47, 2) and thinned.positions.shape == (9, 2)
    np.testing.assert_array_equal(thinned.positions, full.positions[4:45:5])
    np.testing.assert_array_equal(thinned.log_densities, full.log_densities[4:45:5])
    np.testing.assert_array_equal(thinned.final_state.position, full.positions[-1])
    np.testing.assert_array_equal(thinned.best_position, full.best_position)
    # best state = argmax of the untempered log density over the initial and all visited states
    lds = np.concatenate([[float(state.log_density)], np.asarray(full.log_densities)])
    assert float(full.best_log_density) == lds.max()
    np.testing.assert_allclose(gaussian_log_density(full.best_position), lds.max(), rtol=1e-6)
    np.testing.assert_allclose(
        jax.vmap(gaussian_log_density)(full.positions), full.log_densities, rtol=1e-5, atol=1e-5
    )
    moved = np.any(np.diff(np.concatenate([state.position[None], full.positions]), axis=0), 1)
    np.testing.assert_allclose(full.acceptance_rate, moved.mean(), atol=1e-6)


def test_deterministic_for_a_key(gaussian_sampler):
    init, step = gaussian_sampler
    state = init(jnp.zeros(2))
    a = mcmc.anneal(jax.random.key(7), step, state, jnp.ones(47))
    b = mcmc.anneal(jax.random.key(7), step, state, jnp.ones(47))
    c = mcmc.anneal(jax.random.key(8), step, state, jnp.ones(47))
    for leaf_a, leaf_b in zip(jax.tree.leaves(a), jax.tree.leaves(b), strict=True):
        np.testing.assert_array_equal(leaf_a, leaf_b)
    assert not np.array_equal(a.positions, c.positions)
    legacy = mcmc.anneal(jax.random.PRNGKey(7), step, state, jnp.ones(47))
    np.testing.assert_array_equal(legacy.positions, a.positions)  # same key data, same chain


def test_vmap_over_chains_equals_loop_inside_user_jit(gaussian_sampler):
    init, step = gaussian_sampler
    keys = jax.random.split(jax.random.key(4), 3)
    x0 = jnp.array([[0.0, 0.0], [3.0, -1.0], [-2.0, 5.0]])
    temperatures = jnp.geomspace(2.0, 1.0, 47)  # a concrete constant inside the user's jit

    @jax.jit
    def batched(keys, x0):
        return jax.vmap(lambda k, x: mcmc.anneal(k, step, init(x), temperatures, thin=5))(keys, x0)

    out = batched(keys, x0)
    for i in range(3):
        single = mcmc.anneal(keys[i], step, init(x0[i]), temperatures, thin=5)
        np.testing.assert_allclose(out.positions[i], single.positions, rtol=1e-6, atol=1e-6)
        np.testing.assert_allclose(out.acceptance_rate[i], single.acceptance_rate)
        np.testing.assert_allclose(out.best_log_density[i], single.best_log_density, rtol=1e-6)


def test_pytree_positions_match_flat():
    def split_density(a, b):
        return -0.5 * jnp.sum(a * a) - 0.5 * (b - 1.0) ** 2 / 4.0

    flat_init, flat_step = mcmc.metropolis(
        lambda x: split_density(x[:2], x[2]), mcmc.random_walk(0.8)
    )
    tree_init, tree_step = mcmc.metropolis(
        lambda p: split_density(p["a"], p["b"]), mcmc.random_walk(0.8)
    )
    flat = flat_init(jnp.array([1.0, 2.0, 3.0]))
    tree = tree_init({"a": jnp.array([1.0, 2.0]), "b": jnp.array(3.0)})
    for key in jax.random.split(jax.random.key(9), 8):
        flat, flat_info = flat_step(key, flat)
        tree, tree_info = tree_step(key, tree)
        assert tree.position["a"].shape == (2,) and tree.position["b"].shape == ()
        np.testing.assert_allclose(tree.position["a"], flat.position[:2], rtol=1e-6)
        np.testing.assert_allclose(tree.position["b"], flat.position[2], rtol=1e-6)
        assert bool(tree_info.accepted) == bool(flat_info.accepted)


def test_no_retrace_for_new_data():
    traces = []

    def log_density(x):
        traces.append(1)
        return -0.5 * jnp.sum(x * x)

    init, step = mcmc.metropolis(log_density, mcmc.random_walk(1.0))
    mcmc.anneal(jax.random.key(0), step, init(jnp.zeros(3)), jnp.ones(20), thin=2)
    step(jax.random.key(1), init(jnp.zeros(3)), 1.0)
    count = len(traces)
    state = init(jnp.ones(3))
    mcmc.anneal(jax.random.key(2), step, state, jnp.linspace(2.0, 1.0, 20), thin=2)
    step(jax.random.key(3), state, 0.5)
    step(jax.random.key(4), init(jnp.full(3, 4.0)), jnp.array(3.0))
    assert len(traces) == count


def _gaussian_init_step():
    return mcmc.metropolis(gaussian_log_density, mcmc.random_walk(1.0))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: mcmc.random_walk(jnp.ones((2, 2))), "scale"),
        (lambda: mcmc.random_walk(-1.0), "scale"),
        (lambda: mcmc.random_walk(jnp.array([1.0, jnp.nan])), "scale"),
        (
            lambda: mcmc.metropolis(gaussian_log_density, mcmc.random_walk(jnp.ones(3)))[0](
                jnp.zeros(2)
            ),
            "scale",
        ),
        (lambda: mcmc.metropolis(gaussian_log_density, object()), "proposal"),
        (
            lambda: mcmc.metropolis(gaussian_log_density, mcmc.random_walk(1.0))[0](
                jnp.array([0.0, jnp.nan])
            ),
            "position",
        ),
        (
            lambda: mcmc.metropolis(lambda x: x, mcmc.random_walk(1.0))[0](jnp.zeros(2)),
            "log_density",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, mcmc.independence(lambda k: jnp.zeros(3), lambda x: 0.0)
            )[0](jnp.zeros(2)),
            "proposal: sample",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, mcmc.independence(lambda k: jnp.zeros(2), lambda x: x)
            )[0](jnp.zeros(2)),
            "proposal: log_prob",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, [mcmc.random_walk(1.0)] * 2, blocks=((0, 1), (1,))
            ),
            "blocks",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, [mcmc.random_walk(1.0)] * 2, blocks=((0,), (2,))
            )[0](jnp.zeros(2)),
            "blocks",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, [mcmc.random_walk(1.0)] * 2, blocks=((0,), (-1,))
            ),
            "blocks",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, [mcmc.random_walk(1.0)] * 2, blocks=((0,), ())
            ),
            "blocks",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density, mcmc.random_walk(1.0), blocks=((0,), (1,))
            ),
            "proposal",
        ),
        (
            lambda: mcmc.metropolis(
                gaussian_log_density,
                [mcmc.random_walk(jnp.ones(2)), mcmc.random_walk(1.0)],
                blocks=((0,), (1,)),
            )[0](jnp.zeros(2)),
            "scale",
        ),
    ],
)
def test_bad_construction(call, message):
    with pytest.raises(ValueError, match=message):
        call()


# Wrong *types* get the same named ValueError as wrong values.
@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: mcmc.independence(1.0, lambda x: x), "sample_fn"),
        (lambda: mcmc.metropolis(3.0, mcmc.random_walk(1.0)), "log_density"),
        (lambda: mcmc.anneal(0, _gaussian_init_step()[1], None, jnp.ones(3)), "key"),
        (
            lambda: mcmc.anneal(
                jax.random.key(0), _gaussian_init_step()[1], jnp.zeros(2), jnp.ones(3)
            ),
            "init_state",
        ),
    ],
)
def test_wrong_argument_types(call, message):
    with pytest.raises(ValueError, match=message):
        call()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"temperatures": jnp.array([1.0, 0.0, 1.0])}, "temperatures"),
        ({"temperatures": jnp.array([1.0, -2.0])}, "temperatures"),
        ({"temperatures": jnp.array([1.0, jnp.nan])}, "temperatures"),
        ({"temperatures": jnp.ones((2, 2))}, "temperatures"),
        ({"thin": 0}, "thin"),
        ({"thin": 5}, "thin"),
        (
            {"init_state": mcmc.MetropolisState(jnp.array([jnp.nan, 0.0]), jnp.array(0.0))},
            "init_state",
        ),
    ],
)
def test_bad_anneal_arguments(gaussian_sampler, kwargs, message):
    init, step = gaussian_sampler
    args = {
        "key": jax.random.key(0),
        "init_state": init(jnp.zeros(2)),
        "temperatures": jnp.ones(4),
        "thin": 1,
    }
    args.update(kwargs)
    with pytest.raises(ValueError, match=message):
        mcmc.anneal(args["key"], step, args["init_state"], args["temperatures"], thin=args["thin"])


@pytest.mark.parametrize("temperature", [0.0, -1.0, float("nan"), jnp.array(-0.5)])
def test_bad_step_temperature(gaussian_sampler, temperature):
    init, step = gaussian_sampler
    with pytest.raises(ValueError, match="temperature"):
        step(jax.random.key(0), init(jnp.zeros(2)), temperature)
