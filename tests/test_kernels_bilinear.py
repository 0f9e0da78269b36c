"""jaxpose.kernels.bilinear vs scipy.ndimage.map_coordinates(order=1) and finite differences."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from jaxpose.kernels.bilinear import bilinear_sample
from scipy import ndimage

RNG = np.random.default_rng(0)
IMAGE = RNG.random((7, 9, 3))


def _scipy(image, rows, cols):
    if image.ndim == 2:
        return ndimage.map_coordinates(image, [rows, cols], order=1, mode="nearest")
    return np.stack([_scipy(image[..., c], rows, cols) for c in range(image.shape[-1])], -1)


@pytest.mark.parametrize("channels", [None, 3])
def test_matches_scipy_inside_and_outside(channels):
    image = IMAGE if channels else IMAGE[..., 0]
    x = RNG.uniform(-2, 10, size=(4, 50))
    y = RNG.uniform(-2, 8, size=(4, 50))
    values, valid = bilinear_sample(jnp.asarray(image, jnp.float32), jnp.stack([x, y], -1))
    expected = _scipy(image, y.ravel(), x.ravel()).reshape(values.shape)
    np.testing.assert_allclose(values, expected, atol=1e-5)
    np.testing.assert_array_equal(valid, (x >= 0) & (x <= 8) & (y >= 0) & (y <= 6))
    assert values.shape == ((4, 50, 3) if channels else (4, 50))


def test_pixel_centres_and_row_col_order():
    rows, cols = np.array([0, 3, 6]), np.array([0, 5, 8])
    xy = jnp.asarray(np.stack([cols, rows], -1), jnp.float32)
    values, _ = bilinear_sample(IMAGE, xy)
    np.testing.assert_allclose(values, IMAGE[rows, cols], atol=1e-6)
    rc_values, _ = bilinear_sample(IMAGE, xy[:, ::-1], order="rc")
    np.testing.assert_allclose(rc_values, values, atol=0)


def test_gradient_matches_finite_differences():
    # Points away from integer coordinates, where the bilinear surface is smooth.
    coords = np.array([[1.3, 2.6], [4.7, 0.2], [7.45, 5.55]])
    weights = RNG.standard_normal((3, 3))

    def loss(c):
        return jnp.sum(bilinear_sample(IMAGE.astype(np.float32), c)[0] * weights)

    grad = jax.grad(loss)(jnp.asarray(coords, jnp.float32))
    h = 1e-4
    fd = np.zeros_like(coords)
    for idx in np.ndindex(coords.shape):
        plus, minus = coords.copy(), coords.copy()
        plus[idx] += h
        minus[idx] -= h
        f = [np.sum(_scipy(IMAGE, c[:, 1], c[:, 0]) * weights) for c in (plus, minus)]
        fd[idx] = (f[0] - f[1]) / (2 * h)
    np.testing.assert_allclose(grad, fd, rtol=1e-4, atol=1e-4)


def test_gradient_is_zero_along_clamped_axis():
    grad = jax.grad(lambda c: bilinear_sample(IMAGE[..., 0], c)[0].sum())(jnp.array([[-3.0, 2.5]]))
    assert grad[0, 0] == 0 and grad[0, 1] != 0


def test_jit_and_vmap():
    coords = jnp.asarray(RNG.uniform(0, 6, size=(5, 10, 2)), jnp.float32)
    direct, _ = bilinear_sample(IMAGE, coords)
    batched, _ = jax.jit(jax.vmap(lambda c: bilinear_sample(IMAGE, c)))(coords)
    np.testing.assert_allclose(batched, direct, atol=1e-6)


@pytest.mark.parametrize(
    "image, coords, kwargs, match",
    [
        (np.zeros(5), np.zeros((1, 2)), {}, "image"),
        (np.zeros((2, 2, 2, 2)), np.zeros((1, 2)), {}, "image"),
        (np.zeros((3, 3)), np.zeros((1, 3)), {}, "coords"),
        (np.zeros((3, 3)), np.array([[np.nan, 0.0]]), {}, "coords"),
        (np.full((3, 3), np.inf), np.zeros((1, 2)), {}, "image"),
        (np.zeros((3, 3)), np.zeros((1, 2)), {"order": "yx"}, "order"),
    ],
)
def test_bad_input(image, coords, kwargs, match):
    with pytest.raises(ValueError, match=match):
        bilinear_sample(image, coords, **kwargs)
