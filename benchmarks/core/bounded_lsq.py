"""Part ``bounded_lsq`` of suite ``core``: 1,000 bounded 3-link inverse-kinematics problems.

Paper 002 eq. 7: ``min_theta ||F' - F(theta)||^2`` s.t. ``theta_min <= theta <= theta_max``.
A planar 3-link arm (links 1.0, 0.8, 0.6, lengths in arbitrary units of order 1; joint limits
``[-1.5, 1.5] x [-2, 2] x [-2, 2]`` rad) must put its end effector on a 2-D target. 80 % of the
targets are reachable (forward kinematics of random joint angles inside the limits); 20 % are
not (distance 2.6-3.2 from the base, beyond the arm's reach of 2.4, in any direction, so the
base joint is often pulled onto its limit). Each problem is solved from the same 4 starts.

* jaxpose: :func:`jaxpose.core.lsq.multistart_least_squares` with bounds, ``jax.vmap`` over the
  problems, everything in one compiled call.
* scipy: ``least_squares(method="trf", bounds=...)`` looping over problems and starts, with the
  analytic numpy Jacobian (scipy's best case) and tolerances ``xtol = ftol = gtol = 1e-12``.

``max_residual`` is the largest final residual norm ``||F(theta) - F'||`` over reachable
targets (float64 evaluation of jaxpose's float32 solution).
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
from scipy.optimize import least_squares
from tqdm import tqdm

from benchmarks._timing import best_time, ratio
from jaxpose.core.lsq import multistart_least_squares

LINKS = np.array([1.0, 0.8, 0.6])
LOWER = np.array([-1.5, -2.0, -2.0])
UPPER = np.array([1.5, 2.0, 2.0])
STARTS = np.array([[0.0, 0.5, 0.5], [0.0, -0.5, -0.5], [1.0, -1.0, 1.0], [-1.0, 1.0, -1.0]])


def forward(theta, lib=jnp):
    """End-effector position ``(2,)`` of the planar arm for joint angles ``theta (3,)``."""
    phi = lib.cumsum(theta)
    return lib.stack([lib.sum(LINKS * lib.cos(phi)), lib.sum(LINKS * lib.sin(phi))])


def residual(theta, target):
    return forward(theta) - target


def _np_residual(theta, target):
    return forward(theta, np) - target


def _np_jacobian(theta, target):
    phi = np.cumsum(theta)
    dx = -LINKS * np.sin(phi)
    dy = LINKS * np.cos(phi)
    # d phi_k / d theta_j = 1 for j <= k.
    return np.stack([np.cumsum(dx[::-1])[::-1], np.cumsum(dy[::-1])[::-1]])


def make_targets(num: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """``(targets (num, 2), reachable (num,))``."""
    rng = np.random.default_rng(seed)
    reachable = rng.random(num) < 0.8
    inset = 0.05 * (UPPER - LOWER)
    angles = rng.uniform(LOWER + inset, UPPER - inset, size=(num, 3))
    reach = np.stack([forward(a, np) for a in angles])
    direction = rng.uniform(-np.pi, np.pi, num)
    radius = rng.uniform(2.6, 3.2, num)
    far = radius[:, None] * np.stack([np.cos(direction), np.sin(direction)], axis=1)
    return np.where(reachable[:, None], reach, far), reachable


def run(quick: bool = False) -> dict:
    """Time jaxpose (one batched call) against the scipy TRF loop."""
    num = 200 if quick else 1000
    targets, reachable = make_targets(num)
    starts32 = jnp.asarray(STARTS, jnp.float32)
    lower32, upper32 = jnp.asarray(LOWER, jnp.float32), jnp.asarray(UPPER, jnp.float32)
    bar = tqdm(total=2, desc="core/bounded_lsq", leave=False)

    @jax.jit
    def solve_all(targets_):
        return jax.vmap(
            lambda t: multistart_least_squares(
                residual, starts32, t, lower=lower32, upper=upper32, rtol=1e-6, atol=1e-7
            )
        )(targets_)

    targets32 = jnp.asarray(targets, jnp.float32)
    t0 = time.perf_counter()
    result = jax.block_until_ready(solve_all(targets32))
    first_s = time.perf_counter() - t0
    jaxpose_s = best_time(lambda: solve_all(targets32), repeats=3, warmup=False)
    bar.update()

    def scipy_loop():
        out = []
        for target in targets:
            sols = [
                least_squares(
                    _np_residual,
                    s,
                    jac=_np_jacobian,
                    bounds=(LOWER, UPPER),
                    method="trf",
                    args=(target,),
                    xtol=1e-12,
                    ftol=1e-12,
                    gtol=1e-12,
                )
                for s in STARTS
            ]
            out.append(min(sols, key=lambda r: r.cost))
        return out

    t0 = time.perf_counter()
    scipy_results = scipy_loop()
    scipy_s = time.perf_counter() - t0
    bar.update()
    bar.close()

    ours = np.asarray(result.best_value, np.float64)
    ours_norm = np.linalg.norm(
        np.stack([_np_residual(th, t) for th, t in zip(ours, targets, strict=True)]), axis=1
    )
    scipy_norm = np.array([np.linalg.norm(r.fun) for r in scipy_results])
    inside = bool(np.all((ours >= LOWER) & (ours <= UPPER)))
    unreachable = ~reachable
    on_bound = np.isclose(ours, LOWER, atol=0) | np.isclose(ours, UPPER, atol=0)
    return {
        "num_problems": num,
        "num_starts": len(STARTS),
        "num_reachable": int(reachable.sum()),
        "num_unreachable": int(unreachable.sum()),
        "jaxpose_s": jaxpose_s,
        "jaxpose_compile_s": first_s - jaxpose_s,
        "scipy_trf_s": scipy_s,
        "scipy_jacobian": "analytic (numpy)",
        "speedup_vs_scipy": ratio(scipy_s, jaxpose_s),
        "max_residual": float(ours_norm[reachable].max()),
        "scipy_max_residual": float(scipy_norm[reachable].max()),
        "unreachable_max_residual_excess_vs_scipy": float(
            (ours_norm - scipy_norm)[unreachable].max()
        ),
        "unreachable_joints_on_bound": int(on_bound[unreachable].sum()),
        "solutions_inside_bounds": inside,
        "jaxpose_max_steps": int(np.asarray(result.num_steps).max()),
    }
