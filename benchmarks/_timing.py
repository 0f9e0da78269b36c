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


def best_time(fn: Callable[[], Any], repeats: int = 3, warmup: bool = True) -> float:
    """Best wall time in seconds of ``fn()`` over ``repeats`` calls (after one warm-up call)."""
    if warmup:
        _block(fn())
    best = float("inf")
    for _ in range(repeats):
        start = time.perf_counter()
        _block(fn())
        best = min(best, time.perf_counter() - start)
    return best


def ratio(peer_s: float, ours_s: float) -> float:
    """Speed ratio of every suite: peer time / jaxpose time (> 1 means jaxpose is faster)."""
    return float(peer_s) / float(ours_s)
