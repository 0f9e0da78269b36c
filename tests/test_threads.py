"""Host-thread helpers of jaxpose._threads: order, balance and nesting."""

import threading
import time

import jax.numpy as jnp
import numpy as np

from jaxpose._threads import available_cores, map_calls, map_shards


def test_map_calls_keeps_the_order_and_uses_several_threads():
    names = []

    def slow_square(x):
        names.append(threading.current_thread().name)
        time.sleep(0.02 * (x % 3))  # unequal costs
        return jnp.asarray(x * x)

    out = map_calls(slow_square, list(range(9)), threads=4)
    assert [int(v) for v in out] == [x * x for x in range(9)]
    assert len(set(names)) == min(4, available_cores())


def test_map_calls_inline_with_one_thread_and_when_nested():
    outer_names, inner_names = [], []

    def inner(x):
        inner_names.append(threading.current_thread().name)
        return jnp.asarray(x + 1)

    def outer(x):
        outer_names.append(threading.current_thread().name)
        return jnp.stack(map_calls(inner, [x, 10 * x], threads=4))  # nested: inline, no deadlock

    out = map_calls(outer, [1, 2, 3], threads=4)
    np.testing.assert_array_equal(np.stack(out), [[2, 11], [3, 21], [4, 31]])
    # each inner call ran on the thread of its outer call
    assert sorted(inner_names) == sorted(n for n in outer_names for _ in range(2))
    single = []
    map_calls(lambda x: single.append(threading.current_thread().name), [0, 1], threads=1)
    assert single == [threading.current_thread().name] * 2


def test_map_shards_equals_one_call_with_padding():
    x = jnp.arange(14.0).reshape(7, 2)

    def fn(rows):
        return {"sum": rows.sum(-1), "rows": rows * 2}

    whole = fn(x)
    for shards in (1, 2, 3, 7):
        out = map_shards(fn, (x,), shards)
        np.testing.assert_array_equal(out["sum"], whole["sum"])
        np.testing.assert_array_equal(out["rows"], whole["rows"])
