"""Viterbi max-sum decoding with beam pruning (paper 003 sec. 4.2).

The assembly parser of paper 003 models a video as an HMM over assembly states s_t with
per-frame observation log-likelihoods log p(I_t | s_t) (template registration, sec. 4.2.2) and
decodes the MAP state sequence by max-sum message passing (eq. 5):

    delta_1(s)     = log pi(s) + log p(I_1 | s)
    delta_t(s)     = max_r [delta_{t-1}(r) + log A(r, s)] + log p(I_t | s)
    log_score      = max_s delta_T(s) = max_{s_1:T} log p(I_1:T, s_1:T)

Beam pruning (sec. 4.2.1, eq. 6) drops, after each step, every state whose best prefix score is
below G times the best one, ``delta_t(s) < log G + max_r delta_t(r)``; pruned states stay in the
static-shaped arrays as ``-inf``. The hypothesis set at t + 1 is every state with nonzero
transition probability from a surviving state (at t = 1: every state with nonzero initial
probability). States whose prefix score is already ``-inf`` (probability zero) are treated as
pruned for every G, so the hypothesis set only grows from possible states; G = 0 is exact Viterbi.

Everything is in log space; ``-inf`` in ``log_initial``, ``log_transition`` or
``log_likelihood`` marks an impossible start, move or observation and never produces NaN.

Implementation notes. Prefix scores are carried relative to their running best (offsets summed
apart), so argmaxes compare numbers of order one instead of |log p| ~ 1e4-1e5 where float32
rounding flips near-ties. The sequential schedule stores the (T, S) pruned prefix scores
rather than (T, S) back-pointers and recomputes the back-pointer of the decoded state only, on
the way back: a max-only step vectorises on XLA:CPU while the (value, index) reduction behind
``jnp.argmax`` does not (see ``jaxpose.kernels.maxplus``). The hypothesis sets are the finite
relaxed scores max_r delta_{t-1}(r) + log A(r, s) (reachable from a survivor), so those cost
one comparison. Dense states are padded with impossible ones to a multiple of 8, the size the
folded max-plus kernel runs fastest on, and a large enough dense batch of small S runs
batch-minor, all sequences in one max-plus step (``_COLUMNS_MAX_STATES``).

Public API:
    Decoding            result NamedTuple (path, log_score, visited, visited_fraction).
    max_sum             decode one sequence (``schedule="sequential"`` or ``"associative"``).
    max_sum_batch       decode a batch of sequences of different lengths (vmap + length masks;
                        a concrete batch is split into shards decoded on host threads).

Transition matrices may be dense or :class:`~jaxpose.core.hmm_transitions.SparseTransitions`;
:func:`~jaxpose.core.hmm_transitions.estimate_transitions` builds them from labelled sequences.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxpose._checks import check_array, check_choice, check_int, check_probability, is_concrete
from jaxpose._threads import available_cores, map_shards
from jaxpose.core._hmm_checks import check_lengths, check_log, outside
from jaxpose.core.hmm_transitions import SparseTransitions
from jaxpose.kernels.maxplus import (
    first_argmax,
    maxplus_argmax,
    maxplus_matmul,
    maxplus_vecmat,
    maxplus_vecmat_columns,
    maxplus_vecmat_sparse,
)

__all__ = [
    "Decoding",
    "max_sum",
    "max_sum_batch",
    "PADDING",
    "SCHEDULES",
]

SCHEDULES = ("sequential", "associative")
PADDING = -1  # value of Decoding.path past the sequence length
_STATE_MULTIPLE = 8  # dense sequential decoding pads S up to a multiple of this
# Dense sequential batches decode batch-minor (one maxplus_vecmat_columns per step) when the
# padded S <= _COLUMNS_MAX_STATES and N >= _COLUMNS_MIN_BATCH, else as a vmap of single
# sequences: the crossover of the two on CPU (benchmarks/core/viterbi.py).
_COLUMNS_MAX_STATES = 64
_COLUMNS_MIN_BATCH = 32
_UNROLL = 4  # unroll of the forward scan (faster than 1 on CPU)
_SHARDS_PER_THREAD = 2  # max_sum_batch: shards of a concrete batch per host thread


class Decoding(NamedTuple):
    """Result of :func:`max_sum` (a leading batch axis N for :func:`max_sum_batch`).

    Attributes:
        path: ``(T,) int32`` MAP state sequence argmax_{s_1:T} p(I_1:T, s_1:T) (eq. 5); with
            pruning, the best sequence inside the pruned hypothesis sets. Entries at
            ``t >= length`` are padding and equal ``PADDING`` (-1).
        log_score: ``()`` log p(I_1:T, s_1:T) of ``path``, which is the max over all paths when
            G = 0 (and never above it when G > 0). ``-inf`` when no path is possible (then
            ``path`` is arbitrary).
        visited: ``(T, S) bool`` hypothesis set at each step (sec. 4.2.1): ``visited[0]`` is the
            support of the initial distribution, ``visited[t]`` every state reachable with
            nonzero transition probability from a state that survived pruning at t - 1.
            False at ``t >= length``.
        visited_fraction: ``()`` mean of ``visited`` over the valid steps, as plotted in the
            paper's Fig. 8 (bottom row).
    """

    path: Int[Array, "*batch T"]
    log_score: Float[Array, "*batch"]
    visited: Bool[Array, "*batch T S"]
    visited_fraction: Float[Array, "*batch"]


Transitions = Float[Array, "S S"] | SparseTransitions


# ----------------------------------------------------------------------------- kernels


def _relax(delta: Float[Array, "S ..."], transitions: Transitions) -> Float[Array, "S ..."]:
    """max_r delta(r) + log A(r, s) for every s (dense or sparse; dense also batch-minor)."""
    if isinstance(transitions, SparseTransitions):
        return maxplus_vecmat_sparse(delta, transitions.predecessors, transitions.log_prob)
    if delta.ndim == 2:
        return maxplus_vecmat_columns(delta, transitions)
    return maxplus_vecmat(delta, transitions)


def _best_source(
    delta: Float[Array, "S ..."], transitions: Transitions, state: Int[Array, "*N"]
) -> Int[Array, "*N"]:
    """argmax_r delta(r) + log A(r, state): the back-pointer of one state, O(S) or O(B).

    Dense transitions also take a batch-minor ``(S, N)`` delta and N states."""
    if isinstance(transitions, SparseTransitions):
        sources = transitions.predecessors[state]
        scores = delta[sources] + transitions.log_prob[state]
        return sources[first_argmax(scores)]
    return first_argmax(delta + transitions[:, state], axis=0)


def _hypotheses(
    survivors: Bool[Array, "T S"], log_transition: Float[Array, "S S"]
) -> Bool[Array, "T S"]:
    """Sec. 4.2.1: the states reachable with nonzero probability from each step's survivors.

    ``reachable[t, s] = any_r survivors[t, r] & (log A(r, s) > -inf)``, computed for all steps
    at once by the associative schedule as a 0/1 matrix product (counts <= S are exact in
    float32); the sequential one reads it off its relaxed scores instead.
    """
    possible = (log_transition > -jnp.inf).astype(jnp.float32)
    return survivors.astype(jnp.float32) @ possible > 0


def _normalise(x: Float[Array, "*shape"], axis) -> tuple[Float[Array, "*shape"], Array]:
    """``(x - m, m)`` with m the max of x over ``axis`` (kept dims), 0 where that max is -inf.

    Scores are kept relative to their running best (the offsets are summed separately) so that
    every argmax compares numbers of order one, not the O(T) joint log-probability itself: with
    T = 1000 the latter reaches ~1e4 where float32 resolves only ~1e-3.
    """
    best = jnp.max(x, axis=axis, keepdims=True)
    best = jnp.where(best > -jnp.inf, best, 0.0)
    return x - best, best


def _prune(delta: Float[Array, "S ..."], log_g: Float[Array, ""], axis: int) -> tuple[Array, Array]:
    """Eq. 6: mask (-inf) every state with delta < log G + max delta (log G = -inf keeps all).

    ``axis`` is the state axis. Returns the surviving scores relative to the best one and that
    best score (the state axis dropped).
    """
    relative, best = _normalise(delta, axis=axis)
    return jnp.where(relative >= log_g, relative, -jnp.inf), jnp.squeeze(best, axis)


def _sequential(
    log_initial: Float[Array, " S"],
    transitions: Transitions,
    log_likelihood: Float[Array, "T S *N"],
    log_g: Float[Array, ""],
    length: Int[Array, "*N"],
) -> tuple[Int[Array, "T ..."], Float[Array, "*N"], Bool[Array, "T-1 S *N"]]:
    """Forward max-only scan, then an O(T S) backtrack; one sequence or a batch-minor batch.

    The state axis comes first and optional trailing axes N are independent sequences, each
    normalised, pruned and masked by its own length with the same float operations; dense
    batches run one :func:`maxplus_vecmat_columns` per step (see ``_COLUMNS_MAX_STATES``).

    Each step stores the pruned prefix scores ``delta_t = prune(reached_t + log p(I_t | .))``
    (relative to their best) and whether the relaxed scores
    ``reached_t(s) = max_r delta_{t-1}(r) + log A(r, s)`` are finite: that is the hypothesis set,
    since ``reached_t(s)`` is finite iff some surviving r (pruned ones are ``-inf``) moves to s
    with nonzero probability (storing delta_t inside the loop is cheaper than recomputing it
    for all t afterwards from stored relaxed scores). Back-pointers are not stored: on the way
    back the source of the decoded state at t is recomputed as
    argmax_r delta_{t-1}(r) + log A(r, s_t), so the result is identical to a stored-back-pointer
    Viterbi.

    Returns the path, its log-score and the hypothesis sets of steps 1 .. T-1 (meaningless
    past ``length``).
    """
    num_steps = log_likelihood.shape[0]
    steps = jnp.arange(1, num_steps)

    def forward(carry, inputs):
        delta, offset = carry
        lik, t = inputs
        reached = _relax(delta, transitions)
        new, best = _prune(reached + lik, log_g, axis=0)
        valid = t < length
        carry = jnp.where(valid, new, delta), jnp.where(valid, offset + best, offset)
        return carry, (new, reached > -jnp.inf)

    initial = jnp.expand_dims(log_initial, tuple(range(1, log_likelihood.ndim - 1)))
    first = _prune(initial + log_likelihood[0], log_g, axis=0)
    (last_delta, offset), (later, reached) = lax.scan(
        forward, first, (log_likelihood[1:], steps), unroll=_UNROLL
    )
    deltas = jnp.concatenate([first[0][None], later])[: num_steps - 1]  # delta_0 .. delta_{T-2}
    last = first_argmax(last_delta, axis=0)

    def backward(state, inputs):
        delta, t = inputs
        prev = jnp.where(t < length, _best_source(delta, transitions, state), state)
        return prev, prev

    _, earlier = lax.scan(backward, last, (deltas, steps), reverse=True)
    path = jnp.concatenate([earlier, last[None]])
    return path, offset + jnp.max(last_delta, axis=0), reached


def _maxplus_combine(early: tuple[Array, Array], late: tuple[Array, Array]):
    """Product of two offset-normalised max-plus matrices (M, c), meaning M + c."""
    # the barrier stops XLA from fusing the O(S^3) product into both of its consumers (the max
    # and the subtraction), which would compute it twice
    product = lax.optimization_barrier(maxplus_matmul(early[0], late[0]))
    product, best = _normalise(product, axis=(-2, -1))
    return product, early[1] + late[1] + best[..., 0, 0]


def _associative(
    log_initial: Float[Array, " S"],
    log_transition: Float[Array, "S S"],
    log_likelihood: Float[Array, "T S"],
    length: Int[Array, ""],
) -> tuple[Int[Array, " T"], Float[Array, ""], Float[Array, "T-1 S"]]:
    """Parallel-in-time max-sum: O(T S^3) work, O(S^3 log T) depth.

    Step t >= 1 is the max-plus matrix E_t(r, s) = log A(r, s) + log p(I_t | s) and step 0 the
    matrix whose every row is delta_1, so every row of the prefix product E_0 E_1 ... E_t is
    delta_{t+1}. Padding steps are the max-plus identity. Every matrix is carried as
    (M - max M, max M) for precision. Back-pointers for all t come from one vectorised argmax;
    the backtrack composes them with a second associative scan over the reversed steps.
    Returns what :func:`_sequential` returns.
    """
    num_steps, num_states = log_likelihood.shape
    valid = jnp.arange(1, num_steps) < length
    identity = jnp.where(jnp.eye(num_states, dtype=bool), 0.0, -jnp.inf)
    moves = log_transition[None] + log_likelihood[1:, None, :]
    moves = jnp.where(valid[:, None, None], moves, identity)
    first = jnp.broadcast_to(log_initial + log_likelihood[0], (1, num_states, num_states))
    matrices, offsets = _normalise(jnp.concatenate([first, moves]), axis=(-2, -1))
    matrices = lax.optimization_barrier(matrices)  # built once, not inside the first products
    prefix, offsets = lax.associative_scan(_maxplus_combine, (matrices, offsets[:, 0, 0]))
    deltas = prefix[:, 0, :]  # delta_{t+1} - offsets[t]

    pointers = jax.vmap(maxplus_argmax, in_axes=(0, None))(deltas[:-1], log_transition)
    states = jnp.arange(num_states, dtype=jnp.int32)
    pointers = jnp.where(valid[:, None], pointers, states)

    # maps[t][s] = state at t of the best path ending in s at T - 1 (suffix compositions)
    suffix = jnp.concatenate([pointers, states[None]])[::-1]
    maps = lax.associative_scan(lambda acc, step: jnp.take_along_axis(step, acc, -1), suffix)
    last = first_argmax(deltas[-1])
    reached = _hypotheses(deltas[:-1] > -jnp.inf, log_transition)
    return maps[::-1, last], offsets[-1] + jnp.max(deltas[-1]), reached


def _pad_states(
    log_initial: Float[Array, " S"],
    log_transition: Float[Array, "S S"],
    log_likelihood: Float[Array, "*N T S"],
) -> tuple[Array, Array, Array]:
    """Append impossible (-inf) states up to a multiple of ``_STATE_MULTIPLE``.

    They are never reached, so paths and scores are unchanged; the folded dense max-plus step
    (``jaxpose.kernels.maxplus``) runs fastest on such sizes.
    """
    pad = -log_initial.shape[0] % _STATE_MULTIPLE
    return (
        jnp.pad(log_initial, (0, pad), constant_values=-jnp.inf),
        jnp.pad(log_transition, ((0, pad), (0, pad)), constant_values=-jnp.inf),
        jnp.pad(
            log_likelihood,
            [(0, 0)] * (log_likelihood.ndim - 1) + [(0, pad)],
            constant_values=-jnp.inf,
        ),
    )


def _decode_one(
    log_initial: Float[Array, " S"],
    transitions: Transitions,
    log_likelihood: Float[Array, "T S"],
    log_g: Float[Array, ""],
    length: Int[Array, ""],
    schedule: str,
) -> Decoding:
    num_states = log_likelihood.shape[1]
    if schedule == "sequential":
        padded = (log_initial, transitions, log_likelihood)
        if not isinstance(transitions, SparseTransitions):
            padded = _pad_states(*padded)
        path, log_score, reached = _sequential(*padded, log_g, length)
    else:
        dense = (
            transitions.to_dense() if isinstance(transitions, SparseTransitions) else transitions
        )
        path, log_score, reached = _associative(log_initial, dense, log_likelihood, length)
    return _decoding(log_initial, path, log_score, reached[:, :num_states], length)


def _decoding(
    log_initial: Float[Array, " S"],
    path: Int[Array, "T ..."],
    log_score: Float[Array, "*N"],
    reached: Bool[Array, "T-1 S *N"],
    length: Int[Array, "*N"],
) -> Decoding:
    """Assemble a :class:`Decoding` in :func:`_sequential`'s layout (optional trailing batch).

    Masks the hypothesis sets and the path past ``length``. The count behind
    ``visited_fraction`` is an int32 sum over the leading axes (faster than the bool reduction
    over a batch-minor array).
    """
    num_steps, num_states = path.shape[0], log_initial.shape[0]
    batch = length.shape
    valid = jnp.arange(num_steps).reshape((num_steps,) + (1,) * len(batch)) < length
    initial = jnp.expand_dims(log_initial > -jnp.inf, tuple(range(1, len(batch) + 1)))
    initial = jnp.broadcast_to(initial, (1, num_states) + batch)
    visited = jnp.concatenate([initial, jnp.expand_dims(valid[1:], 1) & reached])
    count = jnp.sum(visited.reshape((-1,) + batch).astype(jnp.int32), axis=0)
    fraction = count / (length * num_states)
    path = jnp.where(valid, path, PADDING)
    return Decoding(path, log_score, visited, fraction.astype(log_score.dtype))


_decode = jax.jit(_decode_one, static_argnames="schedule")


@partial(jax.jit, static_argnames="schedule")
def _decode_batch(
    log_initial: Float[Array, " S"],
    transitions: Transitions,
    log_likelihood: Float[Array, "N T S"],
    log_g: Float[Array, ""],
    lengths: Int[Array, " N"],
    schedule: str,
) -> Decoding:
    num_states = log_initial.shape[0]
    if (
        schedule == "sequential"
        and not isinstance(transitions, SparseTransitions)
        and num_states + -num_states % _STATE_MULTIPLE <= _COLUMNS_MAX_STATES
        and log_likelihood.shape[0] >= _COLUMNS_MIN_BATCH
    ):
        # batch-minor: (T, S, N) likelihoods, all N sequences in each max-plus step
        padded_initial, padded_transition, padded_likelihood = _pad_states(
            log_initial, transitions, log_likelihood
        )
        path, log_score, reached = _sequential(
            padded_initial,
            padded_transition,
            jnp.transpose(padded_likelihood, (1, 2, 0)),
            log_g,
            lengths,
        )
        path, log_score, visited, fraction = _decoding(
            log_initial, path, log_score, reached[:, :num_states], lengths
        )
        return Decoding(path.T, log_score, jnp.transpose(visited, (2, 0, 1)), fraction)
    one = partial(_decode_one, schedule=schedule)
    return jax.vmap(one, in_axes=(None, None, 0, None, 0))(
        log_initial, transitions, log_likelihood, log_g, lengths
    )


def _check_transitions(log_transition: object, dims: dict) -> Transitions:
    if not isinstance(log_transition, SparseTransitions):
        return check_log("log_transition", log_transition, ("S", "S"), dims)
    predecessors = check_array(
        "log_transition.predecessors",
        log_transition.predecessors,
        ("S", "B"),
        dims=dims,
        dtype="int",
    )
    if outside(predecessors, 0, dims["S"] - 1):
        raise ValueError(f"log_transition.predecessors: expected indices in [0, {dims['S']})")
    log_prob = check_log("log_transition.log_prob", log_transition.log_prob, ("S", "B"), dims)
    return SparseTransitions(predecessors.astype(jnp.int32), log_prob)


def _check_inputs(log_initial, log_transition, log_likelihood, prune, schedule, batched):
    dims: dict[str, int] = {}
    log_initial = check_log("log_initial", log_initial, ("S",), dims)
    transitions = _check_transitions(log_transition, dims)
    lik_shape = ("N", "T", "S") if batched else ("T", "S")
    log_likelihood = check_log("log_likelihood", log_likelihood, lik_shape, dims)
    check_choice("schedule", schedule, SCHEDULES)
    check_probability("prune", prune)
    concrete = is_concrete(prune) if isinstance(prune, jax.Array) else True
    if concrete and float(prune) >= 1.0:
        raise ValueError(f"prune: expected G in [0, 1), got {float(prune)}")
    if schedule == "associative" and not (concrete and float(prune) == 0.0):
        raise ValueError(
            "prune: beam pruning is sequential by nature; use schedule='sequential' "
            "(the associative schedule needs prune=0)"
        )
    # log G in float64 on the host when G is concrete: G below float32's smallest normal
    # (~1.2e-38, log G = -87 nats) still prunes, as log-likelihoods of whole images need
    log_g = (
        jnp.asarray(np.log(np.float64(prune)) if float(prune) > 0 else -np.inf,
                    dtype=log_likelihood.dtype)
        if concrete
        else jnp.log(jnp.asarray(prune, dtype=log_likelihood.dtype))
    )  # fmt: skip
    return log_initial, transitions, log_likelihood, log_g, dims


# ----------------------------------------------------------------------------- public decoding


def max_sum(
    log_initial: ArrayLike,
    log_transition: ArrayLike | SparseTransitions,
    log_likelihood: ArrayLike,
    *,
    prune: ArrayLike = 0.0,
    schedule: str = "sequential",
    length: ArrayLike | None = None,
) -> Decoding:
    """Viterbi max-sum decoding of one sequence (paper 003 eq. 5) with beam pruning (eq. 6).

    Args:
        log_initial: ``(S,)`` log pi(s) = log p(s_1 = s); ``-inf`` = impossible start.
        log_transition: ``(S, S)`` log p(s_t = j | s_{t-1} = i) at ``[i, j]`` (row = from), or a
            :class:`SparseTransitions` with the same S.
        log_likelihood: ``(T, S)`` log p(I_t | s_t = s) (sums of log-likelihoods, e.g. RGB +
            depth, are fine, sec. 5.3.2).
        prune: the pruning coefficient G in [0, 1); 0 = exact Viterbi. May be a traced scalar
            with the sequential schedule (changing G never recompiles).
        schedule: ``"sequential"`` (``lax.scan`` over t, O(T S^2) or O(T S B) work) or
            ``"associative"`` (parallel in time, ``lax.associative_scan`` over max-plus matrix
            products: O(T S^3) work but O(log T) depth, worthwhile only on parallel hardware for
            small S). Pruning is inherently sequential, so ``"associative"`` with ``prune > 0``
            raises ``ValueError``.
        length: number of valid steps in [1, T] (default T); steps past it are ignored.

    Returns:
        A :class:`Decoding`.

    Raises:
        ValueError: shape mismatch between the three inputs, NaN or +inf in them, G outside
            [0, 1), an unknown schedule, pruning with the associative schedule, or a length
            outside [1, T]; the message names the argument.
    """
    log_initial, transitions, log_likelihood, log_g, dims = _check_inputs(
        log_initial, log_transition, log_likelihood, prune, schedule, batched=False
    )
    length = check_lengths("length", length, (), dims)
    return _decode(log_initial, transitions, log_likelihood, log_g, length, schedule=schedule)


def max_sum_batch(
    log_initial: ArrayLike,
    log_transition: ArrayLike | SparseTransitions,
    log_likelihood: ArrayLike,
    lengths: ArrayLike | None = None,
    *,
    prune: ArrayLike = 0.0,
    schedule: str = "sequential",
    threads: int | None = None,
) -> Decoding:
    """:func:`max_sum` over N sequences padded to a common T (compiled and vmapped).

    Args:
        log_initial, log_transition, prune, schedule: shared by all sequences, as in
            :func:`max_sum`.
        log_likelihood: ``(N, T, S)``; entries past a sequence's length are ignored.
        lengths: ``(N,)`` integer valid lengths in [1, T] (default all T).
        threads: host threads to decode on (default: every core this process may use). With
            ``threads > 1`` and concrete inputs the batch is split into
            ``min(N, 2 * threads)`` equal shards decoded concurrently by the same compiled
            function (``jaxpose._threads.map_shards``); each sequence is decoded exactly as in
            one call, so the result is the same. ``threads=1``, or inputs traced inside a
            user's ``jax.jit`` / ``jax.vmap``, gives one compiled call. Two shards per thread
            keep every thread busy with small kernels that XLA does not split again across its
            own threads (timings: ``benchmarks/core/viterbi.py``).

    Returns:
        A :class:`Decoding` whose fields carry a leading axis N.

    Raises:
        ValueError: as :func:`max_sum`, or ``threads`` not a positive integer.
    """
    log_initial, transitions, log_likelihood, log_g, dims = _check_inputs(
        log_initial, log_transition, log_likelihood, prune, schedule, batched=True
    )
    lengths = check_lengths("lengths", lengths, ("N",), dims)
    threads = available_cores() if threads is None else check_int("threads", threads, minimum=1)
    inputs = (log_initial, *jax.tree.leaves(transitions), log_likelihood, lengths, log_g)
    concrete = all(is_concrete(x) for x in inputs)  # traced inside a user's jit / vmap: one call
    shards = min(dims["N"], _SHARDS_PER_THREAD * threads) if concrete and threads > 1 else 1

    def decode(likelihood_shard, length_shard):
        return _decode_batch(
            log_initial, transitions, likelihood_shard, log_g, length_shard, schedule=schedule
        )

    return map_shards(decode, (log_likelihood, lengths), shards)
