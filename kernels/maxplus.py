"""Max-plus (tropical) kernels behind Viterbi max-sum decoding (paper 003 sec. 4.2).

In the max-plus semiring "addition" is ``max`` and "multiplication" is ``+``, so one Viterbi step
(the max-sum message of paper 003 eq. 5) is a max-plus vector-matrix product and a run of steps is
a max-plus matrix product, which is associative (the basis of the parallel-in-time schedule).
All kernels work on log-probabilities where ``-inf`` marks an impossible move; ``-inf + -inf``
stays ``-inf``, so no NaN can appear as long as no input is ``+inf`` or NaN.

Kernels:
    maxplus_vecmat         best[j] = max_i delta[i] + log_A[i, j]  (dense, O(S^2)).
    maxplus_vecmat_columns the same for every column of a batch-minor ``(S, N)`` delta.
    maxplus_vecmat_sparse  the same with each destination's B possible sources listed, O(S B).
    maxplus_argmax         source[j] = argmax_i delta[i] + log_A[i, j]  (dense back-pointers).
    maxplus_matmul         C[i, k] = max_j A[i, j] + B[j, k].
    first_argmax           ``jnp.argmax`` (first maximum) as two vectorised reductions.

The value and the argmax are separate kernels on purpose: on XLA:CPU a plain max-reduction over
the source axis is vectorised while the (value, index) reduction behind ``jnp.argmax`` is not,
so an argmax costs at least a max plus a second pass and much more in practice. The
sequential decoder therefore runs max-only steps and recovers back-pointers along the decoded
path alone. Ties are broken towards the lowest source index (``jnp.argmax`` returns the first
maximum). Reductions are folded into 8 partial results first (``_fold``) so that XLA:CPU can
overlap them; the dense kernels are fastest when the reduced size is a multiple of 8.
"""

from __future__ import annotations

import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Float, Int

__all__ = [
    "maxplus_vecmat",
    "maxplus_vecmat_columns",
    "maxplus_vecmat_sparse",
    "maxplus_argmax",
    "maxplus_matmul",
    "first_argmax",
]

_FOLDS = 3  # halvings of a reduced axis before its reduction (8 partial results)
_COLUMN_FOLDS = 4  # at most 16 partials in maxplus_vecmat_columns ...
_COLUMN_MIN_ROWS = 3  # ... as long as at least 3 rows of them remain


def _fold(x: Array, combine, axis: int, folds: int = _FOLDS, min_size: int = 1) -> Array:
    """Halve ``axis`` with ``combine(first half, second half)`` while even, at most ``folds`` times
    and never below ``min_size``.

    The fold is elementwise and fuses into the reduction that follows, which then combines 8
    independent partial results per step: XLA:CPU otherwise emits one serial chain of vector
    maxes (or mins) per output vector, bound by the instruction latency (timings:
    ``benchmarks/core/viterbi.py``). Max and min are exact, so the result equals the plain
    reduction.
    """
    for _ in range(folds):
        half, odd = divmod(x.shape[axis], 2)
        if odd or half < min_size:
            break
        x = combine(
            lax.slice_in_dim(x, 0, half, axis=axis), lax.slice_in_dim(x, half, 2 * half, axis=axis)
        )
    return x


def maxplus_vecmat(
    delta: Float[Array, " S"], log_transition: Float[Array, "S S"]
) -> Float[Array, " S"]:
    """Dense max-plus vector-matrix product.

    Args:
        delta: best prefix log-score of each source state.
        log_transition: ``log_transition[i, j]`` = log p(s_t = j | s_{t-1} = i) (row = from).

    Returns:
        ``best[j] = max_i delta[i] + log_transition[i, j]``.
    """
    return jnp.max(_fold(delta[:, None] + log_transition, jnp.maximum, 0), axis=0)


def maxplus_vecmat_columns(
    delta: Float[Array, "S N"], log_transition: Float[Array, "S S"]
) -> Float[Array, "S N"]:
    """:func:`maxplus_vecmat` of every column of a batch-minor delta, in one kernel.

    Returns ``best[j, n] = max_i delta[i, n] + log_transition[i, j]``. The batch is the
    minor (contiguous) axis, so the reduction over the sources combines whole rows of N
    sequences: faster than ``jax.vmap(maxplus_vecmat)`` for small S and large N on CPU (the
    crossover is in ``jaxpose.core.hmm``), slower otherwise. The source axis is folded up to 4
    times but never below 3 rows (folding further was slower on CPU).
    """
    x = delta[:, None, :] + log_transition[:, :, None]
    return jnp.max(_fold(x, jnp.maximum, 0, _COLUMN_FOLDS, _COLUMN_MIN_ROWS), axis=0)


def maxplus_vecmat_sparse(
    delta: Float[Array, " S"],
    predecessors: Int[Array, "S B"],
    log_prob: Float[Array, "S B"],
) -> Float[Array, " S"]:
    """Max-plus step with in-neighbour lists, O(S B) instead of O(S^2).

    Args:
        delta: best prefix log-score of each source state.
        predecessors: ``predecessors[j, b]`` is the b-th possible source of destination ``j``.
        log_prob: ``log_prob[j, b]`` = log p(s_t = j | s_{t-1} = predecessors[j, b]); padding
            entries are ``-inf``.

    Returns:
        ``best[j] = max_b delta[predecessors[j, b]] + log_prob[j, b]``.
    """
    return jnp.max(delta[predecessors] + log_prob, axis=1)


def first_argmax(x: Float[Array, "*shape"], axis: int = -1) -> Int[Array, "*rest"]:
    """int32 index of the first maximum of ``x`` along ``axis`` (= ``jnp.argmax``, no NaN).

    Computed as a max-reduction followed by a min-reduction over the indices that attain it,
    both through :func:`_fold`: two reductions that XLA:CPU vectorises, where the single
    (value, index) reduction behind ``jnp.argmax`` is scalar. An all ``-inf`` slice gives 0, as
    ``jnp.argmax`` does.
    """
    axis = axis % x.ndim
    best = jnp.max(_fold(x, jnp.maximum, axis), axis=axis, keepdims=True)
    shape = [1] * x.ndim
    shape[axis] = x.shape[axis]
    index = jnp.arange(x.shape[axis], dtype=jnp.int32).reshape(shape)
    candidates = jnp.where(x == best, index, x.shape[axis])
    return jnp.min(_fold(candidates, jnp.minimum, axis), axis=axis)


def maxplus_argmax(
    delta: Float[Array, " S"], log_transition: Float[Array, "S S"]
) -> Int[Array, " S"]:
    """Dense Viterbi back-pointers: int32 ``argmax_i delta[i] + log_transition[i, j]``."""
    return first_argmax(delta[:, None] + log_transition, axis=0)


def maxplus_matmul(
    a: Float[Array, "*batch I J"], b: Float[Array, "*batch J K"]
) -> Float[Array, "*batch I K"]:
    """Max-plus matrix product ``C[..., i, k] = max_j a[..., i, j] + b[..., j, k]``.

    The broadcast sum is a producer of the reduction, which XLA fuses, so the (I, J, K) cube is
    not stored; the work is O(I J K) per product.
    """
    return jnp.max(a[..., :, :, None] + b[..., None, :, :], axis=-2)
