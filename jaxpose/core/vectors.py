"""Floored normalisation of vectors, for numpy and JAX arrays alike.

Directions between joints, bone axes and frame axes are normalised all over the body layer;
this is the one place that does it. The norm is floored so that a zero vector maps to zero
instead of NaN (and its gradient stays finite under ``jax.grad``); every vector longer than the
floor is divided by its exact norm, so the result is the plain ``v / |v|`` there.
"""

from __future__ import annotations

from typing import TypeVar

import jax.numpy as jnp
import numpy as np

__all__ = ["NORM_FLOOR", "unit_vectors"]

NORM_FLOOR = 1e-12
"""Smallest norm divided by (vectors shorter than this are scaled by ``1 / NORM_FLOOR``)."""

ArrayT = TypeVar("ArrayT")


def unit_vectors(v: ArrayT, *, floor: float = NORM_FLOOR) -> ArrayT:
    """``v / max(|v|, floor)`` along the last axis of ``(..., d)`` vectors.

    A numpy array stays numpy (in its own precision, e.g. float64 for meshing on the host);
    anything else is computed with ``jax.numpy`` (jit-, vmap- and grad-friendly).
    """
    xp = np if isinstance(v, np.ndarray) else jnp
    return v / xp.maximum(xp.linalg.norm(v, axis=-1, keepdims=True), floor)
