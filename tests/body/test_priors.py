"""Limb priors of paper 000: the shipped file, held-out likelihoods, ancestral samples, refits."""

import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy import stats
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp

from jaxpose.body import priors as priors_module
from jaxpose.body.joints import JOINT_INDEX
from jaxpose.body.parts10 import EDGES, PART_JOINTS, to_joints, torso_rotation
from jaxpose.body.priors import (
    CHILD_DIMS,
    DEFAULT_PATH,
    PARENT_DIMS,
    FitConfig,
    LimbPriors,
    component_ellipsoids,
    fit_priors,
    load_priors,
    main,
    save_priors,
    select_k,
    training_states,
)
from jaxpose.core.gmm import GMM, log_prob

# AAOS normal active ranges (jaxpose.body.kinematic_tree.RANGE_OF_MOTION_DEG): elbow flexion
# 0-150 deg, knee flexion 0-135 deg.
ELBOW_MAX, KNEE_MAX = 150.0, 135.0
N = 8000  # bodies per draw (one compiled shape for all the sampling tests)


@pytest.fixture(scope="module")
def shipped():
    return load_priors()


@pytest.fixture(scope="module")
def shipped_file():
    with np.load(DEFAULT_PATH) as data:
        return {name: data[name] for name in data.files}


@pytest.fixture(scope="module")
def test_split(shipped_file):
    quats, joints, names = training_states("test", int(shipped_file["config_stride"]))
    return quats, joints, names


def _bend(joints, a, b, c):
    """Angle (degrees) between segments a->b and b->c of (n, 21, 3) joints."""
    u = joints[:, JOINT_INDEX[b]] - joints[:, JOINT_INDEX[a]]
    v = joints[:, JOINT_INDEX[c]] - joints[:, JOINT_INDEX[b]]
    cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _two_mode_bodies(seed, n):
    """Synthetic states with two equally likely modes that every part shares (paper 000 Fig. 1:
    the child's mode follows its parent's)."""
    rng = np.random.default_rng(seed)
    mode = rng.integers(0, 2, size=n)
    centres = np.array([[0.9, 0.3, -0.2, 0.2], [0.8, -0.4, 0.3, 0.1]])
    quats = centres[mode][:, None] + rng.normal(scale=0.05, size=(n, 10, 4))
    quats /= np.linalg.norm(quats, axis=-1, keepdims=True)
    return quats.astype(np.float32)


def test_shipped_file_is_valid(shipped, shipped_file):
    assert int(shipped_file["format_version"]) == priors_module.FORMAT_VERSION
    assert DEFAULT_PATH.stat().st_size < 200_000
    k = int(shipped_file["k"])
    assert len(shipped.edges) == 9 and len(shipped.parts) == 10
    for gmm, dim in [(g, 8) for g in shipped.edges] + [(g, 4) for g in shipped.parts]:
        assert gmm.means.shape == (k, dim) and gmm.variances.shape == (k, dim)
        np.testing.assert_allclose(np.sum(gmm.weights), 1.0, atol=1e-5)
        assert np.all(np.asarray(gmm.variances) > 0) and np.all(np.asarray(gmm.weights) >= 0)
    lengths = np.asarray(shipped.model.lengths)
    assert np.all((lengths > 0.1) & (lengths < 0.7))
    assert set(shipped_file["train_clips"]).isdisjoint(shipped_file["test_clips"])
    # The chosen K is the best of the table, as the command claims.
    table_tree = shipped_file["table_heldout_root"] + shipped_file["table_heldout"].sum(1)
    assert shipped_file["table_k"][np.argmax(table_tree)] == k


@pytest.mark.requires_data
def test_heldout_frames_prefer_the_tree_model(shipped, shipped_file, test_split):
    quats, _, names = test_split
    assert tuple(names) == tuple(shipped_file["test_clips"])
    tree = float(np.mean(shipped.log_prob(quats)))
    independent = float(np.mean(shipped.independent_log_prob(quats)))
    print(f"held-out mean log-likelihood per frame: tree {tree:.3f}, independent {independent:.3f}")
    assert tree > independent + 1.0
    # The shipped figures are those of these frames.
    np.testing.assert_allclose(tree, shipped_file["heldout_tree"], rtol=1e-4)
    np.testing.assert_allclose(independent, shipped_file["heldout_independent"], rtol=1e-4)


@pytest.mark.requires_data
def test_edge_conditionals_match_a_float64_reference(shipped, test_split):
    quats = test_split[0][::97]
    got = np.asarray(shipped.edge_log_prob(quats))
    for e, (child, parent) in enumerate(EDGES):
        g = shipped.edges[e]
        w, mu, var = (np.asarray(a, np.float64) for a in (g.weights, g.means, g.variances))
        x = np.concatenate([quats[:, child], quats[:, parent]], -1).astype(np.float64)
        joint = [stats.multivariate_normal(mu[k], np.diag(var[k])).logpdf(x) for k in range(len(w))]
        par = [
            stats.multivariate_normal(mu[k, 4:], np.diag(var[k, 4:])).logpdf(x[:, 4:])
            for k in range(len(w))
        ]
        ref = logsumexp(np.log(w)[:, None] + joint, 0) - logsumexp(np.log(w)[:, None] + par, 0)
        np.testing.assert_allclose(got[:, e], ref, rtol=1e-4, atol=2e-3)
        # The same through the conditional mixture of gmm.condition (paper 000 sec. 2).
        via = [
            log_prob(shipped.conditional(e, xp), xc)
            for xp, xc in zip(x[:, 4:], x[:, :4], strict=True)
        ]
        np.testing.assert_allclose(got[:, e], via, rtol=1e-4, atol=2e-3)


@pytest.mark.slow
def test_correlated_modes_need_the_conditional_model():
    train, test = _two_mode_bodies(1, 1000), _two_mode_bodies(2, 400)
    table, fitted = select_k(
        train, test, jax.random.key(1), grid=(1, 2), config=FitConfig(restarts=2)
    )
    assert table.best_k() == 2
    tree, indep = table.heldout_tree, table.heldout_independent.sum(1)
    np.testing.assert_allclose(tree[0], indep[0], rtol=1e-5)
    # The parent's state tells the child's mode: each of the 9 conditionals gains ln 2 over
    # the marginal's two equal modes (the modes are far apart compared with their spread).
    np.testing.assert_allclose(tree[1] - indep[1], 9 * np.log(2), rtol=0.02)
    np.testing.assert_allclose(tree[1], np.mean(fitted[2].log_prob(test)), rtol=1e-5)


def test_ancestral_samples_give_plausible_bodies(shipped):
    n = N
    bodies = shipped.sample(jax.random.key(0), n)
    quats = np.asarray(bodies.quats)
    np.testing.assert_allclose(np.linalg.norm(quats, axis=-1), 1.0, atol=1e-5)
    joints = np.asarray(to_joints(shipped.model, quats, np.zeros(3), np.eye(3)))
    bones = np.stack(
        [
            np.linalg.norm(joints[:, JOINT_INDEX[b]] - joints[:, JOINT_INDEX[a]], axis=-1)
            for a, b in PART_JOINTS
        ],
        -1,
    )
    np.testing.assert_allclose(
        bones, np.broadcast_to(shipped.model.lengths, bones.shape), atol=2e-6
    )
    for side in "lr":
        elbow = _bend(joints, f"{side}_shoulder", f"{side}_elbow", f"{side}_wrist")
        knee = _bend(joints, f"{side}_hip", f"{side}_knee", f"{side}_ankle")
        assert np.mean(elbow <= ELBOW_MAX) >= 0.95
        assert np.mean(knee <= KNEE_MAX) >= 0.95
        # Knees bend backwards: the shank leaves the thigh line towards the back, measured
        # with the thigh's own swing-carried "back" axis (true for >99 % of the mocap frames).
        thigh = 6 if side == "l" else 8
        back = Rotation.from_quat(np.roll(quats[:, thigh], -1, -1)).apply([0.0, 0.0, -1.0])
        shank = joints[:, JOINT_INDEX[f"{side}_ankle"]] - joints[:, JOINT_INDEX[f"{side}_knee"]]
        bent = knee > 20
        assert np.mean(np.sum(shank * back, -1)[bent] > 0) >= 0.95
    # Upright torso: both feet below the hips.
    below = (joints[:, JOINT_INDEX["l_ankle"], 1] < joints[:, JOINT_INDEX["l_hip"], 1]) & (
        joints[:, JOINT_INDEX["r_ankle"], 1] < joints[:, JOINT_INDEX["r_hip"], 1]
    )
    assert below.mean() >= 0.95
    # The sampled bodies score like real frames, not like noise.
    assert np.median(shipped.log_prob(quats)) > np.median(
        shipped.log_prob(np.asarray(jax.random.normal(jax.random.key(1), (n, 10, 4))))
    )


@pytest.mark.requires_data
def test_samples_for_standing_torsos_from_the_test_split(shipped, test_split):
    quats, joints_true, _ = test_split
    lean = np.degrees(2 * np.arccos(np.clip(quats[:, 0, 0], -1, 1)))
    torso = quats[lean < 15][::4, 0]
    bodies = shipped.sample(jax.random.key(3), len(torso), torso)
    np.testing.assert_allclose(bodies.quats[:, 0], torso, atol=1e-6)
    rotation = torso_rotation(torso)
    joints = np.asarray(to_joints(shipped.model, bodies.quats, np.zeros(3), rotation))
    hips = np.minimum(joints[:, JOINT_INDEX["l_hip"], 1], joints[:, JOINT_INDEX["r_hip"], 1])
    ankles = np.maximum(joints[:, JOINT_INDEX["l_ankle"], 1], joints[:, JOINT_INDEX["r_ankle"], 1])
    assert np.mean(ankles < hips) >= 0.95


def test_sampling_is_deterministic_and_follows_the_conditional_weights(shipped):
    a = shipped.sample(jax.random.key(7), N)
    b = shipped.sample(jax.random.key(7), N)
    c = shipped.sample(jax.random.key(8), N)
    np.testing.assert_array_equal(a.quats, b.quats)
    np.testing.assert_array_equal(a.component, b.component)
    assert not np.array_equal(a.quats, c.quats)
    assert np.all(np.asarray(a.component)[:, 0] == -1)
    # Fix every parent to one state: the child's components follow condition()'s weights.
    n = N
    parent = np.asarray(a.quats[0])
    torso = jnp.broadcast_to(parent[0], (n, 4))
    bodies = shipped.sample(jax.random.key(9), n, torso)
    e = 0  # head | torso: the parent is the given torso
    weights = np.asarray(shipped.conditional(e, parent[0]).weights)
    counts = np.bincount(np.asarray(bodies.component[:, 1]), minlength=len(weights))
    np.testing.assert_allclose(counts / n, weights, atol=4 * np.sqrt(0.25 / n))
    # And the child's state has the mean of the conditional mixture (before normalisation).
    cond = shipped.conditional(e, parent[0])
    mean = np.asarray(cond.weights) @ np.asarray(cond.means)
    got = np.asarray(bodies.quats[:, 1])
    np.testing.assert_allclose(got.mean(0), mean / np.linalg.norm(mean), atol=0.02)


def test_component_ellipsoids_match_numpy(shipped):
    key = jax.random.key(4)
    ell = component_ellipsoids(shipped, "l_lower_arm", N, key)
    bodies = shipped.sample(key, N)
    joints = np.asarray(to_joints(shipped.model, bodies.quats, np.zeros(3), np.eye(3)))
    wrist = joints[:, JOINT_INDEX["l_wrist"]]
    comp = np.asarray(bodies.component[:, 3])
    assert ell.mean.shape == (shipped.edges[2].num_components, 3)
    assert int(np.sum(ell.count)) == N
    for k in range(len(ell.count)):
        sel = comp == k
        assert ell.count[k] == sel.sum()
        if sel.sum() > 2:
            np.testing.assert_allclose(ell.mean[k], wrist[sel].mean(0), atol=1e-5)
            np.testing.assert_allclose(ell.cov[k], np.cov(wrist[sel].T), atol=1e-5)


@pytest.mark.slow
@pytest.mark.requires_data
def test_fit_command_reproduces_the_shipped_priors_on_a_subsample(tmp_path, shipped_file, capsys):
    k = int(shipped_file["k"])
    out = tmp_path / "priors.npz"
    rc = main(["fit", "--out", str(out), "--k", str(k), "--stride", "40", "--restarts", "1"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "K table" in printed and "tree" in printed and str(out) in printed
    assert [p for p in os.listdir(tmp_path) if p != "priors.npz"] == []  # no temp file left
    refit = load_priors(out)
    shipped = load_priors()
    for a, b in zip(refit.edges + refit.parts, shipped.edges + shipped.parts, strict=True):
        assert a.means.shape == b.means.shape
    with np.load(out) as data:
        assert list(data["train_clips"]) == list(shipped_file["train_clips"])
        # Ten times fewer frames: the held-out likelihood is within a few percent.
        np.testing.assert_allclose(data["heldout_tree"], shipped_file["heldout_tree"], rtol=0.1)
        assert data["heldout_tree"] > data["heldout_independent"]


def test_files_and_bad_input_are_rejected(tmp_path, shipped):
    with pytest.raises(FileNotFoundError, match="missing.npz"):
        load_priors(tmp_path / "missing.npz")
    path = save_priors(tmp_path / "p.npz", shipped)
    assert load_priors(path).edges[0].means.shape == shipped.edges[0].means.shape
    with np.load(path) as data:
        arrays = {name: data[name] for name in data.files}
    np.savez(tmp_path / "old.npz", **{**arrays, "format_version": np.array(0)})
    with pytest.raises(ValueError, match="old.npz: format_version 0"):
        load_priors(tmp_path / "old.npz")
    arrays["edge_variances"][3, 0, 0] = -1.0
    np.savez(tmp_path / "neg.npz", **arrays)
    with pytest.raises(ValueError, match="neg.npz: edge mixture 3: variances"):
        load_priors(tmp_path / "neg.npz")
    with pytest.raises(ValueError, match="edge: expected a child part name"):
        shipped.conditional("torso", np.ones(4))
    with pytest.raises(ValueError, match="edge: expected an index < 9"):
        shipped.conditional(9, np.ones(4))
    with pytest.raises(ValueError, match="x_parent: expected shape"):
        shipped.conditional(0, np.ones(3))
    with pytest.raises(ValueError, match="torso_quat: expected shape"):
        shipped.sample(jax.random.key(0), 5, np.ones((4, 4)))
    with pytest.raises(ValueError, match="torso_quat: expected nonzero"):
        shipped.sample(jax.random.key(0), 5, np.zeros(4))
    with pytest.raises(ValueError, match="n: expected an integer >= 1"):
        shipped.sample(jax.random.key(0), 0)
    with pytest.raises(ValueError, match="quats: expected shape"):
        shipped.log_prob(np.ones((3, 9, 4)))
    with pytest.raises(ValueError, match="part: expected one of"):
        component_ellipsoids(shipped, "torso", 10, jax.random.key(0))
    with pytest.raises(ValueError, match="k: expected at most"):
        fit_priors(np.ones((3, 10, 4)), 4, jax.random.key(0))
    with pytest.raises(SystemExit) as exit_info:
        main(["fit", "--k", "zero"])
    assert exit_info.value.code == 2


def test_priors_are_a_jittable_pytree(shipped):
    quats = np.asarray(shipped.sample(jax.random.key(5), N).quats)[:16]
    jitted = jax.jit(lambda p, q: p.log_prob(q))(shipped, quats)
    np.testing.assert_allclose(jitted, shipped.log_prob(quats), rtol=1e-6)
    leaves = jax.tree.leaves(shipped)
    assert all(isinstance(x, jax.Array) for x in leaves)
    assert isinstance(shipped, LimbPriors) and isinstance(shipped.edges[0], GMM)
    assert CHILD_DIMS + PARENT_DIMS == tuple(range(8))
