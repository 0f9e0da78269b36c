"""Argument checks shared by :mod:`jaxpose.core.hmm` and :mod:`jaxpose.core.hmm_transitions`.

They raise ``ValueError`` naming the argument and check values only when they are concrete
(not traced inside a user's ``jax.jit`` / ``jax.vmap``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike

from jaxpose._checks import check_array, host_values


def outside(x: Array, low: int, high: int) -> bool:
    """True when a concrete ``x`` has a value outside ``[low, high]``; False for a tracer."""
    values = host_values(x)
    return values is not None and bool(np.any((values < low) | (values > high)))


def check_log(name: str, x: ArrayLike, shape: tuple, dims: dict) -> Array:
    """A log-probability array: -inf allowed, NaN and +inf rejected (concrete values only)."""
    x = check_array(name, x, shape, dims=dims, finite=False)
    values = host_values(x)
    # one pass without a temporary: the max is NaN or +inf iff some value is (NaN propagates)
    if values is not None and values.size and not bool(np.max(values) < np.inf):
        raise ValueError(f"{name}: contains NaN or +inf (log-probabilities must be < +inf)")
    return x


def check_lengths(name: str, length: ArrayLike | None, shape: tuple, dims: dict) -> Array:
    num_steps = dims["T"]
    if length is None:
        return jnp.full(tuple(dims[d] for d in shape), num_steps, dtype=jnp.int32)
    if isinstance(length, int | np.integer) and not isinstance(length, bool):
        length = np.asarray(length)
    length = check_array(name, length, shape, dims=dims, dtype="int")
    if outside(length, 1, num_steps):
        raise ValueError(f"{name}: expected values in [1, T={num_steps}], got {np.asarray(length)}")
    return length.astype(jnp.int32)
