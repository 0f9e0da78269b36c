"""Procedural body meshes: topology, anthropometry, vertex correspondence, skin weights."""

import numpy as np
import pytest
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from jaxpose.body import anthropometry as anth
from jaxpose.body import mesher, parts15

SAMPLES = {sex: anth.sample_parameters(11, sex, 3) for sex in anth.SEXES}
BODIES = [mesher.build_body(p, sex) for sex, ps in SAMPLES.items() for p in ps]


def _reference_girth(body, part, u):
    """Length of the plane-section loop (trimesh.intersections.mesh_plane segments, grouped
    into connected loops) that encloses the bone point at ``u`` (odd ray-crossing count)."""
    j = np.asarray(body.joints, np.float64)
    a, b = parts15.PART_JOINTS[parts15.PART_INDEX[part]]
    d = (j[b] - j[a]) / np.linalg.norm(j[b] - j[a])
    origin = j[a] + u * np.linalg.norm(j[b] - j[a]) * d
    seg = trimesh.intersections.mesh_plane(mesher.to_trimesh(body), d, origin)
    _, ends = np.unique(np.round(seg.reshape(-1, 3), 7), axis=0, return_inverse=True)
    ends = ends.reshape(-1, 2)
    n = ends.max() + 1
    _, comp = connected_components(coo_matrix((np.ones(len(ends)), ends.T), shape=(n, n)))
    comp = comp[ends[:, 0]]
    e1 = np.cross(d, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    p, q = (seg[:, k] - origin for k in (0, 1))
    (p1, p2), (q1, q2) = (p @ e1, p @ e2), (q @ e1, q @ e2)
    crosses = ((p2 > 0) != (q2 > 0)) & (p1 + (q1 - p1) * (0 - p2) / (q2 - p2 + 1e-300) > 0)
    lengths = np.linalg.norm(seg[:, 1] - seg[:, 0], axis=-1)
    inside = [c for c in np.unique(comp) if np.sum(crosses[comp == c]) % 2 == 1]
    return min(lengths[comp == c].sum() for c in inside)


@pytest.mark.parametrize("body", BODIES, ids=lambda b: b.sex)
def test_meshes_are_closed_single_solids(body):
    mesh = mesher.to_trimesh(body)
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert mesh.volume > 0.03  # outward faces; a person is 40-120 litres
    assert len(mesh.split(only_watertight=False)) == 1
    assert 8000 <= len(mesh.vertices) <= 25000


@pytest.mark.parametrize("body", BODIES[::2], ids=lambda b: b.sex)
def test_stature_and_girths_match_parameters(body):
    v = np.asarray(body.vertices)
    p = np.asarray(body.parameters, np.float64)
    assert abs(v[:, 1].max() - v[:, 1].min() - p[0]) < 0.02
    assert abs(v[:, 1].min()) < 2e-3  # soles on the floor
    for name, (part, u) in mesher.GIRTH_SITES.items():
        girth = _reference_girth(body, part, u)
        assert girth == pytest.approx(p[anth.PARAMETER_INDEX[name]], rel=0.05), name


def test_vertex_correspondence():
    faces = np.asarray(BODIES[0].faces)
    for body in BODIES[1:]:
        np.testing.assert_array_equal(np.asarray(body.faces), faces)
        assert body.vertices.shape == BODIES[0].vertices.shape


def test_skin_weights():
    body = BODIES[0]
    w = np.asarray(body.skin_weights)
    np.testing.assert_allclose(w.sum(1), 1.0, atol=1e-6)
    assert np.all(w >= 0) and np.all((w > 0).sum(1) <= 2)
    assert np.mean(np.argmax(w, 1) == np.asarray(body.part_labels)) > 0.8
    assert set(np.unique(body.part_labels)) == set(range(15))


def test_bad_input():
    with pytest.raises(ValueError, match="sex"):
        mesher.build_body(anth.mean_parameters("male"), "x")
    with pytest.raises(ValueError, match="parameters"):
        mesher.build_body(np.ones(4), "male")
