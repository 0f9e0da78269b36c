"""Host-thread sharding of a batch of independent problems across the CPU cores.

XLA:CPU runs the ``while`` loop of one compiled call (a ``lax.scan`` over time steps, an
iterative solver) on one core at a time. It may split one large fused kernel of the loop body
across its intra-op threads, but for the small per-step kernels of a scan the hand-offs cost
more than they gain. Calls made from several host threads do run side by side (XLA releases
the GIL while it executes), so a batch whose rows are independent can be split along its
leading axis into shards, each run by the same compiled function, and the results joined
again. Every row is computed exactly as in the unsplit call, so the results are equal.

Used by :func:`jaxpose.core.hmm.max_sum_batch` (equal shards of a batch, :func:`map_shards`)
and :func:`jaxpose.assembly.registration.register` (one call per registration problem, taken
by whichever thread is free, :func:`map_calls`). Only concrete arrays are split: inside a user's
``jax.jit`` or ``jax.vmap`` the inputs are tracers and the caller runs one call instead. A call
made from one of the pool's own threads runs its items inline, so nesting cannot deadlock.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from functools import partial
from typing import Any

import jax
import jax.numpy as jnp

__all__ = ["available_cores", "map_calls", "map_shards"]

_pool: ThreadPoolExecutor | None = None
_THREAD_PREFIX = "jaxpose-shard"


def available_cores() -> int:
    """Number of CPU cores this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(len(os.sched_getaffinity(0)), 1)
    return max(os.cpu_count() or 1, 1)


def _executor() -> ThreadPoolExecutor:
    global _pool
    if _pool is None:
        _pool = ThreadPoolExecutor(available_cores(), thread_name_prefix=_THREAD_PREFIX)
    return _pool


@partial(jax.jit, static_argnames=("size", "count"))
def _split_rows(x: jax.Array, size: int, count: int) -> tuple[jax.Array, ...]:
    """``count`` slices of ``size`` rows of ``x``, padded by repeating its last row (one call)."""
    missing = size * count - x.shape[0]
    if missing:
        x = jnp.concatenate([x, jnp.repeat(x[-1:], missing, axis=0)])
    return tuple(x[start : start + size] for start in range(0, size * count, size))


@partial(jax.jit, static_argnames="rows")
def _join_rows(parts: list[Any], rows: int) -> Any:
    """The leaves of the ``parts`` pytrees joined along axis 0 and cut to ``rows`` (one call)."""
    return jax.tree.map(lambda *leaves: jnp.concatenate(leaves)[:rows], *parts)


def map_shards(fn: Callable[..., Any], batched: tuple[jax.Array, ...], num_shards: int) -> Any:
    """``fn(*batched)`` computed as ``num_shards`` calls on slices of the leading axis.

    Args:
        fn: a function of ``len(batched)`` arrays with a common leading axis N whose output is
            a pytree of arrays with that leading axis, each output row depending only on the
            same input row (e.g. a jitted ``vmap``; other arguments bound beforehand).
        batched: the concrete inputs, all with leading axis N.
        num_shards: number of slices, in [1, N]. The shards have one size,
            ``ceil(N / num_shards)`` (so ``fn`` compiles once): N is padded up to a multiple of
            it by repeating the last row, and the padding rows are dropped from the result.

    Returns:
        The output of ``fn`` on the whole batch, its leaves joined along axis 0. Shards run
        concurrently on a process-wide pool of :func:`available_cores` threads.
    """
    rows = batched[0].shape[0]
    if num_shards <= 1:
        return fn(*batched)
    size = -(-rows // num_shards)
    count = -(-rows // size)
    # the slices are made before any shard starts, so no worker waits on another's input
    shards = jax.block_until_ready([_split_rows(x, size=size, count=count) for x in batched])
    outputs = map_calls(lambda shard: fn(*shard), list(zip(*shards, strict=True)), count)
    return _join_rows(outputs, rows=rows)


def map_calls(fn: Callable[[Any], Any], items: Sequence[Any], threads: int) -> list[Any]:
    """``[fn(item) for item in items]`` computed on up to ``threads`` threads of the pool.

    Each thread takes the next item as soon as its previous call is done, so items of unequal
    cost balance themselves. Runs inline (in order, on the calling thread) when ``threads``
    or ``len(items)`` is 1 or when called from a pool thread (a nested call).

    Args:
        fn: a function of one item returning a pytree of arrays (waited for on the thread).
        items: the inputs, in the order of the returned list.
        threads: the most threads to use, >= 1 (capped at :func:`available_cores`).
    """
    workers = min(threads, len(items), available_cores())
    if workers <= 1 or threading.current_thread().name.startswith(_THREAD_PREFIX):
        return [fn(item) for item in items]
    results: list[Any] = [None] * len(items)
    remaining = iter(range(len(items)))
    lock = threading.Lock()

    def work() -> None:
        while True:
            with lock:
                index = next(remaining, None)
            if index is None:
                return
            results[index] = jax.block_until_ready(fn(items[index]))

    for future in [_executor().submit(work) for _ in range(workers)]:
        future.result()
    return results
