"""Part ``lsq`` of suite ``core``: 25-start planar template registration (paper 003 eq. 7).

Scene: a 40x40 colour template (the astronaut's face from ``skimage.data.astronaut()``,
downsampled 2x2) is placed by a known rigid motion (rotation ``angle``, template centre ``tau``)
into a 120x160 background (``skimage.data.chelsea()``, downsampled) with scipy's cubic spline
interpolation (not jaxpose's bilinear kernel), plus Gaussian noise (sigma 0.05, intensities in
[0, 1]).

Problem (the same for both solvers): parameters ``(angle [rad], tx [px], ty [px])``; residual
``I(R(angle) u + tau) - T(u)`` over the template's 1,600 pixels x 3 channels, where ``u`` is the
template pixel position relative to its centre and ``I`` is sampled bilinearly with
nearest-border extension. 25 starts: angles ``2 pi k / 25`` and ``tau`` at the true centre plus
a (3, -2) px offset (the segment centroid of paper 003 section 5.3.2, slightly off).

* jaxpose: :func:`jaxpose.core.lsq.multistart_least_squares` (Levenberg-Marquardt, options in
  ``JAXPOSE_OPTIONS``), all 25 starts in one compiled call, residual via
  :func:`jaxpose.kernels.bilinear.bilinear_sample`.
* scipy: ``least_squares(method="trf")`` looping over the 25 starts on a numpy residual
  (``scipy.ndimage.map_coordinates(order=1, mode="nearest")``, the same bilinear model) with
  scipy's default ``jac="2-point"`` finite differences and default tolerances.
* naive: ``jax.vmap`` of ``optimistix.least_squares`` (``throw=False``) over the starts, the
  approach the issue measured as slower than scipy.

``cost_ratio`` evaluates both best solutions with the same float64 numpy residual.
"""

from __future__ import annotations

import time

import jax
import jax.numpy as jnp
import numpy as np
import optimistix as optx
from jaxpose.kernels.bilinear import bilinear_sample
from scipy import ndimage
from scipy.optimize import least_squares
from skimage import data
from tqdm import tqdm

from benchmarks._timing import best_time, ratio
from jaxpose.core.lsq import EarlyExit, multistart_least_squares

TRUE_POSE = np.array([0.7, 83.0, 57.0])  # angle [rad], tau = (x, y) of the template centre [px]
START_OFFSET = np.array([3.0, -2.0])
NUM_STARTS = 25
NOISE = 0.05
# Tolerances in the problem's units (intensities in [0, 1], pixels, radians): steps below 1e-4
# px / rad and residual changes below 1e-4 are converged; the float32 cost plateau is reached
# within a few steps, so 5 non-improving steps end a start; after the default 10 steps a start
# 10% above the best start's current cost stops (rule 3 without waiting for the best start to
# converge, which here takes 19-22 steps); the last few running starts go on in a gathered
# batch of 8, 4, 2, 1 rows; normal equations (3 parameters, 4,800 residuals) are cheaper than a
# QR of the tall Jacobian.
JAXPOSE_OPTIONS = {
    "rtol": 1e-4,
    "atol": 1e-4,
    "early_exit": EarlyExit(patience=5, wait_for_best=False),
    "lanes": (8, 4, 2, 1),
    "linear_solver": "cholesky",
}


def _downsample(img: np.ndarray, factor: int) -> np.ndarray:
    h, w = img.shape[0] // factor * factor, img.shape[1] // factor * factor
    img = img[:h, :w].astype(np.float64) / 255.0
    return img.reshape(h // factor, factor, w // factor, factor, -1).mean(axis=(1, 3))


def _template_grid(size: int) -> np.ndarray:
    """``(size * size, 2)`` template pixel positions ``(x, y)`` relative to the centre."""
    c = (size - 1) / 2
    ys, xs = np.mgrid[0:size, 0:size].astype(np.float64)
    return np.stack([xs.ravel() - c, ys.ravel() - c], axis=1)


def make_scene(seed: int = 0):
    """``(image (120, 160, 3), template (40, 40, 3))`` float64 in [0, 1] with noise."""
    template = _downsample(data.astronaut()[20:100, 180:260], 2)
    background = _downsample(data.chelsea()[:, :], 1)
    rows = np.linspace(0, background.shape[0] - 1, 120)
    cols = np.linspace(0, background.shape[1] - 1, 160)
    rr, cc = np.meshgrid(rows, cols, indexing="ij")
    image = np.stack(
        [ndimage.map_coordinates(background[..., ch], [rr, cc], order=1) for ch in range(3)],
        axis=-1,
    )
    # Image pixel p = R u + tau  =>  template position u = R^T (p - tau).
    angle, tau = TRUE_POSE[0], TRUE_POSE[1:]
    ys, xs = np.mgrid[0:120, 0:160].astype(np.float64)
    dx, dy = xs - tau[0], ys - tau[1]
    cos, sin = np.cos(angle), np.sin(angle)
    c = (template.shape[0] - 1) / 2
    ux = cos * dx + sin * dy + c
    uy = -sin * dx + cos * dy + c
    inside = (ux >= -0.5) & (ux <= 2 * c + 0.5) & (uy >= -0.5) & (uy <= 2 * c + 0.5)
    for ch in range(3):
        warped = ndimage.map_coordinates(template[..., ch], [uy, ux], order=3, mode="nearest")
        image[..., ch] = np.where(inside, warped, image[..., ch])
    rng = np.random.default_rng(seed)
    image = image + NOISE * rng.standard_normal(image.shape)
    return image, template


def _rotate(params, grid, lib):
    angle, tx, ty = params[0], params[1], params[2]
    cos, sin = lib.cos(angle), lib.sin(angle)
    x = cos * grid[:, 0] - sin * grid[:, 1] + tx
    y = sin * grid[:, 0] + cos * grid[:, 1] + ty
    return x, y


def jax_residual(params, problem):
    """jaxpose residual: ``I(R u + tau) - T(u)``, shape ``(1600 * 3,)``."""
    image, template, grid = problem
    x, y = _rotate(params, grid, jnp)
    values, _ = bilinear_sample(image, jnp.stack([x, y], axis=-1))
    return (values - template).ravel()


def numpy_residual(params, image, template_flat, grid):
    """The same residual in numpy / scipy.ndimage (float64)."""
    x, y = _rotate(params, grid, np)
    values = np.stack(
        [
            ndimage.map_coordinates(image[..., ch], [y, x], order=1, mode="nearest")
            for ch in range(image.shape[-1])
        ],
        axis=-1,
    )
    return (values - template_flat).ravel()


def make_starts() -> np.ndarray:
    angles = 2 * np.pi * np.arange(NUM_STARTS) / NUM_STARTS
    tau = TRUE_POSE[1:] + START_OFFSET
    return np.column_stack([angles, np.tile(tau, (NUM_STARTS, 1))])


def _pose_error(params) -> tuple[float, float]:
    d_angle = (params[0] - TRUE_POSE[0] + np.pi) % (2 * np.pi) - np.pi
    return float(abs(np.degrees(d_angle))), float(np.linalg.norm(params[1:] - TRUE_POSE[1:]))


def run(quick: bool = False) -> dict:
    """Time jaxpose, scipy TRF and the naive vmap on the registration problem."""
    repeats = 1 if quick else 3
    image, template = make_scene()
    grid = _template_grid(template.shape[0])
    starts = make_starts()
    template_flat = template.reshape(-1, 3)
    problem = (
        jnp.asarray(image, jnp.float32),
        jnp.asarray(template_flat, jnp.float32),
        jnp.asarray(grid, jnp.float32),
    )
    starts32 = jnp.asarray(starts, jnp.float32)
    bar = tqdm(total=3, desc="core/lsq", leave=False)

    def ours():
        return multistart_least_squares(jax_residual, starts32, problem, **JAXPOSE_OPTIONS)

    t0 = time.perf_counter()
    result = jax.block_until_ready(ours())
    first_s = time.perf_counter() - t0
    # best of more repeats for the ~0.1 s jaxpose call, whose single timings scatter most
    jaxpose_s = best_time(ours, repeats=3 * repeats + 1, warmup=False)
    bar.update()

    def scipy_loop():
        return [
            least_squares(numpy_residual, s, method="trf", args=(image, template_flat, grid))
            for s in starts
        ]

    t0 = time.perf_counter()
    scipy_results = scipy_loop()
    scipy_s = time.perf_counter() - t0
    if not quick:
        scipy_s = min(scipy_s, best_time(scipy_loop, repeats=repeats - 1, warmup=False))
    bar.update()

    lm = optx.LevenbergMarquardt(rtol=1e-5, atol=1e-6)

    @jax.jit
    def naive(starts_, problem_):
        def one(s):
            sol = optx.least_squares(jax_residual, lm, s, problem_, throw=False, max_steps=256)
            return sol.value, sol.stats["num_steps"]

        return jax.vmap(one)(starts_)

    naive_values, naive_steps = jax.block_until_ready(naive(starts32, problem))
    naive_s = best_time(lambda: naive(starts32, problem), repeats=repeats, warmup=False)
    bar.update()
    bar.close()

    def cost64(params):
        return 0.5 * float(
            np.sum(numpy_residual(np.asarray(params, np.float64), image, template_flat, grid) ** 2)
        )

    ours_best = np.asarray(result.best_value, np.float64)
    scipy_best = min(scipy_results, key=lambda r: r.cost)
    angle_err, tau_err = _pose_error(ours_best)
    scipy_angle_err, scipy_tau_err = _pose_error(scipy_best.x)
    return {
        "num_starts": NUM_STARTS,
        "jaxpose_s": jaxpose_s,
        "jaxpose_compile_s": first_s - jaxpose_s,
        "scipy_trf_s": scipy_s,
        "scipy_jacobian": "2-point finite differences of the numpy residual",
        "naive_vmap_s": naive_s,
        "naive_vmap_steps": np.asarray(naive_steps).tolist(),
        "speedup_vs_scipy": ratio(scipy_s, jaxpose_s),
        "speedup_vs_naive_vmap": ratio(naive_s, jaxpose_s),
        "cost_ratio": cost64(ours_best) / cost64(scipy_best.x),
        "jaxpose_best_cost": cost64(ours_best),
        "scipy_best_cost": cost64(scipy_best.x),
        "jaxpose_options": {k: str(v) for k, v in JAXPOSE_OPTIONS.items()},
        "jaxpose_steps": np.asarray(result.num_steps).tolist(),
        "jaxpose_status": np.asarray(result.status).tolist(),
        "scipy_nfev": [int(r.nfev) for r in scipy_results],
        "angle_error_deg": angle_err,
        "translation_error_px": tau_err,
        "scipy_angle_error_deg": scipy_angle_err,
        "scipy_translation_error_px": scipy_tau_err,
    }
