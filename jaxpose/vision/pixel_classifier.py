"""Blocks-versus-hands pixel classifier (paper 003, sec. 5.2.2, "Pixel-level classification").

The model is the latent-variable mixture of eq. 8,
``P(I) = prod_x sum_i sum_j P(c_i) P(d_j | c_i) P(I(x) | d_j)``, with ``M`` unit-covariance
Gaussian components ``d_j`` shared by the two classes ``c_0`` (blocks) and ``c_1`` (hands):

* the component means are the centres of a minibatch k-means (Sculley 2010, the paper's
  ref. [18]) trained on the proxy set: foreground pixels of hand-free keyframes plus those of
  frames that contain hands;
* ``P(d_j | c_i)`` are the (additively smoothed) histograms of nearest components of each
  class's pixels; ``P(c_0) = P(c_1) = 0.5`` by construction of the proxy set;
* a pixel is assigned to its nearest component, and the component to its most probable class
  ``argmax_i P(c_i) P(d_j | c_i)``.

Pixels go to the background instead when their HSV saturation is below ``min_saturation``
(:data:`DEFAULT_MIN_SATURATION`) or they are not foreground (the depth threshold,
:func:`jaxpose.vision.plane.foreground_mask`). Colours are RGB in ``[0, 1]`` (uint8 images are
divided by 255). Label codes: :data:`BACKGROUND` = 0, :data:`BLOCKS` = 1, :data:`HANDS` = 2.
"""

from __future__ import annotations

import os
from functools import partial
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxpose._atomic import atomic_savez
from jaxpose._checks import (
    check_array,
    check_int,
    check_key,
    check_nonnegative,
    check_probability,
    check_rng,
    host_values,
)
from jaxpose.core.gmm_fit import kmeans_plus_plus

__all__ = [
    "BACKGROUND",
    "BLOCKS",
    "HANDS",
    "DEFAULT_MIN_SATURATION",
    "N_COMPONENTS",
    "KMeansResult",
    "minibatch_kmeans",
    "PixelClassifier",
    "unit_rgb",
    "saturation",
    "proxy_pixels",
    "classify_pixels",
]

BACKGROUND, BLOCKS, HANDS = 0, 1, 2
N_COMPONENTS = 32  # M, sec. 5.3.1
DEFAULT_MIN_SATURATION = 0.15
"""HSV saturation ``(max - min) / max`` below which a pixel is background. The blocks are
maximally saturated (S = 1) and skin tones lie around S = 0.25-0.6, while the grey, white and
black of a table, shadows and specular highlights fall below 0.15."""

_FORMAT_VERSION = 1
_CHUNK = 8192  # rows per vectorised chunk when assigning many pixels to components


class KMeansResult(NamedTuple):
    """Result of :func:`minibatch_kmeans`.

    Attributes:
        centres: ``(M, D)`` cluster centres.
        counts: ``(M,)`` samples assigned to each centre over all minibatches (Sculley's
            per-centre counts ``v``; the learning rate of a centre is ``1 / v``).
        inertia: sum over all rows of ``x`` of the squared distance to the nearest centre.
    """

    centres: Float[Array, "M D"]
    counts: Float[Array, " M"]
    inertia: Float[Array, ""]


def _assign(x: Array, centres: Array) -> tuple[Array, Array]:
    """Nearest centre (int32) and squared distance of every row of ``x`` ``(N, D)``."""

    def one(row):
        d2 = jnp.sum((centres - row) ** 2, axis=-1)
        return jnp.argmin(d2).astype(jnp.int32), jnp.min(d2)

    return jax.lax.map(one, x, batch_size=_CHUNK)


_assign_jit = jax.jit(_assign)


@partial(jax.jit, static_argnames=("batch_size", "n_steps"))
def _minibatch_kmeans(x, init, key, batch_size: int, n_steps: int) -> KMeansResult:
    """Sculley's minibatch k-means: per step, draw a minibatch, assign it, and move every
    centre to the running mean of all samples ever assigned to it (learning rate 1/v)."""
    k = init.shape[0]

    def step(carry, key):
        centres, counts = carry
        batch = x[jax.random.randint(key, (batch_size,), 0, x.shape[0])]
        d2 = jnp.sum((batch[:, None, :] - centres[None]) ** 2, axis=-1)
        onehot = jax.nn.one_hot(jnp.argmin(d2, axis=-1), k, dtype=x.dtype)  # (B, M)
        n_new = onehot.sum(axis=0)
        total = counts + n_new
        moved = (counts[:, None] * centres + onehot.T @ batch) / jnp.maximum(total, 1)[:, None]
        centres = jnp.where((n_new > 0)[:, None], moved, centres)
        return (centres, total), None

    carry = (init, jnp.zeros((k,), x.dtype))
    centres, counts = jax.lax.scan(step, carry, jax.random.split(key, n_steps))[0]
    return KMeansResult(centres, counts, jnp.sum(_assign(x, centres)[1]))


def minibatch_kmeans(
    x: Float[ArrayLike, "N D"],
    k: int,
    key: Array,
    *,
    batch_size: int = 1024,
    n_steps: int = 300,
    init_size: int | None = None,
) -> KMeansResult:
    """Minibatch k-means (Sculley, "Web-scale k-means clustering", 2010).

    Initialisation: k-means++ (:func:`jaxpose.core.gmm_fit.kmeans_plus_plus`) on a random
    subset of ``init_size`` rows (default ``3 * batch_size``, as scikit-learn's
    ``MiniBatchKMeans``). Then ``n_steps`` minibatches of ``batch_size`` rows drawn with
    replacement, each assigned to its nearest centres, which move to the running mean of all
    the samples they have received. A centre that never receives a sample keeps its seed.
    Compiles once per ``(N, D, k, batch_size, n_steps)``.

    Args:
        x: ``(N, D)`` finite data.
        k: number of centres, ``1 <= k <= min(N, init_size)``.
        key: PRNG key (seeding subset, k-means++, minibatches).
        batch_size, n_steps: minibatch size and number of minibatches (>= 1).
        init_size: rows used for the k-means++ seeding (>= k).
    """
    x = check_array("x", x, (None, None))
    k = check_int("k", k, minimum=1)
    batch_size = check_int("batch_size", batch_size, minimum=1)
    n_steps = check_int("n_steps", n_steps, minimum=1)
    init_size = 3 * batch_size if init_size is None else check_int("init_size", init_size)
    init_size = min(init_size, x.shape[0])
    if k > init_size:
        raise ValueError(f"k: expected at most {init_size} centres (rows for seeding), got {k}")
    key = check_key("key", key)
    k_subset, k_seed, k_run = jax.random.split(key, 3)
    subset = x[jax.random.choice(k_subset, x.shape[0], (init_size,), replace=False)]
    init = kmeans_plus_plus(subset, k, k_seed)
    return _minibatch_kmeans(x, init, k_run, batch_size, n_steps)


class PixelClassifier(eqx.Module):
    """Fitted eq.-8 classifier (a pytree; build it with :meth:`fit`).

    Attributes:
        means: ``(M, 3)`` component means ``d_j``, RGB in ``[0, 1]``.
        counts: ``(2, M)`` proxy-set pixels nearest to each component; row 0 blocks
            (keyframes, ``c_0``), row 1 hands (``c_1``).
        smoothing: additive (Laplace) pseudo-count per component, >= 0.
        prior_hands: ``P(c_1)``; ``P(c_0) = 1 - P(c_1)`` (0.5 in the paper).
    """

    means: Float[Array, "M 3"]
    counts: Float[Array, "2 M"]
    smoothing: Float[Array, ""]
    prior_hands: Float[Array, ""]

    def __init__(self, means: ArrayLike, counts: ArrayLike, smoothing=1.0, prior_hands=0.5):
        """Validate the parameters (see the attributes)."""
        dims: dict[str, int] = {}
        self.means = check_array("means", means, ("M", 3), dims=dims)
        self.counts = check_array("counts", counts, (2, "M"), dims=dims, nonnegative=True)
        check_nonnegative("smoothing", smoothing)
        check_probability("prior_hands", prior_hands)
        counts_np = host_values(self.counts)
        if smoothing == 0 and counts_np is not None and np.any(counts_np.sum(axis=1) == 0):
            raise ValueError("counts: a class has no pixels; use smoothing > 0")
        self.smoothing = jnp.asarray(smoothing, self.means.dtype)
        self.prior_hands = jnp.asarray(prior_hands, self.means.dtype)

    @staticmethod
    def fit(
        block_pixels: Float[ArrayLike, "N0 3"],
        hand_pixels: Float[ArrayLike, "N1 3"],
        key: Array,
        *,
        n_components: int = N_COMPONENTS,
        smoothing: float = 1.0,
        prior_hands: float = 0.5,
        batch_size: int = 1024,
        n_steps: int = 300,
    ) -> PixelClassifier:
        """Fit on the proxy set of sec. 5.2.2 (see :func:`proxy_pixels`).

        Minibatch k-means with ``n_components`` centres on the union of both pixel sets, then
        each class's histogram of nearest components. The two sets should be of similar size:
        the prior 0.5 encodes "half the proxy set has hands".

        Args:
            block_pixels: ``(N0, 3)`` RGB in ``[0, 1]`` from hand-free keyframes.
            hand_pixels: ``(N1, 3)`` RGB in ``[0, 1]`` from frames with hands.
            key: PRNG key for the k-means.
            n_components: ``M`` (32 in the paper).
            smoothing: Laplace pseudo-count added to every histogram bin.
            prior_hands: ``P(c_1)``.
            batch_size, n_steps: see :func:`minibatch_kmeans`.
        """
        block_pixels = check_array(
            "block_pixels", unit_rgb("block_pixels", block_pixels), (None, 3)
        )
        hand_pixels = check_array("hand_pixels", unit_rgb("hand_pixels", hand_pixels), (None, 3))
        x = jnp.concatenate([block_pixels, hand_pixels])
        n_components = check_int("n_components", n_components, minimum=1)
        if n_components > x.shape[0]:
            raise ValueError(
                f"n_components: expected at most {x.shape[0]} (proxy pixels), got {n_components}"
            )
        km = minibatch_kmeans(x, n_components, key, batch_size=batch_size, n_steps=n_steps)
        nearest = _assign_jit(x, km.centres)[0]
        is_hand = jnp.arange(x.shape[0]) >= block_pixels.shape[0]
        counts = jnp.zeros((2, n_components), x.dtype).at[is_hand.astype(jnp.int32), nearest].add(1)
        return PixelClassifier(km.centres, counts, smoothing, prior_hands)

    @property
    def n_components(self) -> int:
        """``M``."""
        return self.means.shape[0]

    def log_likelihood(self) -> Float[Array, "2 M"]:
        """``log P(d_j | c_i) = log((n_ij + a) / (sum_j n_ij + M a))``, rows (blocks, hands)."""
        smoothed = self.counts + self.smoothing
        return jnp.log(smoothed) - jnp.log(jnp.sum(smoothed, axis=1, keepdims=True))

    def log_prior(self) -> Float[Array, " 2"]:
        """``(log P(c_0), log P(c_1))``."""
        return jnp.log(jnp.stack([1.0 - self.prior_hands, self.prior_hands]))

    def component_labels(self) -> Int[Array, " M"]:
        """Label of each component, :data:`BLOCKS` or :data:`HANDS`: the class maximising
        ``P(c_i) P(d_j | c_i)`` (ties go to blocks)."""
        score = self.log_prior()[:, None] + self.log_likelihood()
        return jnp.where(score[1] > score[0], HANDS, BLOCKS).astype(jnp.int32)

    def predict(self, pixels: Float[ArrayLike, "... 3"]) -> Int[Array, " ..."]:
        """:data:`BLOCKS` or :data:`HANDS` for each pixel ``(..., 3)`` (RGB in ``[0, 1]`` or
        uint8): the label of its nearest component."""
        pixels = unit_rgb("pixels", pixels)
        flat = pixels.reshape(-1, 3)
        return self.component_labels()[_assign_jit(flat, self.means)[0]].reshape(pixels.shape[:-1])

    def save(self, path: str | os.PathLike) -> Path:
        """Write to an ``.npz`` file atomically (temporary sibling, then rename); returns it."""
        path = Path(path)
        arrays = {
            "format_version": np.array(_FORMAT_VERSION),
            "means": np.asarray(self.means),
            "counts": np.asarray(self.counts),
            "smoothing": np.asarray(self.smoothing),
            "prior_hands": np.asarray(self.prior_hands),
        }
        return atomic_savez(path, arrays, compressed=False)

    @staticmethod
    def load(path: str | os.PathLike) -> PixelClassifier:
        """Read a file written by :meth:`save`.

        Raises:
            FileNotFoundError: the file does not exist.
            ValueError: naming the file, if it is not a classifier file of this version.
        """
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no pixel classifier file")
        try:
            with np.load(path, allow_pickle=False) as data:
                fields = {k: data[k] for k in data.files}
        except Exception as err:
            raise ValueError(f"{path}: not a readable .npz file ({err})") from None
        version = fields.get("format_version")
        if version is None or int(version) != _FORMAT_VERSION:
            raise ValueError(f"{path}: format_version {version}, expected {_FORMAT_VERSION}")
        try:
            return PixelClassifier(
                fields["means"],
                fields["counts"],
                float(fields["smoothing"]),
                float(fields["prior_hands"]),
            )
        except (KeyError, ValueError) as err:
            raise ValueError(f"{path}: {err}") from None


def unit_rgb(name: str, rgb: Any) -> Float[Array, "... 3"]:
    """``(..., 3)`` colours as float32 in ``[0, 1]``: uint8 is divided by 255, floats must
    already lie in ``[0, 1]``."""
    is_uint8 = getattr(rgb, "dtype", None) == np.uint8
    rgb = check_array(name, rgb, (..., 3))
    if is_uint8:
        return rgb / 255.0
    values = host_values(rgb)
    if values is not None and (values.min() < 0 or values.max() > 1):
        raise ValueError(
            f"{name}: expected RGB in [0, 1] (or uint8), got range [{values.min()}, {values.max()}]"
        )
    return rgb


def saturation(rgb: ArrayLike) -> Float[np.ndarray, "H W"]:
    """HSV saturation ``(max - min) / max`` (0 for black) of an ``(H, W, 3)`` RGB image, in
    ``[0, 1]``, computed by ``cv2.cvtColor(..., COLOR_RGB2HSV)``."""
    rgb = np.asarray(unit_rgb("rgb", rgb), np.float32)
    check_array("rgb", rgb, (None, None, 3))
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)[..., 1]


def _pixel_mask(rgb: np.ndarray, foreground: np.ndarray, min_saturation: float) -> np.ndarray:
    return foreground & (saturation(rgb) >= min_saturation)


def _image_args(rgb: Any, foreground: Any, batch: bool) -> tuple[np.ndarray, np.ndarray]:
    lead = (None,) if batch else ()
    dims: dict[str, int] = {}
    rgb = np.asarray(unit_rgb("rgb", rgb), np.float32)
    check_array("rgb", rgb, (*lead, "H", "W", 3), dims=dims)
    foreground = np.asarray(
        check_array("foreground", foreground, (*lead, "H", "W"), dims=dims, dtype="bool")
    )
    if batch and rgb.shape[0] != foreground.shape[0]:
        raise ValueError(
            f"foreground: expected {rgb.shape[0]} masks (one per frame), got {foreground.shape[0]}"
        )
    return rgb, foreground


def proxy_pixels(
    rgb_frames: ArrayLike,
    foreground: ArrayLike,
    *,
    min_saturation: float = DEFAULT_MIN_SATURATION,
    max_pixels: int = 200_000,
    rng: np.random.Generator | int = 0,
) -> Float[np.ndarray, "N 3"]:
    """One class's proxy-set pixels (sec. 5.2.2): the foreground pixels of ``F`` frames that
    pass the saturation threshold, uniformly subsampled to at most ``max_pixels``.

    Args:
        rgb_frames: ``(F, H, W, 3)`` RGB frames (uint8 or float in ``[0, 1]``).
        foreground: ``(F, H, W)`` bool foreground masks (plane removal + left mask).
        min_saturation: see :data:`DEFAULT_MIN_SATURATION`.
        max_pixels: cap on the number of returned pixels (>= 1).
        rng: numpy Generator or integer seed for the subsampling.

    Returns:
        ``(N, 3)`` float32 RGB in ``[0, 1]``.
    """
    rgb, fg = _image_args(rgb_frames, foreground, batch=True)
    check_probability("min_saturation", min_saturation)
    max_pixels = check_int("max_pixels", max_pixels, minimum=1)
    rng = check_rng("rng", rng)
    keep = np.stack([_pixel_mask(im, m, min_saturation) for im, m in zip(rgb, fg, strict=True)])
    pixels = rgb[keep]
    if pixels.shape[0] == 0:
        raise ValueError("foreground: no foreground pixel passes the saturation threshold")
    if pixels.shape[0] > max_pixels:
        pixels = pixels[rng.choice(pixels.shape[0], max_pixels, replace=False)]
    return pixels


def classify_pixels(
    classifier: PixelClassifier,
    rgb: ArrayLike,
    foreground: Bool[ArrayLike, "H W"],
    *,
    min_saturation: float = DEFAULT_MIN_SATURATION,
) -> Int[np.ndarray, "H W"]:
    """Label image of one frame: :data:`BACKGROUND` where ``foreground`` is False or the
    saturation is below ``min_saturation``, else the classifier's :data:`BLOCKS` /
    :data:`HANDS` (sec. 5.2.2).

    Args:
        classifier: a fitted :class:`PixelClassifier`.
        rgb: ``(H, W, 3)`` RGB (uint8 or float in ``[0, 1]``).
        foreground: ``(H, W)`` bool, e.g. ``mask_left_region(foreground_mask(...), f)``.
        min_saturation: in ``[0, 1]``.

    Returns:
        ``(H, W)`` int8 labels.
    """
    if not isinstance(classifier, PixelClassifier):
        raise ValueError(f"classifier: expected a PixelClassifier, got {type(classifier).__name__}")
    rgb, fg = _image_args(rgb, foreground, batch=False)
    check_probability("min_saturation", min_saturation)
    # Predict the whole frame (one compiled shape per image size), then mask.
    predicted = np.asarray(classifier.predict(rgb), np.int8)
    return np.where(_pixel_mask(rgb, fg, min_saturation), predicted, np.int8(BACKGROUND))
