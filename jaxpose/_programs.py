"""Keep the process under the kernel's memory-map limit while compiled programs pile up.

XLA:CPU loads every fused kernel of a compiled program as its own code object, each a few
memory maps: one frame's registration program (:func:`jaxpose.assembly.registration.register`)
adds about 2,000 maps. JAX keeps every program it compiled, so a long run over frames whose
shapes fall into many buckets (grid sizes, template and segment counts, parallax layers) can
pass Linux's ``vm.max_map_count`` (65,530 by default), after which LLVM fails with "Cannot
allocate memory". :func:`drop_programs_near_map_limit` drops JAX's compiled programs
(``jax.clear_caches()``) once the process holds more than a fraction of the limit, so they are
compiled again (or loaded from the persistent compilation cache where one is configured) only
when that happens. Where ``/proc`` is not available it does nothing.
"""

from __future__ import annotations

from pathlib import Path

import jax

__all__ = ["map_count", "map_limit", "drop_programs_near_map_limit"]

_MAPS = Path("/proc/self/maps")
_LIMIT = Path("/proc/sys/vm/max_map_count")
MAP_FRACTION = 0.5
"""Fraction of the limit above which the compiled programs are dropped: the rest leaves room
for the programs of one more frame (a few tens of thousands of maps with parallax)."""


def map_count() -> int | None:
    """Memory maps this process holds now, or ``None`` without ``/proc``."""
    try:
        with open(_MAPS, "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def map_limit() -> int | None:
    """The kernel's per-process memory-map limit, or ``None`` without ``/proc``."""
    try:
        return int(_LIMIT.read_text())
    except (OSError, ValueError):
        return None


def drop_programs_near_map_limit(fraction: float = MAP_FRACTION) -> bool:
    """``jax.clear_caches()`` if the process holds more than ``fraction`` of the map limit.

    Returns:
        Whether the programs were dropped.
    """
    count, limit = map_count(), map_limit()
    if count is None or limit is None or count <= fraction * limit:
        return False
    jax.clear_caches()
    return True
