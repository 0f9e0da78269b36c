"""Max-plus kernels (jaxpose.kernels.maxplus) against explicit numpy loops over the sources."""

import jax.numpy as jnp
import numpy as np
from jaxpose.kernels.maxplus import (
    maxplus_argmax,
    maxplus_matmul,
    maxplus_vecmat,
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


def test_sparse_vecmat_equals_dense_with_padding():
    delta, log_a = _random(4, 6), _random(6, 6, 6)
    predecessors = np.tile(np.arange(6), (6, 1))
    log_prob = log_a.T.copy()
    predecessors = np.concatenate([predecessors, np.zeros((6, 2), int)], axis=1)  # padding
    log_prob = np.concatenate([log_prob, np.full((6, 2), -np.inf)], axis=1)
    dense = maxplus_vecmat(jnp.asarray(delta, jnp.float32), jnp.asarray(log_a, jnp.float32))
    sparse = maxplus_vecmat_sparse(jnp.asarray(delta, jnp.float32), jnp.asarray(predecessors),
                                   jnp.asarray(log_prob, jnp.float32))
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
    np.testing.assert_allclose(maxplus_matmul(ab, f32[2]),
                               maxplus_matmul(f32[0], maxplus_matmul(f32[1], f32[2])), rtol=1e-6)
