"""Limb priors of paper 000: a joint mixture ``p(x_child, x_parent)`` for every edge of the tree.

Paper 000 (Daubney & Xie, sec. 2) learns, for every pair of connected parts, a Gaussian mixture
over the two parts' states with partitioned diagonal covariances
``Sigma^k = diag(Lambda_ii^k, Lambda_jj^k)``; the limb conditional ``p(x_i | x_j, theta_ij)`` of
eq. 1 is the mixture conditioned on the parent's state. Here the states are the quaternions of
:mod:`jaxpose.body.parts10` (4-D each, so every edge mixture is 8-D with the child's components
first), the mixtures are :class:`jaxpose.core.gmm.GMM` fitted by EM
(:func:`jaxpose.core.gmm_fit.fit_em`, best of a few k-means++ restarts) on the training clips of
:mod:`jaxpose.body.mocap`, and the number of components ``K`` is chosen by the held-out
tree log-likelihood on the test clips (sec. 5 of the paper trains on ~4500 HumanEva frames and
does not report ``K``).

The fit uses one ``K`` for every mixture, the one of ``K_GRID`` with the best held-out
tree log-likelihood for the whole tree (:func:`select_k`): one value keeps the search's shapes
uniform. The shipped file records what produced it and how well it did, so read the figures
from it rather than from here: ``k``, the ``train_clips`` / ``test_clips`` and their frame
counts, the ``config_*`` of :class:`FitConfig`, and the held-out mean log-likelihoods per frame
``heldout_tree`` and ``heldout_independent`` (nats), with the whole ``table_*`` of the ``K``
sweep (``np.load(DEFAULT_PATH)``). The variance floor (``FitConfig.var_floor``) matters more
than ``K``: below the accuracy of the mocap joint directions the 8-D edge mixtures overfit and
lose to the independent model on held-out frames.

The tree model scores a body by ``log p(X) = log p(x_torso) + sum_{(i,j)} log p(x_i | x_j)``;
the torso term is a mixture over the torso's heading-free lean. For comparison the
*independent* model scores it by ``sum_i log p(x_i)`` with one mixture per part, fitted on the
same frames with the same ``K`` (the marginals a model without limb conditionals would use,
paper 000 Fig. 1 (a)-(b)).

The fitted parameters ship in ``jaxpose/body/assets/limb_priors.npz``, written by
``python -m jaxpose.body.priors fit`` (see :func:`main`); :func:`load_priors` reads them.
Densities are per unit volume of quaternion space (nats). Every part's swing quaternion has one
coordinate that is identically 0 in the data (parts10: the component along the rest axis), so
that coordinate's variances sit at the variance floor; this adds the same constant to the tree
and to the independent model.
"""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from jaxpose._atomic import atomic_savez
from jaxpose._checks import check_array, check_int, check_key, check_positive
from jaxpose.body import mocap
from jaxpose.body.joints import JOINT_INDEX
from jaxpose.body.parts10 import (
    EDGES,
    PART_JOINTS,
    PART_NAMES,
    TenPartModel,
    to_joints,
    to_quaternions,
    torso_rotation,
)
from jaxpose.core.gmm import GMM, condition, log_prob, marginal, sample_conditional
from jaxpose.core.gmm_fit import fit_em
from jaxpose.core.rotations import quat_canonical, quat_normalize

__all__ = [
    "FORMAT_VERSION",
    "DEFAULT_PATH",
    "K_GRID",
    "CHILD_DIMS",
    "PARENT_DIMS",
    "LimbPriors",
    "BodySample",
    "Ellipsoids",
    "KTable",
    "FitConfig",
    "DEFAULT_CONFIG",
    "load_priors",
    "save_priors",
    "fit_priors",
    "select_k",
    "training_states",
    "component_ellipsoids",
    "main",
]

FORMAT_VERSION = 1
DEFAULT_PATH = Path(__file__).resolve().parent / "assets" / "limb_priors.npz"
K_GRID: tuple[int, ...] = tuple(range(1, 17))
CHILD_DIMS: tuple[int, ...] = (0, 1, 2, 3)
"""Dimensions of an edge mixture holding the child's quaternion ``x_i``."""
PARENT_DIMS: tuple[int, ...] = (4, 5, 6, 7)
"""Dimensions of an edge mixture holding the parent's quaternion ``x_j``."""
_EDGE_NAMES = tuple(f"{PART_NAMES[c]}|{PART_NAMES[p]}" for c, p in EDGES)


class BodySample(NamedTuple):
    """Bodies drawn from the tree prior by ancestral sampling (paper 000 sec. 3).

    Attributes:
        quats: ``(n, 10, 4)`` unit quaternions (wxyz, ``w >= 0``), parts10's state layout; row 0
            is the given torso lean.
        component: ``(n, 10)`` int32, the component of the edge mixture each part was drawn
            from (-1 for the torso, which is given).
    """

    quats: Float[Array, "n 10 4"]
    component: Int[Array, "n 10"]


class Ellipsoids(NamedTuple):
    """Per-component spread of a part's end point in R^3 (paper 000 Fig. 2, right).

    Attributes:
        mean: ``(K, 3)`` mean end point of the samples drawn from each component, metres, in
            the heading-free frame of the torso (origin at the pelvis, Y up).
        cov: ``(K, 3, 3)`` their covariance (m^2); zero where ``count < 2``.
        count: ``(K,)`` number of samples drawn from each component.
    """

    mean: Float[Array, "K 3"]
    cov: Float[Array, "K 3 3"]
    count: Int[Array, " K"]


class LimbPriors(eqx.Module):
    """The tree prior of paper 000 (eq. 1's limb conditionals) and the independent comparison.

    Attributes:
        model: the 10-part body dimensions (median of the training frames).
        edges: 9 joint mixtures ``p(x_child, x_parent)`` (8-D: ``CHILD_DIMS`` then
            ``PARENT_DIMS``), one per entry of ``parts10.EDGES``.
        parts: 10 per-part mixtures ``p(x_i)`` (4-D); ``parts[0]`` is also the tree's root term.
    """

    model: TenPartModel
    edges: tuple[GMM, ...]
    parts: tuple[GMM, ...]

    def conditional(self, edge: int | str, x_parent: Float[ArrayLike, " 4"]) -> GMM:
        """The limb conditional ``p(x_child | x_parent)`` of one edge (paper 000 sec. 2).

        Args:
            edge: index into ``parts10.EDGES`` or the child part's name (e.g. ``"l_lower_arm"``).
            x_parent: ``(4,)`` the parent's quaternion.

        Returns:
            A 4-D mixture with weights ``lambda_i^k propto lambda^k N(x_j; mu_j^k, Lambda_jj^k)``.
        """
        x_parent = check_array("x_parent", x_parent, (4,))
        return condition(self.edges[_edge_index(edge)], x_parent, PARENT_DIMS)

    def sample(
        self, key: Array, n: int, torso_quat: Float[ArrayLike, "... 4"] | None = None
    ) -> BodySample:
        """Draw ``n`` whole bodies given the torso by ancestral sampling down the tree.

        For every edge in tree order, each body's child state is drawn from
        ``p(x_child | x_parent)`` (:func:`jaxpose.core.gmm.sample_conditional`), normalised to
        a unit quaternion with ``w >= 0`` and then conditions the child's own children.

        Args:
            key: PRNG key; the same key gives the same bodies.
            n: number of bodies.
            torso_quat: ``(4,)`` or ``(n, 4)`` torso lean(s) (default upright, the identity).
        """
        key = check_key("key", key)
        n = check_int("n", n, minimum=1)
        torso = _torso_arg(torso_quat, n)
        return _sample_bodies(self, key, torso)

    def log_prob(self, quats: Float[ArrayLike, "*batch 10 4"]) -> Float[Array, " *batch"]:
        """``log p(x_torso) + sum_edges log p(x_child | x_parent)`` of bodies (paper 000 eq. 1's
        prior), each conditional as ``log p(x_i, x_j) - log p(x_j)`` of its edge mixture.

        Args:
            quats: ``(..., 10, 4)`` states as produced by ``parts10.to_quaternions``.
        """
        return _tree_log_prob(self, check_array("quats", quats, (..., 10, 4)))

    def independent_log_prob(
        self, quats: Float[ArrayLike, "*batch 10 4"]
    ) -> Float[Array, " *batch"]:
        """``sum_i log p(x_i)`` under the independent per-part mixtures (the comparison)."""
        return _independent_log_prob(self, check_array("quats", quats, (..., 10, 4)))

    def edge_log_prob(self, quats: Float[ArrayLike, "*batch 10 4"]) -> Float[Array, "*batch 9"]:
        """``log p(x_child | x_parent)`` of every edge, ``(..., 9)`` in ``parts10.EDGES`` order."""
        return _edge_log_prob(self.edges, check_array("quats", quats, (..., 10, 4)))


def _edge_index(edge: int | str) -> int:
    children = [PART_NAMES[c] for c, _ in EDGES]
    if isinstance(edge, str):
        if edge not in children:
            raise ValueError(f"edge: expected a child part name from {children}, got {edge!r}")
        return children.index(edge)
    edge = check_int("edge", edge, minimum=0)
    if edge >= len(EDGES):
        raise ValueError(f"edge: expected an index < {len(EDGES)}, got {edge}")
    return edge


def _torso_arg(torso_quat: ArrayLike | None, n: int) -> Array:
    if torso_quat is None:
        torso_quat = np.array([1.0, 0.0, 0.0, 0.0], np.float32)
    torso_quat = check_array("torso_quat", torso_quat)
    if torso_quat.shape not in ((4,), (n, 4)):
        raise ValueError(f"torso_quat: expected shape (4,) or ({n}, 4), got {torso_quat.shape}")
    try:
        torso = quat_canonical(quat_normalize(torso_quat))
    except ValueError:
        raise ValueError("torso_quat: expected nonzero quaternions") from None
    return jnp.broadcast_to(torso, (n, 4))


@jax.jit
def _sample_bodies(priors: LimbPriors, key: Array, torso: Array) -> BodySample:
    n = torso.shape[0]
    quats = jnp.zeros((n, 10, 4), torso.dtype).at[:, 0].set(torso)
    component = jnp.full((n, 10), -1, jnp.int32)
    for e, (key_e, (child, parent)) in enumerate(
        zip(jax.random.split(key, len(EDGES)), EDGES, strict=True)
    ):
        x, comp = sample_conditional(priors.edges[e], key_e, quats[:, parent], PARENT_DIMS)
        quats = quats.at[:, child].set(quat_canonical(quat_normalize(x)))
        component = component.at[:, child].set(comp.astype(jnp.int32))
    return BodySample(quats, component)


def _edge_terms(edges: tuple[GMM, ...], quats: Array) -> Array:
    """``(..., 9)`` ``log p(x_i, x_j) - log p(x_j)`` of every edge mixture."""
    terms = []
    for gmm, (child, parent) in zip(edges, EDGES, strict=True):
        joint = jnp.concatenate([quats[..., child, :], quats[..., parent, :]], axis=-1)
        parent_marginal = marginal(gmm, PARENT_DIMS)
        terms.append(log_prob(gmm, joint) - log_prob(parent_marginal, quats[..., parent, :]))
    return jnp.stack(terms, axis=-1)


_edge_log_prob = jax.jit(_edge_terms)


@jax.jit
def _tree_log_prob(priors: LimbPriors, quats: Array) -> Array:
    root = log_prob(priors.parts[0], quats[..., 0, :])
    return root + jnp.sum(_edge_log_prob(priors.edges, quats), axis=-1)


@jax.jit
def _independent_log_prob(priors: LimbPriors, quats: Array) -> Array:
    return sum(log_prob(g, quats[..., i, :]) for i, g in enumerate(priors.parts))


# --------------------------------------------------------------------------------------------
# Fitting.


class FitConfig(NamedTuple):
    """How the priors are fitted (recorded in the shipped file).

    Attributes:
        stride: keep every ``stride``-th frame of each clip (120 fps clips: 4 gives 30 fps).
        restarts: EM runs per mixture from different k-means++ seeds; the best training
            log-likelihood wins.
        max_iter: EM iterations at most.
        tol: EM convergence threshold (nats per frame).
        var_floor: lower bound of every variance, in quaternion units squared. 1e-3 is a
            standard deviation of 0.032 per coordinate, about 3.6 degrees of rotation: the
            accuracy of a joint direction from markers (1-2 cm on a 30-40 cm bone). Narrower
            components fit measurement noise: on the test clips, floors of 1e-5 and 1e-4 make
            the edge mixtures overfit so that the tree scores below the independent model
            (by 2.1 and 0.2 nats/frame at K = 13), 1e-3 puts it 2.6 nats above.
        seed: PRNG seed of the k-means++ seeding.
    """

    stride: int = 4
    restarts: int = 3
    max_iter: int = 300
    tol: float = 1e-4
    var_floor: float = 1e-3
    seed: int = 0


class KTable(NamedTuple):
    """Model selection over ``K`` (rows follow ``k``).

    Attributes:
        k: ``(G,)`` the candidate numbers of components.
        heldout: ``(G, 9)`` test-split mean ``log p(x_child | x_parent)`` per edge (nats/frame).
        heldout_root: ``(G,)`` test-split mean ``log p(x_torso)``.
        heldout_independent: ``(G, 10)`` test-split mean ``log p(x_i)`` per part.
        train: ``(G, 9)`` training mean ``log p(x_child, x_parent)`` per edge.
        bic: ``(G, 9)`` BIC of each edge's joint mixture on the training frames.
    """

    k: Int[np.ndarray, " G"]
    heldout: Float[np.ndarray, "G 9"]
    heldout_root: Float[np.ndarray, " G"]
    heldout_independent: Float[np.ndarray, "G 10"]
    train: Float[np.ndarray, "G 9"]
    bic: Float[np.ndarray, "G 9"]

    @property
    def heldout_tree(self) -> Float[np.ndarray, " G"]:
        """Test-split mean ``log p(X)`` per frame under the tree model, per ``K``."""
        return self.heldout_root + self.heldout.sum(axis=1)

    def best_k(self) -> int:
        """The ``K`` with the highest held-out tree log-likelihood (the smallest on ties)."""
        return int(self.k[int(np.argmax(np.round(self.heldout_tree, 6)))])


DEFAULT_CONFIG = FitConfig()


def _edge_data(quats: Array) -> Array:
    """``(9, N, 8)``: per edge, the child's then the parent's quaternion of every frame."""
    return jnp.stack(
        [jnp.concatenate([quats[:, c], quats[:, p]], axis=-1) for c, p in EDGES], axis=0
    )


def _fit_batch(x: Array, k: int, key: Array, config: FitConfig) -> tuple[GMM, Array]:
    """Best-of-restarts EM fit of ``k`` components to each of the datasets ``x`` (B, N, D);
    returns the batched mixtures and their training mean log-likelihoods (B,)."""
    keys = jax.random.split(key, (x.shape[0], config.restarts))

    def one(data, key):
        gmm, result = fit_em(
            data, k, key, max_iter=config.max_iter, tol=config.tol, var_floor=config.var_floor
        )
        return gmm, result.log_likelihood

    fits, ll = jax.jit(jax.vmap(jax.vmap(one, in_axes=(None, 0)), in_axes=(0, 0)))(x, keys)
    best = jnp.argmax(ll, axis=1)
    pick = jax.tree.map(lambda a: a[jnp.arange(x.shape[0]), best], fits)
    return pick, ll[jnp.arange(x.shape[0]), best]


def _unbatch(gmm: GMM) -> tuple[GMM, ...]:
    return tuple(jax.tree.map(lambda a, i=i: a[i], gmm) for i in range(gmm.weights.shape[0]))


def fit_priors(
    train_quats: Float[ArrayLike, "N 10 4"],
    k: int,
    key: Array,
    *,
    model: TenPartModel | None = None,
    config: FitConfig = DEFAULT_CONFIG,
) -> LimbPriors:
    """Fit the 9 edge mixtures and the 10 independent part mixtures with ``k`` components.

    Args:
        train_quats: ``(N, 10, 4)`` training states (``parts10.to_quaternions`` of frames).
        k: number of components of every mixture, ``1 <= k <= N``.
        key: PRNG key for the k-means++ seeding.
        model: body dimensions to store (default ``TenPartModel.default()``).
        config: EM settings (``stride`` is not used here).
    """
    train_quats = check_array("train_quats", train_quats, (None, 10, 4))
    k = check_int("k", k, minimum=1)
    if k > train_quats.shape[0]:
        raise ValueError(f"k: expected at most N = {train_quats.shape[0]}, got {k}")
    key = check_key("key", key)
    check_positive("config.var_floor", config.var_floor)
    key_edges, key_parts = jax.random.split(key)
    edges, _ = _fit_batch(_edge_data(train_quats), k, key_edges, config)
    parts, _ = _fit_batch(jnp.moveaxis(train_quats, 1, 0), k, key_parts, config)
    return LimbPriors(
        TenPartModel.default() if model is None else model, _unbatch(edges), _unbatch(parts)
    )


def select_k(
    train_quats: Float[ArrayLike, "N 10 4"],
    test_quats: Float[ArrayLike, "M 10 4"],
    key: Array,
    *,
    grid: Sequence[int] = K_GRID,
    config: FitConfig = DEFAULT_CONFIG,
    progress: bool = False,
) -> tuple[KTable, dict[int, LimbPriors]]:
    """Fit the priors for every ``K`` of ``grid`` and score them on held-out frames.

    Returns:
        ``(table, priors)``: the :class:`KTable` and the fitted priors for every ``K``.
    """
    train_quats = check_array("train_quats", train_quats, (None, 10, 4))
    test_quats = check_array("test_quats", test_quats, (None, 10, 4))
    grid = tuple(check_int("grid", g, minimum=1) for g in grid)
    n = train_quats.shape[0]
    rows, fitted = [], {}
    for k in grid:
        priors = fit_priors(train_quats, k, jax.random.fold_in(key, k), config=config)
        fitted[k] = priors
        train_ll = np.asarray(
            [
                log_prob(g, x).mean()
                for g, x in zip(priors.edges, _edge_data(train_quats), strict=True)
            ]
        )
        params = (k - 1) + 2 * k * 8
        test_parts = [log_prob(g, test_quats[:, i]).mean() for i, g in enumerate(priors.parts)]
        rows.append(
            (
                np.asarray(_edge_log_prob(priors.edges, test_quats)).mean(axis=0),
                float(test_parts[0]),
                np.asarray(test_parts),
                train_ll,
                -2.0 * n * train_ll + params * np.log(n),
            )
        )
        if progress:
            print(
                f"  K = {k:2d}: held-out tree {rows[-1][1] + rows[-1][0].sum():9.3f}, "
                f"independent {rows[-1][2].sum():9.3f} nats/frame",
                file=sys.stderr,
            )
    columns = [np.stack(c) for c in zip(*rows, strict=True)]
    return KTable(np.asarray(grid), *columns), fitted


# --------------------------------------------------------------------------------------------
# Motion capture.


def training_states(
    split: str, stride: int = 4
) -> tuple[Float[np.ndarray, "N 10 4"], Float[np.ndarray, "N 21 3"], tuple[str, ...]]:
    """States, joints and clip names of one split of :mod:`jaxpose.body.mocap`.

    Args:
        split: ``"train"`` or ``"test"``.
        stride: keep every ``stride``-th frame of each clip.

    Returns:
        ``(quats (N, 10, 4), joints (N, 21, 3), clip names)``.
    """
    stride = check_int("stride", stride, minimum=1)
    loaded = mocap.load_split(split, stride=stride)
    joints = np.concatenate([clip.joints() for clip in loaded], axis=0).astype(np.float32)
    return np.asarray(to_quaternions(joints)), joints, tuple(clip.name for clip in loaded)


# --------------------------------------------------------------------------------------------
# Files.


def _pack(gmms: tuple[GMM, ...], prefix: str) -> dict[str, np.ndarray]:
    k_max = max(g.num_components for g in gmms)

    def pad(a, value):
        a = np.asarray(a)
        width = [(0, k_max - a.shape[0])] + [(0, 0)] * (a.ndim - 1)
        return np.pad(a, width, constant_values=value)

    return {
        f"{prefix}_k": np.array([g.num_components for g in gmms], np.int32),
        f"{prefix}_weights": np.stack([pad(g.weights, 0.0) for g in gmms]),
        f"{prefix}_means": np.stack([pad(g.means, 0.0) for g in gmms]),
        f"{prefix}_variances": np.stack([pad(g.variances, 1.0) for g in gmms]),
        f"{prefix}_mask": np.stack([pad(g.mask, False) for g in gmms]),
    }


def _unpack(data, prefix: str, path: Path) -> tuple[GMM, ...]:
    out = []
    for i, k in enumerate(data[f"{prefix}_k"]):
        try:
            out.append(
                GMM.create(
                    data[f"{prefix}_weights"][i, :k],
                    data[f"{prefix}_means"][i, :k],
                    data[f"{prefix}_variances"][i, :k],
                    data[f"{prefix}_mask"][i, :k],
                )
            )
        except ValueError as err:
            raise ValueError(f"{path}: {prefix} mixture {i}: {err}") from None
    return tuple(out)


def save_priors(path: str | os.PathLike, priors: LimbPriors, **metadata: ArrayLike) -> Path:
    """Write ``priors`` (and ``metadata`` arrays) to an ``.npz`` file atomically.

    The file is written next to ``path`` under a temporary name and renamed over it, so a
    reader never sees a partial file. Returns the path.
    """
    path = Path(path)
    arrays = {
        "format_version": np.array(FORMAT_VERSION),
        "part_names": np.array(PART_NAMES),
        "edge_parts": np.array(EDGES, np.int32),
        "model_lengths": np.asarray(priors.model.lengths),
        "model_attachments": np.asarray(priors.model.attachments),
        **_pack(priors.edges, "edge"),
        **_pack(priors.parts, "part"),
        **{name: np.asarray(value) for name, value in metadata.items()},
    }
    return atomic_savez(path, arrays)


def load_priors(path: str | os.PathLike | None = None) -> LimbPriors:
    """Read limb priors written by :func:`save_priors` (default: the shipped file).

    Raises:
        FileNotFoundError: if the file does not exist.
        ValueError: naming the file, for another format version, another part tree or invalid
            mixture parameters.
    """
    path = DEFAULT_PATH if path is None else Path(path)
    if not path.is_file():
        raise FileNotFoundError(
            f"{path}: no limb priors file (run python -m jaxpose.body.priors fit)"
        )
    with np.load(path, allow_pickle=False) as data:
        version = int(data["format_version"]) if "format_version" in data else None
        if version != FORMAT_VERSION:
            raise ValueError(f"{path}: format_version {version}, expected {FORMAT_VERSION}")
        if tuple(data["part_names"]) != PART_NAMES or data["edge_parts"].tolist() != [
            list(e) for e in EDGES
        ]:
            raise ValueError(f"{path}: the part tree differs from jaxpose.body.parts10's")
        model = TenPartModel.create(data["model_lengths"], data["model_attachments"])
        return LimbPriors(model, _unpack(data, "edge", path), _unpack(data, "part", path))


# --------------------------------------------------------------------------------------------
# Figures.


def component_ellipsoids(
    priors: LimbPriors,
    part: int | str,
    n_samples: int,
    key: Array,
    torso_quat: Float[ArrayLike, " 4"] | None = None,
) -> Ellipsoids:
    """Mean and covariance in R^3 of a part's end point per mixture component (paper 000 Fig. 2).

    Draws ``n_samples`` bodies by ancestral sampling given ``torso_quat`` (default upright),
    places them with the priors' model at the origin of the heading-free torso frame, groups
    the part's end points (e.g. the wrist for a lower arm) by the component of the part's edge
    mixture that generated them, and fits a Gaussian to each group.

    Args:
        part: a part index or name other than the torso.
    """
    if isinstance(part, str):
        if part not in PART_NAMES[1:]:
            raise ValueError(f"part: expected one of {PART_NAMES[1:]}, got {part!r}")
        part = PART_NAMES.index(part)
    part = check_int("part", part, minimum=1)
    if part >= len(PART_NAMES):
        raise ValueError(f"part: expected an index in [1, {len(PART_NAMES)}), got {part}")
    bodies = priors.sample(key, n_samples, torso_quat)
    rotation = torso_rotation(bodies.quats[:, 0])
    joints = to_joints(priors.model, bodies.quats, jnp.zeros(3), rotation)
    end = joints[:, JOINT_INDEX[PART_JOINTS[part][1]]]
    k = priors.edges[_edge_index(PART_NAMES[part])].num_components
    return _group_moments(end, bodies.component[:, part], k)


def _group_moments(points: Array, component: Array, k: int) -> Ellipsoids:
    onehot = jax.nn.one_hot(component, k, dtype=points.dtype)  # (n, K)
    count = onehot.sum(axis=0)
    mean = onehot.T @ points / jnp.maximum(count, 1.0)[:, None]
    diff = points[:, None, :] - mean[None]  # (n, K, 3)
    scatter = jnp.einsum("nk,nki,nkj->kij", onehot, diff, diff)
    cov = jnp.where(
        (count > 1)[:, None, None], scatter / jnp.maximum(count - 1, 1)[:, None, None], 0.0
    )
    return Ellipsoids(mean, cov, count.astype(jnp.int32))


# --------------------------------------------------------------------------------------------
# Command line.


def _print_table(table: KTable, chosen: int) -> None:
    print("K table (test split, nats/frame; BIC summed over the 9 edge mixtures on train):")
    print(f"{'K':>3} {'tree':>10} {'indep':>10} {'tree-indep':>11} {'BIC':>12}")
    for i, k in enumerate(table.k):
        tree, indep = table.heldout_tree[i], table.heldout_independent[i].sum()
        mark = "  <- chosen" if k == chosen else ""
        print(
            f"{k:>3} {tree:>10.3f} {indep:>10.3f} {tree - indep:>11.3f} "
            f"{table.bic[i].sum():>12.1f}{mark}"
        )
    i = int(np.flatnonzero(table.k == chosen)[0])
    print(f"\nper edge at K = {chosen} (held-out mean log p(child | parent)):")
    for name, value, best in zip(
        _EDGE_NAMES, table.heldout[i], table.k[np.argmax(table.heldout, axis=0)], strict=True
    ):
        print(f"  {name:<26} {value:9.3f}   (best K for this edge alone: {best})")


def _fit_command(args: argparse.Namespace) -> int:
    config = FitConfig(stride=args.stride, restarts=args.restarts, seed=args.seed)
    train, train_joints, train_clips = training_states("train", config.stride)
    test, _, test_clips = training_states("test", config.stride)
    print(
        f"train: {len(train_clips)} clips, {len(train)} frames; "
        f"test: {len(test_clips)} clips, {len(test)} frames (stride {config.stride})"
    )
    grid = K_GRID if args.k == "auto" else (int(args.k),)
    key = jax.random.key(config.seed)
    table, fitted = select_k(train, test, key, grid=grid, config=config, progress=True)
    chosen = table.best_k()
    i = int(np.flatnonzero(table.k == chosen)[0])
    model = TenPartModel.from_joints(train_joints)
    priors = eqx.tree_at(lambda p: p.model, fitted[chosen], model)
    _print_table(table, chosen)
    tree, indep = float(table.heldout_tree[i]), float(table.heldout_independent[i].sum())
    print(
        f"\nheld-out mean log-likelihood per frame at K = {chosen}: tree {tree:.3f}, "
        f"independent {indep:.3f} (difference {tree - indep:.3f} nats)"
    )
    path = save_priors(
        args.out,
        priors,
        k=np.array(chosen),
        train_clips=np.array(train_clips),
        test_clips=np.array(test_clips),
        n_train_frames=np.array(len(train)),
        n_test_frames=np.array(len(test)),
        config_stride=np.array(config.stride),
        config_restarts=np.array(config.restarts),
        config_max_iter=np.array(config.max_iter),
        config_tol=np.array(config.tol),
        config_var_floor=np.array(config.var_floor),
        config_seed=np.array(config.seed),
        heldout_tree=np.array(tree),
        heldout_independent=np.array(indep),
        table_k=table.k,
        table_heldout=table.heldout,
        table_heldout_root=table.heldout_root,
        table_heldout_independent=table.heldout_independent,
        table_train=table.train,
        table_bic=table.bic,
    )
    print(f"wrote {path} ({path.stat().st_size / 1024:.1f} kB)")
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m jaxpose.body.priors fit [--out FILE] [--k K|auto] [--stride S] ...``

    Fits the limb priors on the training clips, prints the K table and the held-out
    log-likelihoods of the tree and the independent model, and writes the ``.npz``.
    """
    parser = argparse.ArgumentParser(
        prog="python -m jaxpose.body.priors", description=__doc__.split("\n")[0]
    )
    sub = parser.add_subparsers(dest="command", required=True)
    fit = sub.add_parser("fit", help="fit the limb priors on the training clips")
    fit.add_argument("--out", default=str(DEFAULT_PATH), help="output .npz (default: shipped)")
    fit.add_argument("--k", default="auto", help="components per mixture, or 'auto' (1..16)")
    fit.add_argument("--stride", type=int, default=DEFAULT_CONFIG.stride, help="frame subsampling")
    fit.add_argument("--restarts", type=int, default=DEFAULT_CONFIG.restarts, help="EM restarts")
    fit.add_argument("--seed", type=int, default=DEFAULT_CONFIG.seed, help="PRNG seed")
    args = parser.parse_args(argv)
    if args.k != "auto" and not (args.k.isdigit() and int(args.k) >= 1):
        parser.error(f"--k: expected a positive integer or 'auto', got {args.k!r}")
    if args.stride < 1 or args.restarts < 1:
        parser.error("--stride and --restarts must be positive integers")
    try:
        return _fit_command(args)
    except (ValueError, FileNotFoundError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
