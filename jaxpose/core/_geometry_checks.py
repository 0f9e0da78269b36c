"""Argument checks shared by :mod:`jaxpose.core.rotations`, :mod:`~jaxpose.core.rigid` and
:mod:`~jaxpose.core.cameras`.

Each check raises ``ValueError`` naming the argument; value checks are skipped for traced
arguments (inside a user's jit/vmap), shape checks never are.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Array, ArrayLike

from jaxpose._checks import check_array, host_values, is_concrete

MIN_NORM = 1e-6  # quaternions (and axes) shorter than this are rejected as zero
ORTHO_TOL = 1e-3  # max |R^T R - I| entry accepted for a rotation matrix
UNIT_TOL = 1e-3  # max | |q| - 1 | accepted for the rotation part of an SE(2)/SE(3) vector
MIN_HADAMARD = 1e-6  # |det A| / prod(row norms of A) below this: A is called singular


def host(x: Array) -> np.ndarray | Array:
    """Concrete values as numpy (see ``host_values``); tracers unchanged, so that slicing still
    works and the ``is_concrete`` guards below skip them."""
    values = host_values(x)
    return x if values is None else values


def quat_arg(name: str, q: ArrayLike, *, nonzero: bool = True) -> Array:
    """``(..., 4)`` finite quaternions; with ``nonzero``, every norm must exceed ``MIN_NORM``."""
    q = check_array(name, q, (..., 4))
    if nonzero:
        require_nonzero(name, host(q), "quaternions")
    return q


def require_nonzero(name: str, v: ArrayLike, what: str) -> None:
    if is_concrete(v) and not np.all(np.linalg.norm(v, axis=-1) > MIN_NORM):
        raise ValueError(f"{name}: expected nonzero {what} (norm > {MIN_NORM})")


def rotation_arg(name: str, r: ArrayLike) -> Array:
    """``(..., 3, 3)`` proper rotation matrices (orthonormal within ``ORTHO_TOL``, det > 0)."""
    r = check_array(name, r, (..., 3, 3))
    require_rotation(name, host(r))
    return r


def require_rotation(name: str, r: ArrayLike) -> None:
    if not is_concrete(r):
        return
    err = float(np.max(np.abs(np.swapaxes(r, -1, -2) @ r - np.eye(r.shape[-1]))))
    if not err <= ORTHO_TOL:
        raise ValueError(
            f"{name}: expected orthonormal rotation matrices (max |R^T R - I| <= {ORTHO_TOL}), "
            f"got an error of {err:.3g}"
        )
    if not np.all(np.linalg.det(r) > 0):
        raise ValueError(f"{name}: expected proper rotations (det = +1), got a reflection")


def require_nonsingular(name: str, a: ArrayLike, what: str) -> None:
    """Reject (near-)singular square matrices by the Hadamard ratio, which is scale free."""
    if not is_concrete(a):
        return
    a = np.asarray(a, np.float64)
    norms = np.prod(np.linalg.norm(a, axis=-1), axis=-1)
    ratio = np.abs(np.linalg.det(a)) / np.where(norms > 0, norms, 1.0)
    if not np.all(ratio > MIN_HADAMARD):
        raise ValueError(f"{name}: expected {what}, got a (numerically) singular matrix")


def require_unit(name: str, part: ArrayLike, what: str) -> None:
    if is_concrete(part):
        err = float(np.max(np.abs(np.linalg.norm(part, axis=-1) - 1.0)))
        if not err <= UNIT_TOL:
            raise ValueError(
                f"{name}: expected a unit-norm {what} (within {UNIT_TOL}), off by {err:.3g}"
            )


def require_homogeneous_row(name: str, m: ArrayLike) -> None:
    if is_concrete(m):
        want = np.zeros(m.shape[-1])
        want[-1] = 1.0
        if not np.all(np.abs(m[..., -1, :] - want) <= ORTHO_TOL):
            raise ValueError(f"{name}: expected the last row to be (0, ..., 0, 1)")


def same_batch(names: tuple[str, ...], shapes: tuple[tuple[int, ...], ...]) -> None:
    if len(set(shapes)) > 1:
        listed = ", ".join(f"{n} {s}" for n, s in zip(names, shapes, strict=True))
        raise ValueError(f"{names[-1]}: expected equal leading batch shapes, got {listed}")
