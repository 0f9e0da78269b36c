"""Part ``mcmc`` of suite ``core``: random-walk Metropolis, jaxpose vs blackjax rmh (issue 3).

1,000 chains x 2,000 steps on a 30-D correlated Gaussian (random SPD covariance, fixed seed) with
the same Gaussian random-walk scale for both samplers. Each side is one jitted function: vmap over
chains of a ``lax.scan`` over steps, returning the final positions and the acceptance rate
(jaxpose's ``anneal`` also tracks the best state and keeps a one-entry trace). Throughput is
chain-steps per second = chains x steps / best wall time.
"""

from __future__ import annotations

import time

import blackjax
import jax
import jax.numpy as jnp
import numpy as np
from tqdm import tqdm

from benchmarks._timing import best_time, ratio
from jaxpose.core import mcmc

DIM = 30
CHAINS = 1_000
STEPS = 2_000


def _target(seed: int = 0):
    """Log density of N(0, Sigma) with a random SPD Sigma (fixed seed), and the proposal scale."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(DIM, DIM))
    cov = a @ a.T / DIM + 0.1 * np.eye(DIM)
    precision = jnp.asarray(np.linalg.inv(cov), jnp.float32)

    def log_density(x):
        return -0.5 * x @ precision @ x

    # Roberts-Gelman-Gilks 2.38 / sqrt(D) times the marginal standard deviations, shrunk for the
    # correlation so that acceptance lands in the usual 0.1-0.4 range.
    scale = jnp.asarray(0.5 * 2.38 / np.sqrt(DIM) * np.sqrt(np.diag(cov)), jnp.float32)
    return log_density, scale


def _jaxpose_run(log_density, scale):
    init, step = mcmc.metropolis(log_density, mcmc.random_walk(scale))
    temperatures = jnp.ones(STEPS)

    @jax.jit
    def run(keys, x0):
        def chain(key, x):
            result = mcmc.anneal(key, step, init(x), temperatures, thin=STEPS)
            return result.final_state.position, result.acceptance_rate

        return jax.vmap(chain)(keys, x0)

    return run


def _blackjax_run(log_density, scale):
    rmh = blackjax.additive_step_random_walk(log_density, blackjax.mcmc.random_walk.normal(scale))

    @jax.jit
    def run(keys, x0):
        def chain(key, x):
            def body(state, k):
                state, info = rmh.step(k, state)
                return state, info.is_accepted

            state, accepted = jax.lax.scan(body, rmh.init(x), jax.random.split(key, STEPS))
            return state.position, jnp.mean(accepted)

        return jax.vmap(chain)(keys, x0)

    return run


def run(quick: bool = False) -> dict:
    """Time both samplers; quick mode keeps the sizes and times one repeat instead of five.

    Repeats alternate between the two samplers (best of each) so that load from other processes
    on a shared machine does not favour one side.
    """
    repeats = 1 if quick else 5
    log_density, scale = _target()
    keys = jax.random.split(jax.random.key(0), CHAINS)
    x0 = jax.random.normal(jax.random.key(1), (CHAINS, DIM))
    fns = {
        "jaxpose": _jaxpose_run(log_density, scale),
        "blackjax": _blackjax_run(log_density, scale),
    }
    out = {"chains": CHAINS, "steps": STEPS, "dim": DIM, "repeats": repeats}
    for name, fn in fns.items():
        start = time.perf_counter()
        _, acceptance = jax.block_until_ready(fn(keys, x0))
        out[f"{name}_compile_s"] = time.perf_counter() - start
        out[f"{name}_acceptance"] = float(jnp.mean(acceptance))
    times = dict.fromkeys(fns, float("inf"))
    for _ in tqdm(range(repeats), desc="mcmc", leave=False):
        for name, fn in fns.items():
            elapsed = best_time(lambda fn=fn: fn(keys, x0), repeats=1, warmup=False)
            times[name] = min(times[name], elapsed)
    for name, seconds in times.items():
        out[f"{name}_s"] = seconds
        out[f"{name}_steps_per_s"] = CHAINS * STEPS / seconds
    out["speedup_vs_blackjax"] = ratio(times["blackjax"], times["jaxpose"])
    return out


if __name__ == "__main__":
    print(run(quick=True))
