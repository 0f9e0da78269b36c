"""Max-plus kernels (jaxpose.kernels.maxplus) against explicit numpy loops over the sources."""

import jax.numpy as jnp
import numpy as np
from jaxpose.kernels.maxplus import (
    first_argmax,
    maxplus_argmax,
    maxplus_matmul,
    maxplus_vecmat,
    maxplus_vecmat_columns,
    maxplus_vecmat_sparse,
)


def _random(seed, *shape):
    x = np.random.default_rng(seed).normal(size=shape)
    x[np.random.default_rng(seed + 1).random(shape) < 0.3] = -np.inf
    return x


def test_vecmat_and_argmax_match_a_loop_over_sources():
    delta, log_a = _random(0, 7), _random(2, 7, 5)
    log_a[0] = 0.0  # every destination has a finite source
    best = np.full(5, -np.inf)
    source = np.zeros(5, int)
    for i in range(7):  # first maximum wins, like jnp.argmax
        better = delta[i] + log_a[i] > best
        best = np.where(better, delta[i] + log_a[i], best)
        source = np.where(better, i, source)
    got = maxplus_vecmat(jnp.asarray(delta, jnp.float32), jnp.asarray(log_a, jnp.float32))
    np.testing.assert_allclose(got, best, rtol=1e-6)
    arg = maxplus_argmax(jnp.asarray(delta, jnp.float32), jnp.asarray(log_a, jnp.float32))
    assert arg.dtype == jnp.int32
    np.testing.assert_array_equal(arg, source)


def test_folded_vecmat_and_argmax_match_a_loop_for_even_sizes():
    """Source counts 48 (3 folds), 12 (2 folds, then 3) and 2 take the folded reductions."""
    for seed, num_sources in [(20, 48), (22, 12), (24, 2)]:
        delta, log_a = _random(seed, num_sources), _random(seed + 2, num_sources, 9)
        log_a[-1] = 0.0  # every destination has a finite source (the last one)
        delta[0], delta[-1] = 0.5, 0.0
        log_a[1:-1, :4] -= 10.0  # destinations 0-3: exact tie of sources 0 and last at -1
        log_a[0, :4], log_a[-1, :4] = -1.5, -1.0
        best = np.full(9, -np.inf)
        source = np.zeros(9, int)
        for i in range(num_sources):
            better = delta[i] + log_a[i] > best
            best = np.where(better, delta[i] + log_a[i], best)
            source = np.where(better, i, source)
        d32, a32 = jnp.asarray(delta, jnp.float32), jnp.asarray(log_a, jnp.float32)
        np.testing.assert_allclose(maxplus_vecmat(d32, a32), best, rtol=1e-6)
        np.testing.assert_array_equal(maxplus_argmax(d32, a32), np.argmax(d32[:, None] + a32, 0))


def test_vecmat_columns_equals_a_loop_over_sources_for_every_column():
    """Source counts 48 (4 folds, 3 rows), 32 (3 folds, 4 rows), 8, 7 (no fold) and 104."""
    for seed, num_sources in [(30, 48), (32, 32), (34, 8), (36, 7), (38, 104)]:
        deltas, log_a = _random(seed, num_sources, 5), _random(seed + 2, num_sources, 9)
        log_a[:, 8] = -np.inf  # a destination no source reaches stays -inf
        deltas[:, 4] = -np.inf  # and so does a column with no possible state
        deltas, log_a = deltas.astype(np.float32), log_a.astype(np.float32)
        best = np.full((9, 5), -np.inf, np.float32)
        for i in range(num_sources):  # float32 sums, so max and + match exactly
            best = np.maximum(best, deltas[i][None, :] + log_a[i][:, None])
        got = maxplus_vecmat_columns(jnp.asarray(deltas), jnp.asarray(log_a))
        np.testing.assert_array_equal(got, best)
        for n in range(5):  # column by column it is maxplus_vecmat, exactly
            np.testing.assert_array_equal(got[:, n], maxplus_vecmat(deltas[:, n], log_a))


def test_first_argmax_equals_jnp_argmax_with_ties_and_all_minus_inf():
    x = np.round(np.random.default_rng(30).normal(size=(6, 16, 5)), 0)  # many exact ties
    x[np.random.default_rng(31).random(x.shape) < 0.3] = -np.inf
    x[2, :, 1] = -np.inf  # an all -inf slice along axis 1
    x[4, 3, :] = -np.inf  # ... and along axis 2
    x = jnp.asarray(x, jnp.float32)
    for axis in (0, 1, 2, -1):
        got = first_argmax(x, axis=axis)
        assert got.dtype == jnp.int32
        np.testing.assert_array_equal(got, jnp.argmax(x, axis=axis))
    np.testing.assert_array_equal(first_argmax(x[0, :, 0]), jnp.argmax(x[0, :, 0]))


def test_sparse_vecmat_equals_dense_with_padding():
    delta, log_a = _random(4, 6), _random(6, 6, 6)
    predecessors = np.tile(np.arange(6), (6, 1))
    log_prob = log_a.T.copy()
    predecessors = np.concatenate([predecessors, np.zeros((6, 2), int)], axis=1)  # padding
    log_prob = np.concatenate([log_prob, np.full((6, 2), -np.inf)], axis=1)
    dense = maxplus_vecmat(jnp.asarray(delta, jnp.float32), jnp.asarray(log_a, jnp.float32))
    sparse = maxplus_vecmat_sparse(
        jnp.asarray(delta, jnp.float32),
        jnp.asarray(predecessors),
        jnp.asarray(log_prob, jnp.float32),
    )
    np.testing.assert_array_equal(sparse, dense)


def test_matmul_matches_loops_is_associative_and_never_nan():
    a, b, c = _random(8, 2, 4, 3), _random(10, 2, 3, 5), _random(12, 2, 5, 2)
    expected = np.full((2, 4, 5), -np.inf)
    for n in range(2):
        for j in range(3):
            expected[n] = np.maximum(expected[n], a[n, :, j, None] + b[n, j, None, :])
    f32 = [jnp.asarray(x, jnp.float32) for x in (a, b, c)]
    ab = maxplus_matmul(f32[0], f32[1])
    np.testing.assert_allclose(ab, expected, rtol=1e-6)
    assert not np.isnan(np.asarray(ab)).any()
    np.testing.assert_allclose(
        maxplus_matmul(ab, f32[2]),
        maxplus_matmul(f32[0], maxplus_matmul(f32[1], f32[2])),
        rtol=1e-6,
    )
