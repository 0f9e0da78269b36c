"""Part ``viterbi`` of suite ``core``: max-sum decoding vs dynamax, hmmlearn and numpy (issue 3).

For S in {46, 311}, T = 1000 and batch in {1, 32} on a random HMM with dense Dirichlet transition
rows, times (best wall time, seconds, after a warm-up call where the peer compiles; full mode:
the best of at least 5 calls and of at least ``MIN_TOTAL_S`` of calls, for every side alike):

* ``jaxpose_s``: ``jaxpose.core.hmm.max_sum`` (batch 1) / ``max_sum_batch`` (batch 32),
  sequential schedule, G = 0, including boundary validation; ``max_sum_batch`` runs with its
  default ``threads`` (every core of the process, ``jaxpose_threads``), i.e. the batch split
  into shards decoded side by side on host threads;
* ``jaxpose_one_call_s`` (batch 32): ``max_sum_batch(threads=1)``, the whole batch in one
  compiled call on the calling thread;
* ``jaxpose_associative_s``: the parallel-in-time schedule (O(T S^3) work; ``None`` with a
  ``note`` where it does not fit this machine);
* ``jaxpose_compile_s``: the first sequential call, compilation included;
* ``dynamax_s``: jitted ``hmm_posterior_mode`` (``jax.vmap`` of it for batch 32);
* ``hmmlearn_s``: hmmlearn's compiled ``_hmmc.viterbi(startprob, transmat, framelogprob)``
  (what ``BaseHMM._decode_viterbi`` calls), looped over the batch;
* ``numpy_s``: a float64 numpy loop over t, vectorised over states, looped over the batch.

Peers get their own input format precomputed outside the timing (probabilities for dynamax and
hmmlearn, float64 for numpy). ``paths_equal`` says whether every peer (and the associative
schedule where run, and the one-call decode at batch 32) returns exactly jaxpose's paths
(``paths_equal_by_peer`` per peer);
``score_deficit_by_peer`` is the worst float64 log p(I, s) of a peer's path minus jaxpose's
(> 0: the peer found a better path; float32 rounding shows as ~1e-3). Ratios are peer time /
jaxpose time.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from dynamax.hidden_markov_model import hmm_posterior_mode
from hmmlearn import _hmmc
from tqdm import tqdm

from benchmarks._timing import best_time, ratio
from jaxpose._threads import available_cores
from jaxpose.core.hmm import max_sum, max_sum_batch

NUM_STEPS = 1000
CONFIGS = [(46, 1), (46, 32), (311, 1), (311, 32)]
# the associative schedule stores N (T, S, S) step matrices and does ~2 N T S^3 max-plus ops
ASSOCIATIVE_MAX_OPS = 1e11
#: every side of every full-mode config is timed for at least this long (``best_time``)
MIN_TOTAL_S = 1.0

_dynamax_batch = jax.jit(jax.vmap(hmm_posterior_mode, in_axes=(None, None, 0)))


def numpy_viterbi(log_pi: np.ndarray, log_a: np.ndarray, log_lik: np.ndarray) -> np.ndarray:
    """Textbook Viterbi in numpy: a Python loop over t, vectorised over the states."""
    num_steps, num_states = log_lik.shape
    pointers = np.empty((num_steps, num_states), dtype=np.int64)
    delta = log_pi + log_lik[0]
    for t in range(1, num_steps):
        scores = delta[:, None] + log_a
        pointers[t] = np.argmax(scores, axis=0)
        delta = scores[pointers[t], np.arange(num_states)] + log_lik[t]
    path = np.empty(num_steps, dtype=np.int64)
    path[-1] = np.argmax(delta)
    for t in range(num_steps - 1, 0, -1):
        path[t - 1] = pointers[t, path[t]]
    return path


def _problem(num_states: int, batch: int, seed: int):
    rng = np.random.default_rng(seed)
    pi = rng.dirichlet(np.ones(num_states))
    transmat = rng.dirichlet(np.ones(num_states), size=num_states)
    # Gaussian-like observation log-likelihoods with a few well-separated states per frame
    log_lik = -0.5 * (3.0 * rng.normal(size=(batch, NUM_STEPS, num_states))) ** 2
    return pi, transmat, log_lik


def _time_first(fn) -> float:
    start = time.perf_counter()
    jax.block_until_ready(fn())
    return time.perf_counter() - start


def _timed(fn, repeats: int, warmup: bool = True) -> tuple[float, np.ndarray]:
    """``best_time`` of ``fn`` and the paths its last call returned."""
    out = []

    def call():
        out[:] = [fn()]
        return out[0]

    seconds = best_time(call, repeats, warmup, min_total_s=MIN_TOTAL_S if repeats > 1 else 0.0)
    return seconds, np.asarray(out[0])


def _path_scores(log_pi, log_a, log_lik, paths) -> np.ndarray:
    """float64 log p(I_1:T, s_1:T) of each (N, T) path."""
    steps = np.arange(1, paths.shape[1])
    rows = np.arange(paths.shape[0])[:, None]
    return (
        log_pi[paths[:, 0]]
        + log_lik[rows[:, 0], 0, paths[:, 0]]
        + np.sum(log_a[paths[:, :-1], paths[:, 1:]] + log_lik[rows, steps, paths[:, 1:]], 1)
    )


def _config(num_states: int, batch: int, repeats: int, max_associative_ops: float) -> dict:
    pi, transmat, log_lik = _problem(num_states, batch, seed=num_states + batch)
    log_pi, log_a = np.log(pi), np.log(transmat)
    log_pi32, log_a32, log_lik32 = (jnp.asarray(x, jnp.float32) for x in (log_pi, log_a, log_lik))
    pi32, transmat32 = jnp.asarray(pi, jnp.float32), jnp.asarray(transmat, jnp.float32)
    record: dict = {"S": num_states, "T": NUM_STEPS, "batch": batch, "repeats": repeats}

    def ours(schedule):
        if batch == 1:
            return lambda: max_sum(log_pi32, log_a32, log_lik32[0], schedule=schedule).path[None]
        return lambda: max_sum_batch(log_pi32, log_a32, log_lik32, schedule=schedule).path

    record["jaxpose_compile_s"] = _time_first(ours("sequential"))
    record["jaxpose_s"], paths = _timed(ours("sequential"), repeats)
    peers = {}
    if batch > 1:
        record["jaxpose_threads"] = available_cores()
        record["jaxpose_one_call_s"], peers["one_call"] = _timed(
            lambda: max_sum_batch(log_pi32, log_a32, log_lik32, threads=1).path, repeats
        )

    work = 2.0 * batch * NUM_STEPS * num_states**3
    if work <= max_associative_ops:
        record["jaxpose_associative_s"], peers["associative"] = _timed(ours("associative"), repeats)
    else:
        record["jaxpose_associative_s"] = None
        record["note"] = (
            f"associative schedule not run here: ~{work:.1e} max-plus ops and "
            f"{batch * NUM_STEPS * num_states**2 * 4 / 1e9:.1f} GB per copy of "
            f"the step matrices (limit {max_associative_ops:.0e} ops)"
        )

    if batch == 1:
        dyn = lambda: hmm_posterior_mode(pi32, transmat32, log_lik32[0])[None]  # noqa: E731
    else:
        dyn = lambda: _dynamax_batch(pi32, transmat32, log_lik32)  # noqa: E731
    record["dynamax_s"], peers["dynamax"] = _timed(dyn, repeats)
    record["hmmlearn_s"], peers["hmmlearn"] = _timed(
        lambda: np.stack([_hmmc.viterbi(pi, transmat, x)[1] for x in log_lik]), repeats, False
    )
    record["numpy_s"], peers["numpy"] = _timed(
        lambda: np.stack([numpy_viterbi(log_pi, log_a, x) for x in log_lik]), repeats, False
    )

    record["paths_equal"] = all(np.array_equal(paths, p) for p in peers.values())
    record["paths_equal_by_peer"] = {k: bool(np.array_equal(paths, p)) for k, p in peers.items()}
    # float64 log-score of the peer's path minus jaxpose's, worst sequence (> 0: peer's is better)
    ours64 = _path_scores(log_pi, log_a, log_lik, paths)
    record["score_deficit_by_peer"] = {
        k: float(np.max(_path_scores(log_pi, log_a, log_lik, p) - ours64)) for k, p in peers.items()
    }
    for peer in ("dynamax", "hmmlearn", "numpy"):
        record[f"speedup_vs_{peer}"] = ratio(record[f"{peer}_s"], record["jaxpose_s"])
    return record


def run(quick: bool = False) -> list[dict]:
    """One record per (S, batch); quick mode times each once (same sizes), full mode 5 times.

    Quick mode also skips the associative schedule above 1e10 max-plus ops (S = 311) to stay
    within ~2 minutes; the records say so in ``note``.
    """
    repeats, max_ops = (1, 1e10) if quick else (5, ASSOCIATIVE_MAX_OPS)
    return [
        _config(num_states, batch, repeats, max_ops)
        for num_states, batch in tqdm(CONFIGS, desc="viterbi", unit="config")
    ]


if __name__ == "__main__":
    import json
    import sys

    print(json.dumps(run(quick="--full" not in sys.argv), indent=2))
