"""jaxpose._programs: the memory-map guard drops compiled programs only above its threshold."""

import sys

import jax
import jax.numpy as jnp
import pytest

from jaxpose._programs import drop_programs_near_map_limit, map_count, map_limit

linux = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")


@linux
def test_map_count_grows_with_a_compiled_program():
    before = map_count()
    assert 0 < before < map_limit()

    @jax.jit
    def program(x):
        return jnp.sin(x) * jnp.cos(x) + jnp.tanh(x) ** 2

    program(jnp.arange(7.0)).block_until_ready()
    assert map_count() > before


@pytest.mark.slow
@linux
def test_programs_are_dropped_only_above_the_threshold():
    traces = []

    @jax.jit
    def program(x):
        traces.append(1)
        return x + 1

    program(jnp.ones(3))
    assert not drop_programs_near_map_limit(fraction=1.0)  # far below the limit
    program(jnp.ones(3))
    assert len(traces) == 1  # still compiled
    assert drop_programs_near_map_limit(fraction=0.0)
    program(jnp.ones(3))
    assert len(traces) == 2  # traced and compiled again
