"""Posing procedural bodies: linear blend skinning and retargeting mocap joints."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxpose.body import anthropometry as anth
from jaxpose.body import landmarks, mesher, parts15, skinning
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS

SAMPLES = {sex: anth.sample_parameters(11, sex, 3) for sex in anth.SEXES}
BODIES = [mesher.build_body(p, sex) for sex, ps in SAMPLES.items() for p in ps]
CHAIN = [(a, b) for a, b in parts15.PART_JOINTS]  # bones whose direction posing must keep


def test_identity_and_rigid_rotation():
    body = BODIES[1]
    rest = np.asarray(body.vertices)
    eye = np.broadcast_to(np.eye(3), (15, 3, 3))
    v, j = skinning.pose_body_rotations(body, eye, body.joints[JOINT_INDEX["pelvis"]])
    np.testing.assert_allclose(v, rest, atol=1e-5)
    np.testing.assert_allclose(j, body.joints, atol=1e-5)
    rot = Rotation.from_euler("zyx", [30, -50, 20], degrees=True)
    root = np.array([0.3, 1.0, -2.0])
    v, j = skinning.pose_body_rotations(body, np.broadcast_to(rot.as_matrix(), (15, 3, 3)), root)
    pelvis = np.asarray(body.joints[JOINT_INDEX["pelvis"]])
    np.testing.assert_allclose(v, rot.apply(rest - pelvis) + root, atol=1e-4)
    np.testing.assert_allclose(j, rot.apply(np.asarray(body.joints) - pelvis) + root, atol=1e-4)


def test_pose_to_own_rest_joints_is_identity():
    body = BODIES[2]
    v, j = skinning.pose_body(body, body.joints)
    np.testing.assert_allclose(v, body.vertices, atol=1e-4)
    np.testing.assert_allclose(j, body.joints, atol=1e-5)


def _mocap_like(joints, seed):
    """Another skeleton with its chains turned about their proximal joints (scipy FK)."""
    rng = np.random.default_rng(seed)
    x = np.array(joints, np.float64)
    chains = [(s + n for n in ("shoulder", "elbow", "wrist", "hand")) for s in ("l_", "r_")]
    chains += [(s + n for n in ("hip", "knee", "ankle", "toe")) for s in ("l_", "r_")]
    chains = [tuple(c) for c in chains] + [("neck", "head", "head_top")]
    for chain in chains:
        for k in range(len(chain) - 1):
            r = Rotation.from_rotvec(rng.normal(0, 0.5, 3))
            idx = [JOINT_INDEX[n] for n in chain[k + 1 :]]
            pivot = x[JOINT_INDEX[chain[k]]]
            x[idx] = r.apply(x[idx] - pivot) + pivot
    whole = Rotation.from_euler("y", rng.uniform(-180, 180), degrees=True)
    return whole.apply(x) + (0.5, 0.05, 1.0)


def test_pose_keeps_own_lengths_and_target_directions():
    body, other = BODIES[0], BODIES[4]
    target = np.stack([_mocap_like(other.joints, s) for s in range(3)])
    v, j = skinning.pose_body(body, target)
    assert v.shape == (3,) + body.vertices.shape and j.shape == (3, 21, 3)
    rest = np.asarray(body.joints, np.float64)
    j = np.asarray(j, np.float64)
    for a, b in CHAIN:
        length = np.linalg.norm(j[:, b] - j[:, a], axis=-1)
        np.testing.assert_allclose(length, np.linalg.norm(rest[b] - rest[a]), rtol=1e-4)
        d_posed = (j[:, b] - j[:, a]) / length[:, None]
        d_target = target[:, b] - target[:, a]
        d_target /= np.linalg.norm(d_target, axis=-1, keepdims=True)
        np.testing.assert_allclose(d_posed, d_target, atol=1e-3)
    np.testing.assert_allclose(
        j[:, JOINT_INDEX["pelvis"]], target[:, JOINT_INDEX["pelvis"]], atol=1e-5
    )
    # Vertices follow their bones: the left wrist landmark stays near the posed wrist.
    wrist = body.landmark_indices[landmarks.LANDMARK_NAMES.index("l_radial_styloid")]
    gap = np.linalg.norm(np.asarray(v)[:, wrist] - j[:, JOINT_INDEX["l_wrist"]], axis=-1)
    assert np.all(gap < 0.06)
    # Frames batch through vmap and jit without changing the result.
    one_v, _ = skinning.pose_body(body, target[1])
    np.testing.assert_allclose(one_v, v[1], atol=1e-5)
    jitted = jax.jit(skinning.pose_body)(body, jnp.asarray(target[1]))
    np.testing.assert_allclose(jitted[0], one_v, atol=1e-5)


def test_bad_input():
    body = BODIES[0]
    with pytest.raises(ValueError, match="joints_target"):
        skinning.pose_body(body, np.zeros((20, 3)))
    with pytest.raises(ValueError, match="joints_target"):
        skinning.pose_body(body, np.full((21, 3), np.nan))
    with pytest.raises(ValueError, match="part_rotations"):
        skinning.pose_body_rotations(body, np.ones((15, 3, 3)), np.zeros(3))
    with pytest.raises(ValueError, match="root_translation"):
        skinning.pose_body_rotations(body, np.broadcast_to(np.eye(3), (15, 3, 3)), np.zeros(2))
    assert len(SEMANTIC_JOINTS) == body.joints.shape[0]
