"""Clothing layers and backpack: outside the skin, in correspondence, posed with the body."""

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from jaxpose.body import anthropometry as anth
from jaxpose.body import clothing, mesher, parts15
from jaxpose.body.joints import JOINT_INDEX

BODY = mesher.build_body(anth.sample_parameters(5, "male", 1)[0], "male")
SHIRT = clothing.shirt(BODY, loose_sleeves=True)
TROUSERS = clothing.trousers(BODY, loose=True)
PACK = clothing.backpack(BODY)


def _signed_distance(vertices, faces, points, n=150_000):
    """Signed distance (m, > 0 outside) of points to a mesh: nearest of ``n`` area-uniform
    surface samples, signed by that face's outward normal (trimesh sampling + scipy KD-tree)."""
    mesh = trimesh.Trimesh(np.asarray(vertices), np.asarray(faces), process=False)
    samples, face = trimesh.sample.sample_surface(mesh, n, seed=0)
    dist, k = cKDTree(samples).query(np.asarray(points))
    side = np.sum((np.asarray(points) - samples[k]) * mesh.face_normals[face[k]], axis=1)
    return np.where(side < 0, -dist, dist)


def _pose(seed):
    """A mocap-like target: the body's own skeleton with moderate turns of each chain."""
    rng = np.random.default_rng(seed)
    x = np.array(BODY.joints, np.float64)
    below = {
        "shoulder": ("elbow", "wrist", "hand"),
        "elbow": ("wrist", "hand"),
        "hip": ("knee", "ankle", "toe"),
        "knee": ("ankle", "toe"),
    }
    for side in ("l_", "r_"):
        for joint, tail in below.items():
            idx = [JOINT_INDEX[side + n] for n in tail]
            pivot = x[JOINT_INDEX[side + joint]]
            x[idx] = Rotation.from_rotvec(rng.normal(0, 0.25, 3)).apply(x[idx] - pivot) + pivot
    return Rotation.from_euler("y", 40 * seed, degrees=True).apply(x)


@pytest.mark.parametrize("layer", [SHIRT, TROUSERS], ids=lambda layer: layer.name)
def test_layers_lie_outside_the_skin(layer):
    sd = _signed_distance(BODY.vertices, BODY.faces, layer.vertices)
    t = np.asarray(layer.thickness)
    assert np.mean(sd > 0) > 0.995
    assert np.mean(sd >= 0.8 * t - 0.002) > 0.97
    assert np.all(np.asarray(layer.vertex_index) >= 0)


def test_loose_layers_flare_towards_the_cuffs():
    w = np.asarray(SHIRT.skin_weights)
    fore = np.asarray(SHIRT.thickness)[w[:, parts15.PART_INDEX["l_forearm"]] > 0.99]
    upper = np.asarray(SHIRT.thickness)[w[:, parts15.PART_INDEX["l_upper_arm"]] > 0.99]
    assert fore.max() > 0.035 and upper.min() < 0.012 and fore.mean() > upper.mean()
    tight = clothing.trousers(BODY, loose=False)
    assert np.asarray(tight.thickness).max() <= 0.0061 < np.asarray(TROUSERS.thickness).max()


def test_layers_correspond_across_bodies():
    other = mesher.build_body(anth.mean_parameters("female"), "female")
    layer = clothing.shirt(other, loose_sleeves=True)
    np.testing.assert_array_equal(layer.faces, SHIRT.faces)
    np.testing.assert_array_equal(layer.vertex_index, SHIRT.vertex_index)


def test_backpack_is_closed_and_clear_of_the_body():
    mesh = trimesh.Trimesh(PACK.vertices, PACK.faces, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
    assert np.all(_signed_distance(BODY.vertices, BODY.faces, PACK.vertices) > 0.005)
    assert np.all(_signed_distance(PACK.vertices, PACK.faces, BODY.vertices) > 0.005)
    assert np.asarray(PACK.vertices)[:, 2].max() < 0  # behind the back (the body faces +Z)


def test_posing_moves_the_pack_rigidly_with_the_torso_and_keeps_layers_outside():
    dressed = clothing.dress(BODY, TROUSERS, SHIRT, PACK)
    targets = np.stack([_pose(s) for s in range(3)])
    verts, layers, _ = clothing.pose_dressed(dressed, targets)
    torso = np.asarray(BODY.skin_weights)[:, parts15.PART_INDEX["torso"]] > 0.999
    rest_pack = np.asarray(PACK.vertices, np.float64)
    for f in range(3):
        pack = np.asarray(layers[2][f], np.float64)
        rot, rmsd = Rotation.align_vectors(pack - pack.mean(0), rest_pack - rest_pack.mean(0))
        assert rmsd < 1e-3  # rigid
        moved = rot.apply(np.asarray(BODY.vertices)[torso] - rest_pack.mean(0)) + pack.mean(0)
        np.testing.assert_allclose(moved, np.asarray(verts[f])[torso], atol=2e-3)
        for layer in layers[:2]:
            sd = _signed_distance(verts[f], BODY.faces, np.asarray(layer[f])[::3])
            assert np.mean(sd > 0) > 0.98


def test_bad_input():
    with pytest.raises(ValueError, match="unknown part"):
        clothing.inflate(BODY, {"tail": 0.01})
    with pytest.raises(ValueError, match="thickness"):
        clothing.inflate(BODY, {"torso": -0.01})
    with pytest.raises(ValueError, match="taper"):
        clothing.backpack(BODY, taper=0.95)
    with pytest.raises(ValueError, match="size"):
        clothing.backpack(BODY, size=(0.3, 0.4))
    with pytest.raises(ValueError, match="layers"):
        clothing.dress(BODY, "shirt")
