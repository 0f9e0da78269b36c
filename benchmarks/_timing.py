"""Wall-clock timing shared by the suites.

``best_time`` calls a function once to warm up (compile, fill caches) and then returns the best
of ``repeats`` timed calls, blocking on JAX results so asynchronous dispatch is not mistaken for
speed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import jax


def _block(result: Any) -> Any:
    return jax.block_until_ready(result)


def best_time(
    fn: Callable[[], Any], repeats: int = 3, warmup: bool = True, min_total_s: float = 0.0
) -> float:
    """Best wall time in seconds of ``fn()`` over at least ``repeats`` calls (after one warm-up
    call), repeating further until the timed calls add up to ``min_total_s``.

    ``min_total_s`` gives a fast function as many tries at a quiet moment of the machine as a
    slow one gets in the same time (the best of 5 calls of 15 ms is noisier than the best of 5
    calls of 150 ms); apply the same value to every side of a comparison.
    """
    if warmup:
        _block(fn())
    best, total, calls = float("inf"), 0.0, 0
    while calls < repeats or total < min_total_s:
        start = time.perf_counter()
        _block(fn())
        elapsed = time.perf_counter() - start
        best, total, calls = min(best, elapsed), total + elapsed, calls + 1
    return best


def ratio(peer_s: float, ours_s: float) -> float:
    """Speed ratio of every suite: peer time / jaxpose time (> 1 means jaxpose is faster)."""
    return float(peer_s) / float(ours_s)
