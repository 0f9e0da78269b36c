"""The z-buffer rasteriser against trimesh ray casts, point-in-polygon tests and analytic scenes."""

import numpy as np
import pytest
import trimesh
from matplotlib.path import Path
from scipy import ndimage
from scipy.spatial.transform import Rotation
from trimesh.ray.ray_triangle import ray_triangle_id

from jaxpose.core.cameras import OrthographicCamera, PerspectiveCamera
from jaxpose.synth.raster import rasterize, rasterize_scene

SIZE = (120, 160)


def look_at(eye, target, f, size=SIZE):
    """Pinhole ``(K, R, t)`` at ``eye`` looking at ``target``, world +Y up, image v down."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = (target - eye) / np.linalg.norm(target - eye)
    y = np.array([0.0, -1.0, 0.0]) - z * -z[1]
    y /= np.linalg.norm(y)
    R = np.stack([np.cross(y, z), y, z])
    K = np.array([[f, 0, (size[1] - 1) / 2], [0, f, (size[0] - 1) / 2], [0, 0, 1.0]])
    return K, R, -R @ eye


def ortho(scale=200.0, seed=3):
    R = Rotation.random(random_state=seed).as_matrix()
    return OrthographicCamera(scale, R, np.array([SIZE[1] / 2, SIZE[0] / 2]))


def rays(camera, pixels):
    """World rays through pixel centres ``(N, 2)`` (numpy, independent of the camera methods)."""
    R = np.asarray(camera.R, float)
    homo = np.c_[pixels, np.ones(len(pixels))]
    if isinstance(camera, PerspectiveCamera):
        K, t = np.asarray(camera.K, float), np.asarray(camera.t, float)
        d = np.linalg.solve(K, homo.T).T @ R
        return np.broadcast_to(-R.T @ t, d.shape), d / np.linalg.norm(d, axis=1, keepdims=True)
    xy = (pixels - np.asarray(camera.t, float)) / float(camera.scale)
    origins = np.c_[xy, np.full(len(xy), -20.0)] @ R
    return origins, np.broadcast_to(R[2], origins.shape)


class AllTriangles:
    """Brute-force broad phase for trimesh's ray_triangle_id (rtree is not installed)."""

    def __init__(self, mesh):
        self.bounds = mesh.bounds.ravel()
        self.count = len(mesh.faces)

    def intersection(self, _box):
        return range(self.count)


def trimesh_depth(mesh, camera, pixels):
    """Camera-frame depth of the first hit of each pixel ray (inf for misses), via trimesh."""
    origins, dirs = rays(camera, pixels)
    _, ray, loc = ray_triangle_id(mesh.triangles, origins, dirs, tree=AllTriangles(mesh))
    z = loc @ np.asarray(camera.R, float)[2]
    if isinstance(camera, PerspectiveCamera):
        z = z + float(camera.t[2])
    depth = np.full(len(pixels), np.inf)
    np.minimum.at(depth, ray, z)
    return depth


def make_meshes():
    rot = Rotation.from_euler("xyz", [30, 40, 10], degrees=True).as_matrix()
    box = trimesh.creation.box(extents=(0.5, 0.3, 0.4))
    box.vertices = box.vertices @ rot.T
    torus = trimesh.creation.torus(0.35, 0.12, major_sections=32, minor_sections=16)
    torus.vertices = torus.vertices @ rot.T
    return {"sphere": trimesh.creation.icosphere(3, radius=0.4), "box": box, "torus": torus}


MESHES = make_meshes()
CAMERAS = {
    "perspective": PerspectiveCamera(*look_at([1.2, 0.9, -1.5], [0, 0, 0], 220.0)),
    "orthographic": ortho(),
}


@pytest.mark.parametrize("camera_name", list(CAMERAS))
@pytest.mark.parametrize("mesh_name", list(MESHES))
def test_depth_matches_trimesh_ray_casts(mesh_name, camera_name):
    mesh, camera = MESHES[mesh_name], CAMERAS[camera_name]
    frags = rasterize(mesh.vertices, mesh.faces, camera, SIZE)
    # 700 pixel centres drawn in the mesh's bounding box (grown by 3 px) and the image corners
    rng = np.random.default_rng(0)
    r, c = np.nonzero(frags.mask)
    rows = np.r_[rng.integers(max(r.min() - 3, 0), min(r.max() + 4, SIZE[0]), 700), 0, 119]
    cols = np.r_[rng.integers(max(c.min() - 3, 0), min(c.max() + 4, SIZE[1]), 700), 0, 159]
    reference = trimesh_depth(mesh, camera, np.c_[cols, rows].astype(float))
    hit = np.isfinite(reference)
    boundary = ndimage.binary_dilation(frags.mask) & ~ndimage.binary_erosion(frags.mask)
    away = ~boundary[rows, cols]
    assert np.array_equal(frags.mask[rows, cols][away], hit[away])
    interior = ndimage.binary_erosion(frags.mask)[rows, cols] & hit
    assert interior.sum() > 250
    np.testing.assert_allclose(frags.depth[rows, cols][interior], reference[interior], atol=1e-4)
    assert np.all(np.isinf(frags.depth[~frags.mask]))
    assert np.all(frags.face_index[~frags.mask] == -1)


def identity_ortho():
    """Pixel ``(u, v) = (x, y)``: world xy are pixel coordinates, depth is world z."""
    return OrthographicCamera(1.0, np.eye(3), np.zeros(2))


def centres(size=SIZE):
    rows, cols = np.mgrid[: size[0], : size[1]]
    return np.c_[cols.ravel(), rows.ravel()].astype(float)


@pytest.mark.parametrize("perspective", [False, True])
def test_triangle_coverage_is_point_in_triangle_of_projected_vertices(perspective):
    rng = np.random.default_rng(1)
    if perspective:
        camera = PerspectiveCamera(*look_at([0.3, 0.2, -2.0], [0, 0, 0], 140.0))
        tri = rng.uniform(-0.5, 0.5, (6, 3, 3))
    else:
        camera = identity_ortho()
        tri = np.c_[rng.uniform(0, SIZE[1], (18, 1)), rng.uniform(0, SIZE[0], (18, 1))]
        tri = np.c_[tri.reshape(6, 3, 2), rng.uniform(1, 2, (6, 3, 1))]
    for corners in tri:
        frags = rasterize(corners, [[0, 1, 2]], camera, SIZE)
        pix = np.asarray(camera.project(corners), float)
        inside = Path(pix).contains_points(centres()).reshape(SIZE)
        assert np.array_equal(frags.mask, inside)
        a, b, c = pix
        (ux, uy), (vx, vy) = b - a, c - a
        area = abs(ux * vy - uy * vx) / 2
        perimeter = sum(np.linalg.norm(p - q) for p, q in [(a, b), (b, c), (c, a)])
        assert abs(frags.mask.sum() - area) <= perimeter / 2 + 2


def test_square_of_two_triangles_covers_its_area_once():
    camera = identity_ortho()
    square = np.array([[2.0, 3, 1], [12, 3, 1], [12, 9, 1], [2, 9, 1]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    full = rasterize(square, faces, camera, SIZE).mask
    one, two = (rasterize(square, faces[i : i + 1], camera, SIZE).mask for i in range(2))
    assert full.sum() == 10 * 6
    assert not np.any(one & two)
    assert np.array_equal(one | two, full)
    rows, cols = np.nonzero(full)
    assert np.ptp(rows) + 1 == 6 and np.ptp(cols) + 1 == 10


def test_lattice_grid_and_fan_partition_pixels_exactly():
    """Vertices on pixel centres put many centres on edges and vertices: each face rasterised
    alone must cover every centre of the region exactly once (no cracks, no double cover)."""
    gx, gy = np.meshgrid(np.arange(0, 41, 8.0), np.arange(0, 33, 8.0))
    grid = np.c_[gx.ravel() + 5, gy.ravel() + 4, np.ones(gx.size)]
    n = gx.shape[1]
    quads = [
        (r * n + c, r * n + c + 1, (r + 1) * n + c + 1, (r + 1) * n + c)
        for r in range(4)
        for c in range(5)
    ]
    grid_faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    angles = np.linspace(0, 2 * np.pi, 9)[:-1]
    ring = np.c_[np.rint(100 + 14 * np.cos(angles)), np.rint(60 + 14 * np.sin(angles))]
    fan = np.c_[np.r_[[[100.0, 60]], ring], np.ones(9)]
    fan_faces = [(0, 1 + i, 1 + (i + 1) % 8) for i in range(8)]
    camera = identity_ortho()
    for vertices, faces, outline in [
        (grid, grid_faces, grid[[0, n - 1, len(grid) - 1, len(grid) - n], :2]),
        (fan, fan_faces, ring),
    ]:
        faces = np.asarray(faces)
        cover = sum(
            rasterize(vertices, faces[i : i + 1], camera, SIZE).mask.astype(int)
            for i in range(len(faces))
        )
        assert cover.max() == 1
        inner = Path(outline).contains_points(centres(), radius=-1e-6).reshape(SIZE)
        assert np.all(cover[inner] == 1)
        assert np.array_equal(rasterize(vertices, faces, camera, SIZE).mask, cover == 1)


def test_face_order_and_corner_order_do_not_change_the_image():
    camera = CAMERAS["perspective"]
    meshes = [MESHES["sphere"], MESHES["torus"]]
    vertices = np.concatenate([meshes[0].vertices * 0.5 + 0.3, meshes[1].vertices])
    faces = np.concatenate([meshes[0].faces, meshes[1].faces + len(meshes[0].vertices)])
    labels = np.repeat([4, 7], [len(m.faces) for m in meshes])
    ref = rasterize(vertices, faces, camera, SIZE, face_labels=labels)
    rng = np.random.default_rng(2)
    perm = rng.permutation(len(faces))
    roll = rng.integers(0, 3, len(faces))
    rolled = np.take_along_axis(faces[perm], (roll[:, None] + np.arange(3)) % 3, 1)
    out = rasterize(vertices, rolled, camera, SIZE, face_labels=labels[perm])
    assert np.array_equal(out.depth, ref.depth)
    assert np.array_equal(out.labels, ref.labels)
    assert set(np.unique(ref.labels)) == {-1, 4, 7}
    m = ref.mask
    assert np.array_equal(perm[out.face_index[m]], ref.face_index[m])

    # the same 3D point from either corner order
    def points(fr, fc):
        return np.einsum("nk,nkj->nj", fr.barycentric[m], vertices[fc[fr.face_index[m]]])

    np.testing.assert_allclose(points(out, rolled), points(ref, faces), atol=1e-5)


def test_small_chunks_give_the_same_fragments():
    mesh, camera = MESHES["torus"], CAMERAS["perspective"]
    ref = rasterize(mesh.vertices, mesh.faces, camera, SIZE)
    out = rasterize(mesh.vertices, mesh.faces, camera, SIZE, chunk_candidates=97)
    for a, b in zip(ref, out, strict=True):
        assert np.array_equal(a, b)


def box_at(centre, size):
    box = trimesh.creation.box(extents=size)
    return box.vertices + centre, box.faces


def test_near_box_hides_far_box_in_a_shared_z_buffer():
    K, R, t = look_at([0, 0, -3], [0, 0, 0], 120.0)
    near_box, far_box = box_at([0.1, 0, -0.5], [0.4, 0.4, 0.2]), box_at([0, 0, 0.5], [1, 1, 1])
    frags = rasterize_scene([(*far_box, 2), (*near_box, 1)], (K, R, t), SIZE)
    swapped = rasterize_scene([(*near_box, 1), (*far_box, 2)], (K, R, t), SIZE)
    assert np.array_equal(frags.depth, swapped.depth)
    assert np.array_equal(frags.labels, swapped.labels)
    alone = rasterize(*near_box, (K, R, t), SIZE)
    assert np.array_equal(frags.labels == 1, alone.mask)
    np.testing.assert_allclose(frags.depth[alone.mask], 3 - 0.5 - 0.1, atol=1e-5)
    far_only = frags.labels == 2
    assert far_only.sum() > 100
    np.testing.assert_allclose(frags.depth[far_only], 3.0, atol=1e-5)
    assert np.all(frags.mesh_index[alone.mask] == 1) and np.all(swapped.mesh_index[alone.mask] == 0)
    f = frags.face_index[far_only]
    assert f.min() >= 0 and f.max() < len(far_box[1])


def test_scene_default_labels_are_mesh_positions():
    camera = ortho(scale=100.0)
    a, b = box_at([-0.4, 0, 0], [0.3, 0.3, 0.3]), box_at([0.4, 0, 0], [0.3, 0.3, 0.3])
    frags = rasterize_scene([a, b], camera, SIZE)
    assert set(np.unique(frags.labels)) == {-1, 0, 1}
    assert np.array_equal(frags.labels, frags.mesh_index)


def test_perspective_correct_barycentrics_reproduce_the_ray_point():
    K, R, t = look_at([0.0, 0.4, -1.0], [0, 0, 1.0], 90.0)
    plane = np.array([[-1.0, -0.6, -0.5], [1, -0.6, -0.5], [1, 0.5, 4.0], [-1, 0.5, 4.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    frags = rasterize(plane, faces, (K, R, t), SIZE)
    m = frags.mask
    assert m.sum() > 2000
    surface = np.einsum("nk,nkj->nj", frags.barycentric[m], plane[faces[frags.face_index[m]]])
    rows, cols = np.nonzero(m)
    cam = frags.depth[m][:, None] * np.linalg.solve(K, np.c_[cols, rows, np.ones(len(rows))].T).T
    np.testing.assert_allclose(surface, (cam - t) @ R, atol=2e-5)
    np.testing.assert_allclose(frags.barycentric[m].sum(1), 1, atol=1e-6)


def test_floor_crossing_the_near_plane_is_clipped_not_dropped():
    """Camera 1 m above an infinite-looking floor: depth along row v is f / (v - cy)."""
    f, near = 40.0, 1.0
    K, R, t = look_at([0, 1, 0], [0, 1, 5], f)
    floor = np.array([[-60.0, 0, -5], [60, 0, -5], [60, 0, 20], [-60, 0, 20]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])  # one face has two corners behind, one has one
    frags = rasterize(floor, faces, (K, R, t), SIZE, near=near)
    rows = np.arange(SIZE[0], dtype=float)[:, None] * np.ones(SIZE[1])
    depth = f / (rows - K[1, 2])
    expect = (rows > K[1, 2]) & (depth >= near + 1e-3) & (depth <= 20 - 1e-3)
    unsure = (rows > K[1, 2]) & (np.abs(depth - near) < 1e-3)
    assert np.array_equal(frags.mask[~unsure], expect[~unsure])
    assert (rows[:, 0] - K[1, 2] > f / near).any()  # some rows do see the floor nearer than near
    np.testing.assert_allclose(frags.depth[expect], depth[expect], rtol=1e-5)
    m = frags.mask
    surface = np.einsum("nk,nkj->nj", frags.barycentric[m], floor[faces[frags.face_index[m]]])
    np.testing.assert_allclose(surface[:, 1], 0, atol=1e-5)
    assert set(np.unique(frags.face_index[m])) == {0, 1}


def test_backface_culling():
    mesh, camera = MESHES["sphere"], CAMERAS["perspective"]
    both = rasterize(mesh.vertices, mesh.faces, camera, SIZE)
    front = rasterize(mesh.vertices, mesh.faces, camera, SIZE, cull_backfaces=True)
    inside_out = rasterize(mesh.vertices, mesh.faces[:, ::-1], camera, SIZE, cull_backfaces=True)
    assert np.array_equal(front.depth, both.depth)
    inner = ndimage.binary_erosion(both.mask)
    assert np.all(inside_out.depth[inner] > both.depth[inner] + 0.1)  # the far side shows
    # A wall off to the side whose normal faces the camera centre but points along the optical
    # axis (n_z > 0): front-facing for a pinhole camera, which looks at it obliquely.
    n = np.array([-1.0, 0, 0.2]) / np.hypot(1, 0.2)
    side = np.cross(n, [0, 1.0, 0])
    wall = [2, 0, 3.5] + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) @ np.stack(
        [side, [0, 1, 0]]
    )
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    if np.cross(wall[1] - wall[0], wall[2] - wall[0]) @ n < 0:
        faces = faces[:, ::-1]
    pinhole = look_at([0, 0, 0], [0, 0, 1], 60.0)
    seen = rasterize(wall, faces, pinhole, SIZE, cull_backfaces=True)
    assert seen.mask.sum() > 100
    assert np.array_equal(seen.mask, rasterize(wall, faces, pinhole, SIZE).mask)
    assert not rasterize(wall, faces[:, ::-1], pinhole, SIZE, cull_backfaces=True).mask.any()


def test_bad_input_is_rejected_with_the_argument_named():
    v, f = MESHES["box"].vertices, MESHES["box"].faces
    camera = CAMERAS["perspective"]
    cases = [
        (lambda: rasterize(v[:, :2], f, camera, SIZE), "vertices"),
        (lambda: rasterize(np.where(v > 0.2, np.nan, v), f, camera, SIZE), "vertices"),
        (lambda: rasterize(v, f + len(v), camera, SIZE), "faces"),
        (lambda: rasterize(v, f.astype(float), camera, SIZE), "faces"),
        (lambda: rasterize(v, f, camera, (0, 10)), "image_size"),
        (lambda: rasterize(v, f, camera, 100), "image_size"),
        (lambda: rasterize(v, f, "camera", SIZE), "camera"),
        (lambda: rasterize(v, f, camera, SIZE, face_labels=-np.ones(len(f), int)), "labels"),
        (lambda: rasterize(v, f, camera, SIZE, face_labels=np.zeros(3, int)), "labels"),
        (lambda: rasterize(v, f, camera, SIZE, near=0.0), "near"),
        (lambda: rasterize_scene([], camera, SIZE), "meshes"),
        (lambda: rasterize_scene([(v, f), (v,)], camera, SIZE), r"meshes\[1\]"),
        (lambda: rasterize_scene([(v, f), (v, f[:, :2])], camera, SIZE), r"meshes\[1\]\.faces"),
    ]
    batched = PerspectiveCamera(
        np.stack([camera.K] * 2), np.stack([camera.R] * 2), np.stack([camera.t] * 2)
    )
    cases.append((lambda: rasterize(v, f, batched, SIZE), "single camera"))
    for call, name in cases:
        with pytest.raises(ValueError, match=name):
            call()
