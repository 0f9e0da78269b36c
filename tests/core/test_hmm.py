"""Viterbi max-sum with beam pruning (paper 003 sec. 4.2) against independent references.

References: brute-force enumeration of all S^T paths, dynamax ``hmm_posterior_mode``, hmmlearn's
compiled ``_hmmc.viterbi`` and a float64 numpy Viterbi with eq.-6 beam pruning written here.
float32 decoding is compared to float64 scores with rtol 1e-5 (sums of T terms of order 1).
"""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from dynamax.hidden_markov_model import hmm_posterior_mode
from hmmlearn import _hmmc

from jaxpose.core import hmm
from jaxpose.core.hmm import Decoding, max_sum, max_sum_batch
from jaxpose.core.hmm_transitions import SparseTransitions, estimate_transitions

RTOL, ATOL = 1e-5, 1e-4
SCHEDULES = ("sequential", "associative")


# ----------------------------------------------------------------------------- problem catalogue


def random_hmm(seed, num_states, num_steps, *, impossible=0.0, scale=3.0):
    """Random float64 HMM in log space; a fraction ``impossible`` of moves/starts is -inf."""
    rng = np.random.default_rng(seed)
    log_a = np.log(rng.dirichlet(np.ones(num_states), size=num_states))
    log_pi = np.log(rng.dirichlet(np.ones(num_states)))
    if impossible:
        log_a[rng.random(log_a.shape) < impossible] = -np.inf
        np.fill_diagonal(log_a, np.log(0.5))  # every state keeps a way forward
        log_pi[rng.random(num_states) < impossible] = -np.inf
        log_pi[0] = np.log(0.5)
    log_lik = scale * rng.normal(size=(num_steps, num_states))
    return log_pi, log_a, log_lik


def banded_hmm(seed, num_states, num_steps, width=3):
    """Left-to-right HMM: state i moves to i .. i+width-1 only (like an assembly sequence)."""
    rng = np.random.default_rng(seed)
    log_a = np.full((num_states, num_states), -np.inf)
    for i in range(num_states):
        dest = np.arange(i, min(i + width, num_states))
        log_a[i, dest] = np.log(rng.dirichlet(np.ones(len(dest))))
    log_pi = np.full(num_states, -np.inf)
    log_pi[0] = 0.0
    return log_pi, log_a, 2.0 * rng.normal(size=(num_steps, num_states))


def path_score(log_pi, log_a, log_lik, path):
    path = np.asarray(path)
    steps = np.arange(1, len(path))
    return (
        log_pi[path[0]]
        + log_lik[0, path[0]]
        + np.sum(log_a[path[:-1], path[1:]] + log_lik[steps, path[1:]])
    )


def brute_force(log_pi, log_a, log_lik):
    """Best path over all S^T sequences (float64)."""
    num_steps, num_states = log_lik.shape
    paths = np.array(list(itertools.product(range(num_states), repeat=num_steps)))
    with np.errstate(invalid="ignore"):
        scores = np.array([path_score(log_pi, log_a, log_lik, p) for p in paths])
    best = int(np.argmax(scores))
    return paths[best], scores[best]


def numpy_beam_viterbi(log_pi, log_a, log_lik, prune=0.0):
    """float64 Viterbi written from eq. 5-6: returns path, score and hypothesis sets."""
    num_steps, num_states = log_lik.shape
    log_g = np.log(prune) if prune > 0 else -np.inf
    possible = np.isfinite(log_a)
    visited = np.zeros((num_steps, num_states), bool)
    visited[0] = np.isfinite(log_pi)
    delta = log_pi + log_lik[0]
    pointers = []
    for t in range(num_steps):
        if t > 0:
            scores = delta[:, None] + log_a
            pointers.append(np.argmax(scores, axis=0))
            delta = np.max(scores, axis=0) + log_lik[t]
        survive = np.isfinite(delta) & (delta >= log_g + delta.max())
        delta = np.where(survive, delta, -np.inf)
        if t + 1 < num_steps:
            visited[t + 1] = (survive[:, None] & possible).any(axis=0)
    path = [int(np.argmax(delta))]
    for back in reversed(pointers):
        path.append(int(back[path[-1]]))
    return np.array(path[::-1]), delta.max(), visited


def as32(*arrays):
    return tuple(jnp.asarray(a, dtype=jnp.float32) for a in arrays)


# ----------------------------------------------------------------------------- exactness


@pytest.mark.parametrize("schedule", SCHEDULES)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equals_brute_force_on_tiny_hmms(seed, schedule):
    """S = 4, T = 6 (4096 paths) with -inf moves and starts; prefixes through length masks."""
    log_pi, log_a, log_lik = random_hmm(seed, 4, 6, impossible=0.4)
    # fixed B = S keeps one compiled shape for every seed
    forms = (log_a, SparseTransitions.from_dense(log_a, max_in_degree=4))
    for length in (6, 4, 1):
        path, score = brute_force(log_pi, log_a, log_lik[:length])
        for transitions in forms:
            out = max_sum(
                *as32(log_pi),
                transitions,
                jnp.asarray(log_lik, jnp.float32),
                length=length,
                schedule=schedule,
            )
            np.testing.assert_array_equal(out.path[:length], path)
            np.testing.assert_array_equal(out.path[length:], hmm.PADDING)
            np.testing.assert_allclose(out.log_score, score, rtol=RTOL, atol=ATOL)
            assert not np.asarray(out.visited[length:]).any()


@pytest.mark.parametrize("seed,num_states,num_steps", [(11, 60, 40), (12, 400, 12)])
def test_matches_dynamax_hmmlearn_and_numpy(seed, num_states, num_steps):
    log_pi, log_a, log_lik = random_hmm(seed, num_states, num_steps)
    out = max_sum(*as32(log_pi, log_a, log_lik))
    ref_path, ref_score, _ = numpy_beam_viterbi(log_pi, log_a, log_lik)
    dyn_path = hmm_posterior_mode(
        jnp.exp(jnp.asarray(log_pi, jnp.float32)),
        jnp.exp(jnp.asarray(log_a, jnp.float32)),
        jnp.asarray(log_lik, jnp.float32),
    )
    hl_score, hl_path = _hmmc.viterbi(np.exp(log_pi), np.exp(log_a), log_lik)
    np.testing.assert_array_equal(out.path, ref_path)
    np.testing.assert_array_equal(out.path, dyn_path)
    np.testing.assert_array_equal(out.path, hl_path)
    np.testing.assert_allclose(out.log_score, ref_score, rtol=RTOL)
    np.testing.assert_allclose(out.log_score, hl_score, rtol=RTOL)


def test_sparse_equals_dense_and_round_trips():
    log_pi, log_a, log_lik = banded_hmm(20, 50, 60, width=3)
    sparse = SparseTransitions.from_dense(log_a)
    assert sparse.predecessors.shape == (50, 3)
    assert np.all(np.diff(np.asarray(sparse.predecessors), axis=1) > 0)  # sorted sources
    np.testing.assert_array_equal(sparse.to_dense(), log_a.astype(np.float32))
    wide = SparseTransitions.from_dense(log_a, max_in_degree=5)
    assert wide.predecessors.shape == (50, 5)
    assert np.all(np.isneginf(np.asarray(wide.log_prob[:, 3:])))
    np.testing.assert_array_equal(wide.to_dense(), sparse.to_dense())
    dense = max_sum(*as32(log_pi, log_a, log_lik))
    ref_path, ref_score, ref_visited = numpy_beam_viterbi(log_pi, log_a, log_lik)
    out = max_sum(*as32(log_pi), sparse, jnp.asarray(log_lik, jnp.float32))
    np.testing.assert_array_equal(out.path, dense.path)
    np.testing.assert_array_equal(out.visited, dense.visited)
    np.testing.assert_allclose(out.log_score, dense.log_score, rtol=1e-6)
    np.testing.assert_array_equal(dense.path, ref_path)
    np.testing.assert_array_equal(dense.visited, ref_visited)
    np.testing.assert_allclose(dense.log_score, ref_score, rtol=RTOL)


def test_associative_equals_sequential():
    log_pi, log_a, log_lik = random_hmm(30, 20, 37, impossible=0.5)
    for length in (37, 23):
        seq = max_sum(*as32(log_pi, log_a, log_lik), length=length)
        par = max_sum(*as32(log_pi, log_a, log_lik), length=length, schedule="associative")
        np.testing.assert_array_equal(par.path, seq.path)
        np.testing.assert_array_equal(par.visited, seq.visited)
        np.testing.assert_allclose(par.log_score, seq.log_score, rtol=RTOL)
        np.testing.assert_allclose(par.visited_fraction, seq.visited_fraction)


@pytest.mark.parametrize("schedule", SCHEDULES)
def test_batch_with_lengths_equals_single_calls(schedule):
    log_pi, log_a, _ = random_hmm(40, 20, 1, impossible=0.3)
    log_lik = 3.0 * np.random.default_rng(41).normal(size=(5, 37, 20))
    lengths = np.array([37, 1, 12, 30, 2])
    batch = max_sum_batch(*as32(log_pi, log_a, log_lik), lengths, schedule=schedule)
    assert batch.path.shape == (5, 37) and batch.visited.shape == (5, 37, 20)
    for n, length in enumerate(lengths):
        one = max_sum(*as32(log_pi, log_a, log_lik[n]), length=int(length), schedule=schedule)
        np.testing.assert_array_equal(batch.path[n], one.path)
        np.testing.assert_array_equal(batch.visited[n], one.visited)
        np.testing.assert_allclose(batch.log_score[n], one.log_score, rtol=1e-6)
        np.testing.assert_allclose(batch.visited_fraction[n], one.visited_fraction, rtol=1e-6)
        ref_path, ref_score, _ = numpy_beam_viterbi(log_pi, log_a, log_lik[n, :length])
        np.testing.assert_array_equal(batch.path[n, :length], ref_path)


@pytest.mark.parametrize("threads", [2, 3, 5])
def test_threaded_shards_equal_one_call(threads):
    """Host-thread shards (padded when N is not a multiple of the shard size) change nothing."""
    log_pi, log_a, _ = random_hmm(46, 23, 1, impossible=0.4, scale=1.5)
    rng = np.random.default_rng(47)
    log_lik = 1.5 * rng.normal(size=(7, 19, 23))
    lengths = rng.integers(1, 20, size=7)
    for transitions, prune, schedule in [
        (log_a, 0.0, "sequential"),
        (log_a, 0.05, "sequential"),
        (SparseTransitions.from_dense(log_a), 0.05, "sequential"),
        (log_a, 0.0, "associative"),
    ]:
        args = (*as32(log_pi), transitions, jnp.asarray(log_lik, jnp.float32), lengths)
        one = max_sum_batch(*args, prune=prune, schedule=schedule, threads=1)
        sharded = max_sum_batch(*args, prune=prune, schedule=schedule, threads=threads)
        for field in Decoding._fields:
            assert getattr(sharded, field).shape == getattr(one, field).shape
            np.testing.assert_array_equal(getattr(sharded, field), getattr(one, field))

    @jax.jit
    def traced(log_likelihood):  # tracers: one call, same result
        return max_sum_batch(*as32(log_pi, log_a), log_likelihood, lengths, threads=threads).path

    np.testing.assert_array_equal(
        traced(jnp.asarray(log_lik, jnp.float32)),
        max_sum_batch(*as32(log_pi, log_a, log_lik), lengths).path,
    )


def test_batch_with_pruning_matches_numpy_beam_reference_dense_and_sparse():
    """Hypothesis sets of a pruned batch (computed after the loop) equal the eq.-6 reference."""
    log_pi, log_a, _ = random_hmm(42, 29, 1, impossible=0.8, scale=1.5)
    log_lik = 1.5 * np.random.default_rng(43).normal(size=(3, 25, 29))
    lengths = np.array([25, 7, 18])
    forms = (log_a, SparseTransitions.from_dense(log_a))
    for prune in (0.0, 0.05):
        for transitions in forms:
            batch = max_sum_batch(
                *as32(log_pi), transitions, jnp.asarray(log_lik, jnp.float32), lengths, prune=prune
            )
            for n, length in enumerate(lengths):
                ref_path, ref_score, ref_visited = numpy_beam_viterbi(
                    log_pi, log_a, log_lik[n, :length], prune
                )
                np.testing.assert_array_equal(batch.path[n, :length], ref_path)
                np.testing.assert_array_equal(batch.visited[n, :length], ref_visited)
                assert not np.asarray(batch.visited[n, length:]).any()
                np.testing.assert_allclose(batch.log_score[n], ref_score, rtol=RTOL)


@pytest.mark.parametrize("num_states", [29, 46])
def test_batch_minor_decoding_equals_single_calls_and_numpy_beam_reference(num_states):
    """A dense batch of N >= 32 takes the batch-minor forward; every field equals max_sum's."""
    num_seq = 32
    assert num_seq >= hmm._COLUMNS_MIN_BATCH
    log_pi, log_a, _ = random_hmm(44 + num_states, num_states, 1, impossible=0.5, scale=1.5)
    rng = np.random.default_rng(45)
    log_lik = 1.5 * rng.normal(size=(num_seq, 21, num_states))
    log_lik[rng.random(log_lik.shape) < 0.05] = -np.inf  # impossible observations too
    lengths = rng.integers(1, 22, size=num_seq)
    lengths[:2] = (21, 1)
    for prune in (0.0, 0.05):
        # one thread: the whole batch in one call (shards would be smaller than N = 32)
        batch = max_sum_batch(*as32(log_pi, log_a, log_lik), lengths, prune=prune, threads=1)
        for n, length in enumerate(lengths):
            one = max_sum(*as32(log_pi, log_a, log_lik[n]), length=int(length), prune=prune)
            for field in ("path", "log_score", "visited", "visited_fraction"):
                np.testing.assert_array_equal(getattr(batch, field)[n], getattr(one, field))
            ref_path, ref_score, ref_visited = numpy_beam_viterbi(
                log_pi, log_a, log_lik[n, :length], prune
            )
            np.testing.assert_array_equal(batch.visited[n, :length], ref_visited)
            if np.isfinite(ref_score):
                np.testing.assert_array_equal(batch.path[n, :length], ref_path)
                np.testing.assert_allclose(batch.log_score[n], ref_score, rtol=RTOL)
            else:
                assert batch.log_score[n] == -np.inf
    # T = 1: no loop steps
    single_step = max_sum_batch(*as32(log_pi, log_a, log_lik[:, :1]), threads=1)
    for n in range(num_seq):
        ref_path, ref_score, _ = numpy_beam_viterbi(log_pi, log_a, log_lik[n, :1])
        np.testing.assert_allclose(single_step.log_score[n], ref_score, rtol=RTOL)
        if np.isfinite(ref_score):
            np.testing.assert_array_equal(single_step.path[n], ref_path)


def test_impossible_everything_gives_minus_inf_not_nan():
    log_pi = np.array([0.0, -np.inf, -np.inf, -np.inf])
    log_a = np.full((4, 4), -np.inf)
    log_a[0, 1] = 0.0  # 0 -> 1 -> nowhere
    log_lik = np.zeros((6, 4))
    for schedule in SCHEDULES:
        out = max_sum(*as32(log_pi, log_a, log_lik), schedule=schedule)
        assert np.isneginf(out.log_score)
        assert not np.isnan(np.asarray(out.visited_fraction))
        expected = np.zeros((6, 4), bool)
        expected[0, 0] = expected[1, 1] = True
        np.testing.assert_array_equal(out.visited, expected)


# ----------------------------------------------------------------------------- beam pruning (eq. 6)


def test_pruning_matches_numpy_beam_reference_and_never_beats_exact():
    log_pi, log_a, log_lik = random_hmm(50, 30, 40, impossible=0.85, scale=1.5)
    exact = max_sum(*as32(log_pi, log_a, log_lik))
    fractions = []
    for prune in (0.0, 1e-4, 1e-2, 0.1, 0.5, 0.9):
        out = max_sum(*as32(log_pi, log_a, log_lik), prune=prune)
        ref_path, ref_score, ref_visited = numpy_beam_viterbi(log_pi, log_a, log_lik, prune)
        np.testing.assert_array_equal(out.path, ref_path)
        np.testing.assert_array_equal(out.visited, ref_visited)
        np.testing.assert_allclose(out.log_score, ref_score, rtol=RTOL)
        # the score is the true joint log-probability of the returned path, and <= exact
        np.testing.assert_allclose(
            out.log_score, path_score(log_pi, log_a, log_lik, out.path), rtol=RTOL
        )
        assert out.log_score <= exact.log_score + 1e-5
        np.testing.assert_allclose(out.visited_fraction, ref_visited.mean(), rtol=1e-6)
        fractions.append(float(out.visited_fraction))
    assert all(a >= b for a, b in zip(fractions, fractions[1:], strict=False))
    assert fractions[-1] < 0.5 * fractions[0]


def test_pruning_keeps_exact_path_when_margin_is_large():
    rng = np.random.default_rng(60)
    log_pi, log_a, _ = random_hmm(60, 20, 1)
    truth = rng.integers(0, 20, size=37)
    log_lik = rng.normal(size=(37, 20)) - 40.0
    log_lik[np.arange(37), truth] = 0.0  # the observations clearly favour `truth`
    exact = max_sum(*as32(log_pi, log_a, log_lik))
    np.testing.assert_array_equal(exact.path, truth)
    assert float(exact.visited_fraction) == 1.0  # dense positive A and pi, G = 0
    pruned = max_sum(*as32(log_pi, log_a, log_lik), prune=1e-3)
    np.testing.assert_array_equal(pruned.path, truth)
    np.testing.assert_allclose(pruned.log_score, exact.log_score, rtol=1e-6)


def test_pruning_shrinks_hypothesis_sets_of_a_sparse_chain():
    log_pi, log_a, _ = banded_hmm(61, 50, 60, width=3)
    truth = np.cumsum(np.random.default_rng(62).integers(0, 2, size=60))
    truth -= truth[0]
    log_lik = np.random.default_rng(63).normal(size=(60, 50)) - 40.0
    log_lik[np.arange(60), truth] = 0.0
    exact = max_sum(*as32(log_pi, log_a, log_lik))
    pruned = max_sum(*as32(log_pi, log_a, log_lik), prune=1e-3)
    np.testing.assert_array_equal(exact.path, truth)
    np.testing.assert_array_equal(pruned.path, truth)
    # one survivor per step -> at most 3 hypotheses (its successors) out of 50
    assert np.asarray(pruned.visited.sum(axis=1)).max() <= 3
    assert float(pruned.visited_fraction) <= 3 / 50
    assert float(exact.visited_fraction) > 0.5


def test_works_inside_user_jit_with_traced_prune():
    log_pi, log_a, log_lik = as32(*random_hmm(70, 4, 6))

    @jax.jit
    def score(prune):
        return max_sum(log_pi, log_a, log_lik, prune=prune).log_score

    for prune in (0.0, 0.3):
        np.testing.assert_allclose(
            score(prune), max_sum(log_pi, log_a, log_lik, prune=prune).log_score, rtol=1e-6
        )


def test_repeated_calls_with_new_data_do_not_retrace(trace_counter):
    traces = trace_counter(hmm, "_sequential", "_associative")
    for seed in range(3):  # shapes used by no other test, so the first call must trace
        log_pi, log_a, log_lik = as32(*random_hmm(80 + seed, 7, 13))
        max_sum(log_pi, log_a, log_lik, prune=0.1 * seed)
        max_sum(log_pi, log_a, log_lik, schedule="associative")
        max_sum(log_pi, log_a, log_lik, length=5 + seed)
        max_sum_batch(log_pi, log_a, jnp.stack([log_lik] * 3), np.array([13, 4, seed + 1]))
    assert sorted(traces) == ["_associative", "_sequential", "_sequential"]


# ----------------------------------------------------------------------------- estimation


def test_estimate_transitions_against_hand_counts():
    sequences = [np.array([0, 1, 1, 2]), np.array([0, 2]), np.array([1])]
    raw = np.zeros((4, 4))
    for a, b in [(0, 1), (1, 1), (1, 2), (0, 2)]:
        raw[a, b] += 1
    initial = np.array([2.0, 1.0, 0.0, 0.0])

    est = estimate_transitions(sequences, 4)
    np.testing.assert_array_equal(est.transition_counts, raw)
    np.testing.assert_array_equal(est.initial_counts, initial)
    np.testing.assert_allclose(np.exp(est.log_initial), initial / 3, rtol=1e-6)
    np.testing.assert_allclose(
        np.exp(est.log_transition[:2]), [[0, 0.5, 0.5, 0], [0, 0.5, 0.5, 0]], rtol=1e-6
    )
    # states 2 and 3 are never left: absorbing rows
    absorbing = np.where(np.eye(4)[2:] > 0, 0.0, -np.inf)
    np.testing.assert_array_equal(est.log_transition[2:], absorbing)

    add_one = estimate_transitions(sequences, 4, smoothing="add_one")
    np.testing.assert_array_equal(add_one.transition_counts, raw + 1)
    np.testing.assert_allclose(
        np.exp(add_one.log_transition), (raw + 1) / (raw + 1).sum(1)[:, None], rtol=1e-6
    )
    np.testing.assert_allclose(np.exp(add_one.log_initial), (initial + 1) / 7, rtol=1e-6)

    paper = estimate_transitions(sequences, 4, smoothing="empty_state", empty_state=3)
    expected = raw.copy()
    expected[:, 3] += 1
    expected[3, :] += 1
    np.testing.assert_array_equal(paper.transition_counts, expected)
    np.testing.assert_allclose(
        np.exp(paper.log_transition), expected / expected.sum(1)[:, None], rtol=1e-6
    )
    np.testing.assert_array_equal(paper.initial_counts, initial)


def test_estimate_padded_array_equals_list_and_recovers_a_chain():
    log_pi, log_a, _ = random_hmm(90, 5, 1)
    rng = np.random.default_rng(91)
    lengths = rng.integers(1, 400, size=30)
    padded = np.full((30, 400), 99)  # garbage past each length must be ignored
    for n, length in enumerate(lengths):
        state = rng.choice(5, p=np.exp(log_pi))
        for t in range(length):
            padded[n, t] = state
            state = rng.choice(5, p=np.exp(log_a[state]))
    from_padded = estimate_transitions(padded, 5, lengths=lengths)
    from_list = estimate_transitions([padded[n, :k] for n, k in enumerate(lengths)], 5)
    for a, b in zip(from_padded, from_list, strict=True):
        np.testing.assert_array_equal(a, b)
    assert float(from_padded.transition_counts.sum()) == float(np.sum(lengths - 1))
    np.testing.assert_allclose(np.exp(from_padded.log_transition), np.exp(log_a), atol=0.08)


# ----------------------------------------------------------------------------- bad input


def test_bad_inputs_raise_named_value_errors():
    log_pi, log_a, log_lik = as32(*random_hmm(100, 3, 5))
    nan_lik = log_lik.at[2, 1].set(jnp.nan)
    cases = [
        (dict(log_initial=jnp.zeros(4)), "log_transition: expected shape"),
        (dict(log_transition=jnp.zeros((3, 4))), "log_transition: expected shape"),
        (dict(log_likelihood=jnp.zeros((5, 4))), "log_likelihood: expected shape"),
        (dict(log_likelihood=jnp.zeros(5)), "log_likelihood: expected shape"),
        (dict(log_likelihood=nan_lik), "log_likelihood: contains NaN"),
        (dict(log_initial=log_pi.at[0].set(jnp.inf)), "log_initial: contains NaN or \\+inf"),
        (dict(log_transition=log_a.at[0, 0].set(jnp.nan)), "log_transition: contains NaN"),
        (dict(prune=1.0), "prune: expected G in \\[0, 1\\)"),
        (dict(prune=-0.1), "prune: expected a number in \\[0, 1\\]"),
        (dict(schedule="parallel"), "schedule: expected one of"),
        (dict(schedule="associative", prune=0.2), "prune: beam pruning is sequential"),
        (dict(length=0), "length: expected values in \\[1, T=5\\]"),
        (dict(length=6), "length: expected values in \\[1, T=5\\]"),
        (dict(length=2.0), "length: expected an integer array"),
    ]
    base = dict(log_initial=log_pi, log_transition=log_a, log_likelihood=log_lik)
    for change, message in cases:
        args = {**base, **change}
        with pytest.raises(ValueError, match=message):
            max_sum(
                args.pop("log_initial"),
                args.pop("log_transition"),
                args.pop("log_likelihood"),
                **args,
            )
    bad_sparse = SparseTransitions(jnp.array([[0], [1], [3]], jnp.int32), jnp.zeros((3, 1)))
    with pytest.raises(ValueError, match="log_transition.predecessors: expected indices"):
        max_sum(log_pi, bad_sparse, log_lik)
    with pytest.raises(ValueError, match="lengths: expected values"):
        max_sum_batch(log_pi, log_a, jnp.stack([log_lik] * 2), np.array([5, 0]))
    with pytest.raises(ValueError, match="lengths: expected shape"):
        max_sum_batch(log_pi, log_a, jnp.stack([log_lik] * 2), np.array([5, 1, 2]))
    for threads in (0, 1.5, "2", True):
        with pytest.raises(ValueError, match="threads: expected"):
            max_sum_batch(log_pi, log_a, jnp.stack([log_lik] * 2), threads=threads)
    with pytest.raises(ValueError, match="max_in_degree: expected >= 3"):
        SparseTransitions.from_dense(log_a, max_in_degree=2)


def test_bad_estimation_inputs_raise_named_value_errors():
    with pytest.raises(ValueError, match="sequences: expected state labels in \\[0, 3\\)"):
        estimate_transitions([np.array([0, 3])], 3)
    with pytest.raises(ValueError, match="sequences: expected state labels"):
        estimate_transitions(np.array([[0, -1, 0]]), 3, lengths=np.array([3]))
    with pytest.raises(ValueError, match="sequences\\[0\\]: expected an integer array"):
        estimate_transitions([np.array([0.5, 1.0])], 3)
    with pytest.raises(ValueError, match="sequences: expected at least one"):
        estimate_transitions([], 3)
    with pytest.raises(ValueError, match="lengths: expected values"):
        estimate_transitions(np.zeros((2, 4), int), 3, lengths=np.array([4, 5]))
    with pytest.raises(ValueError, match="smoothing: expected one of"):
        estimate_transitions([np.array([0, 1])], 3, smoothing="laplace")
    with pytest.raises(ValueError, match="empty_state: expected an index in \\[0, 3\\)"):
        estimate_transitions([np.array([0, 1])], 3, smoothing="empty_state", empty_state=3)


def test_long_sequences_with_large_scores_stay_exact():
    """|log p| ~ 3e5, where float32 resolves ~0.03: relative scores keep the argmaxes exact.

    (A plain float32 Viterbi, and dynamax, get 8-9 of these 3000 steps wrong.)
    """
    log_pi, log_a, _ = random_hmm(110, 8, 1)
    # Gaussian log-likelihoods with a per-frame normaliser, which leaves the MAP path unchanged
    log_lik = -0.5 * (6.0 * np.random.default_rng(111).normal(size=(3000, 8))) ** 2 - 100.0
    _, hl_path = _hmmc.viterbi(np.exp(log_pi), np.exp(log_a), log_lik)
    ref_path, ref_score, _ = numpy_beam_viterbi(log_pi, log_a, log_lik)
    np.testing.assert_array_equal(ref_path, hl_path)
    for schedule in SCHEDULES:
        out = max_sum(*as32(log_pi, log_a, log_lik), schedule=schedule)
        np.testing.assert_array_equal(out.path, ref_path)
        np.testing.assert_allclose(out.log_score, ref_score, rtol=RTOL)


def test_pruning_below_float32_range_still_prunes():
    # Image log-likelihoods differ by hundreds of nats, so useful G are below float32's range
    # (G = 1e-60: log G = -138 nats); G is taken to log space in float64 before the cast.
    log_pi, log_a, log_lik = random_hmm(64, 30, 40, impossible=0.85, scale=100.0)
    out = max_sum(*as32(log_pi, log_a, log_lik), prune=1e-60)
    ref_path, ref_score, ref_visited = numpy_beam_viterbi(log_pi, log_a, log_lik, 1e-60)
    np.testing.assert_array_equal(out.visited, ref_visited)
    np.testing.assert_array_equal(out.path, ref_path)
    exact = max_sum(*as32(log_pi, log_a, log_lik))
    assert float(out.visited_fraction) < float(exact.visited_fraction)
