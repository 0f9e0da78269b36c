"""Argument validation at the Python boundary (DESIGN.md, "Bad input").

Every public function of jaxpose validates its arguments *before* any compiled code runs and
raises a ``ValueError`` that names the argument and says what was expected. Checks that need
values (finiteness, positivity) only run on concrete arrays: when a public function is itself
called inside a user's ``jax.jit`` or ``jax.vmap`` its arguments are tracers, the shape checks
still run (shapes are static) and the value checks are skipped, so validation never breaks
tracing and never adds work to compiled code.

Shape specifications are tuples whose entries are

* an ``int``: that exact size;
* a ``str``: a named size, bound on first use in a shared ``dims`` dict so that several
  arguments can be checked for consistency (``means`` is ``("K", "D")`` and ``variances`` is
  ``("K", "D")``);
* ``None``: any size;
* ``...`` as the *first* entry: any number of leading batch dimensions.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

ShapeSpec = tuple[Any, ...]

__all__ = [
    "is_concrete",
    "host_values",
    "check_array",
    "check_key",
    "check_positive",
    "check_nonnegative",
    "check_probability",
    "check_int",
    "check_choice",
    "check_rng",
    "float_dtype",
]


def float_dtype() -> jnp.dtype:
    """The default floating dtype: float32 unless ``jax_enable_x64`` is on."""
    return jnp.result_type(float)


def is_concrete(x: Any) -> bool:
    """True when ``x`` holds values (not a tracer inside jit/vmap/grad)."""
    return not isinstance(x, jax.core.Tracer)


def host_values(x: Any) -> np.ndarray | None:
    """The values of ``x`` as a numpy array, or ``None`` when ``x`` is a tracer.

    Value checks must use this rather than ``jnp`` reductions: inside a trace (a user's
    ``jax.jit``, ``eval_shape``), ``jnp`` operations on even a concrete array are staged out and
    return tracers, so ``bool(jnp.all(...))`` would fail.
    """
    return np.asarray(x) if is_concrete(x) else None


def _spec_str(spec: ShapeSpec) -> str:
    parts = []
    for s in spec:
        if s is Ellipsis:
            parts.append("...")
        elif s is None:
            parts.append("*")
        else:
            parts.append(str(s))
    return "(" + ", ".join(parts) + ")"


def _check_shape(name: str, shape: tuple[int, ...], spec: ShapeSpec, dims: dict[str, int]) -> None:
    spec = tuple(spec)
    leading = len(spec) > 0 and spec[0] is Ellipsis
    core = spec[1:] if leading else spec
    if Ellipsis in core:
        raise TypeError("'...' may only be the first entry of a shape spec")
    ok = len(shape) >= len(core) if leading else len(shape) == len(core)
    if ok:
        tail = shape[len(shape) - len(core) :] if core else ()
        pending: dict[str, int] = {}
        for want, got in zip(core, tail, strict=True):
            if want is None:
                continue
            if isinstance(want, str):
                bound = dims.get(want, pending.get(want))
                if bound is None:
                    pending[want] = got
                elif bound != got:
                    ok = False
                    break
            elif int(want) != got:
                ok = False
                break
        if ok:
            dims.update(pending)
            return
    bound = {k: v for k, v in dims.items() if isinstance(k, str)}
    hint = f" with {bound}" if bound else ""
    raise ValueError(f"{name}: expected shape {_spec_str(spec)}{hint}, got {tuple(shape)}")


def check_array(
    name: str,
    x: Any,
    shape: ShapeSpec | None = None,
    *,
    dims: dict[str, int] | None = None,
    dtype: str = "float",
    finite: bool = True,
    positive: bool = False,
    nonnegative: bool = False,
    allow_empty: bool = False,
) -> jax.Array:
    """Validate ``x`` and return it as a JAX array.

    Args:
        name: argument name used in the error message.
        x: array-like.
        shape: shape spec (see module docstring); ``None`` accepts any shape.
        dims: shared dict of named sizes, filled as names are bound.
        dtype: ``"float"`` (real numbers, cast to the default float dtype unless already
            floating), ``"int"`` (integer dtype required), ``"bool"`` or ``"any"``.
        finite: reject NaN/inf (only checked for concrete floating arrays).
        positive: require every value > 0 (concrete arrays only).
        nonnegative: require every value >= 0 (concrete arrays only).
        allow_empty: accept arrays with a zero-sized dimension.

    Raises:
        ValueError: naming ``name`` and the expectation that failed.
    """
    if dims is None:
        dims = {}
    if isinstance(x, (str, bytes)) or x is None:
        raise ValueError(f"{name}: expected an array, got {type(x).__name__}")
    if not isinstance(x, jax.Array | np.ndarray) and not hasattr(x, "__jax_array__"):
        try:
            x = np.asarray(x)
        except Exception as err:  # ragged lists and the like
            raise ValueError(f"{name}: expected an array, could not convert ({err})") from None
        if x.dtype == object:
            raise ValueError(f"{name}: expected a numeric array, got a ragged or object array")
    # Read the values (for the value checks) before any jnp call: inside a trace, even
    # jnp.asarray of a numpy constant is staged out and returns a tracer.
    values = host_values(x)
    kind = np.dtype(x.dtype).kind
    if dtype == "float":
        if kind not in "fiub":
            raise ValueError(f"{name}: expected real numbers, got dtype {x.dtype}")
        if kind != "f":
            x = jnp.asarray(x, dtype=float_dtype())
    elif dtype == "int":
        if kind not in "iu":
            raise ValueError(f"{name}: expected an integer array, got dtype {x.dtype}")
    elif dtype == "bool":
        if kind != "b":
            raise ValueError(f"{name}: expected a boolean array, got dtype {x.dtype}")
    elif dtype != "any":
        raise TypeError(f"unknown dtype class {dtype!r}")
    x = jnp.asarray(x)
    if shape is not None:
        _check_shape(name, tuple(x.shape), shape, dims)
    if not allow_empty and x.size == 0:
        raise ValueError(f"{name}: expected a non-empty array, got shape {tuple(x.shape)}")
    if finite and values is not None and values.dtype.kind == "f":
        if not np.all(np.isfinite(values)):
            raise ValueError(f"{name}: contains NaN or infinite values")
    if values is not None and positive and not np.all(values > 0):
        raise ValueError(f"{name}: expected positive values, got min {np.min(values)}")
    if values is not None and nonnegative and not np.all(values >= 0):
        raise ValueError(f"{name}: expected non-negative values, got min {np.min(values)}")
    return x


def check_key(name: str, key: Any) -> jax.Array:
    """Validate a JAX PRNG key (new-style typed key or legacy ``uint32[2]``)."""
    if isinstance(key, jax.Array | np.ndarray):
        if jnp.issubdtype(key.dtype, jax.dtypes.prng_key):
            return key
        if key.dtype == jnp.uint32 and key.shape[-1:] == (2,):
            return jnp.asarray(key)
    raise ValueError(
        f"{name}: expected a jax.random key (jax.random.key(seed) or PRNGKey(seed)), "
        f"got {type(key).__name__}"
        + (f" with dtype {key.dtype} and shape {key.shape}" if hasattr(key, "dtype") else "")
    )


def _scalar(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.number):
        if isinstance(value, jax.Array | np.ndarray) and np.ndim(value) == 0:
            if not is_concrete(value):
                return float("nan")  # traced: value checks skipped
            value = value.item()
        else:
            raise ValueError(f"{name}: expected a real number, got {type(value).__name__}")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name}: expected a finite number, got {value}")
    return value


def check_positive(name: str, value: Any) -> Any:
    """Require a finite number > 0 (skipped for traced scalars)."""
    v = _scalar(name, value)
    if v == v and v <= 0:
        raise ValueError(f"{name}: expected a positive number, got {v}")
    return value


def check_nonnegative(name: str, value: Any) -> Any:
    """Require a finite number >= 0 (skipped for traced scalars)."""
    v = _scalar(name, value)
    if v == v and v < 0:
        raise ValueError(f"{name}: expected a non-negative number, got {v}")
    return value


def check_probability(name: str, value: Any, *, open_low: bool = False) -> Any:
    """Require a number in [0, 1] (or (0, 1] with ``open_low``)."""
    v = _scalar(name, value)
    if v == v and not ((0 < v if open_low else 0 <= v) and v <= 1):
        interval = "(0, 1]" if open_low else "[0, 1]"
        raise ValueError(f"{name}: expected a number in {interval}, got {v}")
    return value


def check_int(name: str, value: Any, *, minimum: int | None = None) -> int:
    """Require a Python/numpy integer, optionally >= ``minimum``; returns ``int``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ValueError(f"{name}: expected an integer, got {type(value).__name__}")
    value = int(value)
    if minimum is not None and value < minimum:
        raise ValueError(f"{name}: expected an integer >= {minimum}, got {value}")
    return value


def check_choice(name: str, value: Any, options: Iterable[Any]) -> Any:
    """Require ``value`` to be one of ``options``."""
    options = tuple(options)
    if value not in options:
        raise ValueError(f"{name}: expected one of {options}, got {value!r}")
    return value


def check_rng(name: str, rng: Any) -> np.random.Generator:
    """A ``numpy.random.Generator``, or an integer seed >= 0 turned into one."""
    if isinstance(rng, np.random.Generator):
        return rng
    return np.random.default_rng(check_int(name, rng, minimum=0))
