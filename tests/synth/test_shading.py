"""Materials, Lambert shading, compositing and sensor effects against hand-computed values,
scipy filters and noise statistics."""

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from jaxpose.core.cameras import OrthographicCamera, PerspectiveCamera
from jaxpose.synth.shading import (
    CylindricalTexture,
    DirectionalLight,
    ShadedMesh,
    SolidColour,
    UVTexture,
    VertexColours,
    add_depth_holes,
    add_depth_noise,
    add_pixel_noise,
    adjust_lighting,
    background_photo,
    cylindrical_uv,
    decode_depth_mm,
    defocus_blur,
    encode_depth_mm,
    lambert,
    motion_blur,
    photo,
    render_rgbd,
    sample_texture,
    texture_photo,
)

SIZE = (60, 80)
FACES = np.array([[0, 1, 2], [0, 2, 3]])


def identity_ortho():
    """Pixel ``(u, v) = (x, y)``, viewing direction +z."""
    return OrthographicCamera(1.0, np.eye(3), np.zeros(2))


def image_quad(z=1.0, margin=0.5):
    """A quad exactly covering the image under ``identity_ortho``, corners at pixel edges."""
    h, w = SIZE
    return np.array(
        [
            [-margin, -margin, z],
            [w - 1 + margin, -margin, z],
            [w - 1 + margin, h - 1 + margin, z],
            [-margin, h - 1 + margin, z],
        ]
    )


def test_plane_facing_the_light_is_albedo_times_ambient_plus_diffuse():
    albedo = np.array([0.2, 0.4, 0.6])
    light = DirectionalLight(direction=(0, 0, -1), colour=(1.0, 0.9, 0.5), diffuse=0.7, ambient=0.2)
    out = render_rgbd(
        [ShadedMesh(image_quad(), FACES, SolidColour(albedo))],
        identity_ortho(),
        SIZE,
        background=(0, 0, 0),
        light=light,
    )
    expected = np.rint(255 * albedo * (0.2 + 0.7 * np.array([1.0, 0.9, 0.5])))
    assert np.all(out["rgb"] == expected.astype(np.uint8))
    assert out["silhouette"].all() and np.all(out["labels"] == 0)
    np.testing.assert_allclose(out["depth"], 1.0)


def test_tilted_plane_follows_the_cosine_law():
    """A plane turned 60 degrees from a headlight reflects ambient + diffuse * cos 60."""
    K = np.array([[50.0, 0, 39.5], [0, 50, 29.5], [0, 0, 1]])
    camera = PerspectiveCamera(K, np.eye(3), np.zeros(3))
    c, s = np.cos(np.pi / 3), np.sin(np.pi / 3)
    normal = np.array([s, 0, -c])  # towards the camera, 60 degrees off the optical axis
    u, v = np.array([c, 0, s]), np.array([0, 1.0, 0])
    quad = np.array([[0, 0, 3.0]]) + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) @ np.stack(
        [u, v]
    )
    assert np.allclose(quad @ normal, quad[0] @ normal)
    out = render_rgbd(
        [ShadedMesh(quad, FACES, SolidColour((0.8, 0.8, 0.8)))],
        camera,
        SIZE,
        light=DirectionalLight(direction=normal, diffuse=1.0, ambient=0.1),
    )
    assert np.all(out["rgb"][out["silhouette"]] == round(255 * 0.8 * (0.1 + 1.0)))
    side = render_rgbd(
        [ShadedMesh(quad, FACES, SolidColour((0.8, 0.8, 0.8)))],
        camera,
        SIZE,
        light=DirectionalLight(direction=(0, 0, -1), diffuse=1.0, ambient=0.1),
    )
    assert np.all(np.abs(side["rgb"][side["silhouette"]].astype(int) - 255 * 0.8 * 0.6) <= 1)


def test_headlight_shades_a_sphere_by_the_angle_to_the_viewing_ray():
    sphere = trimesh.creation.icosphere(4, radius=1.0)
    camera = OrthographicCamera(25.0, np.eye(3), np.array([40.0, 30.0]))
    out = render_rgbd(
        [ShadedMesh(sphere.vertices, sphere.faces, SolidColour((1.0, 1.0, 1.0)))],
        camera,
        SIZE,
        light=DirectionalLight(diffuse=1.0, ambient=0.0),
    )
    rows, cols = np.nonzero(ndimage.binary_erosion(out["silhouette"], iterations=2))
    r2 = ((cols - 40.0) ** 2 + (rows - 30.0) ** 2) / 25.0**2
    expected = 255 * np.sqrt(1 - r2)  # n . view = z on the unit sphere
    assert np.abs(out["rgb"][rows, cols, 0] - expected).max() < 4


def test_uv_texture_of_texel_centres_reproduces_the_photograph():
    tex = texture_photo("coffee")[100 : 100 + SIZE[0], 200 : 200 + SIZE[1]]
    uv = np.array([[0.0, 0], [1, 0], [1, 1], [0, 1]])
    out = render_rgbd(
        [ShadedMesh(image_quad(), FACES, UVTexture(tex, uv))],
        identity_ortho(),
        SIZE,
        light=DirectionalLight(diffuse=0.75, ambient=0.25),
    )
    assert np.abs(out["rgb"].astype(int) - photo("coffee")[100:160, 200:280]).max() <= 1


def test_sample_texture_is_bilinear_and_wraps():
    rng = np.random.default_rng(0)
    image = rng.random((5, 7, 3))
    r, c = np.meshgrid(np.arange(5), np.arange(7), indexing="ij")
    centres = np.stack([(c + 0.5) / 7, (r + 0.5) / 5], -1)
    np.testing.assert_allclose(sample_texture(image, centres), image, atol=1e-6)
    np.testing.assert_allclose(sample_texture(image, centres + [2.0, -1.0]), image, atol=1e-6)
    between = sample_texture(image, [[(1 + 0.5 + 0.25) / 7, (3 + 0.5) / 5]])[0]
    np.testing.assert_allclose(between, 0.75 * image[3, 1] + 0.25 * image[3, 2], atol=1e-6)
    edge = sample_texture(image, [[0.0, 0.0]])[0]  # the corner between texels [-1, -1] and [0, 0]
    np.testing.assert_allclose(edge, image[[0, 0, -1, -1], [0, -1, 0, -1]].mean(0), atol=1e-6)


def test_vertex_colours_interpolate_barycentrically():
    colours = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]])
    out = render_rgbd(
        [ShadedMesh(image_quad(), FACES, VertexColours(colours))],
        identity_ortho(),
        SIZE,
        light=DirectionalLight(diffuse=0.0, ambient=1.0),
    )
    h, w = SIZE
    t, s = np.meshgrid((np.arange(h) + 0.5) / h, (np.arange(w) + 0.5) / w, indexing="ij")
    upper = s >= t  # face (0, 1, 2): b = (1 - s, s - t, t); face (0, 2, 3): (1 - t, s, t - s)
    bary = np.where(upper[..., None], np.stack([1 - s, s - t, t, 0 * s], -1),
                    np.stack([1 - t, 0 * s, s, t - s], -1))  # fmt: skip
    expected = 255 * bary @ colours
    assert np.abs(out["rgb"] - expected).max() <= 0.5 + 1e-3


def test_cylindrical_uv_matches_angle_and_height():
    axis = np.array([1.0, 2.0, 2.0]) / 3
    origin = np.array([0.1, -0.2, 0.3])
    e1 = np.array([1.0, 0, 0]) - axis * axis[0]
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    theta = np.linspace(-3.0, 3.0, 7)
    height = np.linspace(-0.5, 0.5, 7)
    radius = 0.2
    points = (
        origin
        + height[:, None] * axis
        + radius * (np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2)
    )
    uv = cylindrical_uv(points, origin, axis * 5, period=0.25, repeats=3)
    np.testing.assert_allclose(uv[:, 0], 3 * theta / (2 * np.pi), atol=1e-9)
    np.testing.assert_allclose(uv[:, 1], height / 0.25, atol=1e-9)


def test_cylindrical_texture_is_mapped_per_pixel_across_the_seam():
    """A ramp texture (value = u mod 1) on a cylinder seen from the seam side: every pixel shows
    the angle of its own surface point, also on the faces that straddle theta = +-pi, where u
    jumps from 1/2 to -1/2 (per-vertex texture coordinates would smear the ramp over those)."""
    cylinder = trimesh.creation.cylinder(radius=0.5, height=1.0, sections=48)  # axis z
    ramp = np.broadcast_to(((np.arange(256) + 0.5) / 256)[None, :, None], (4, 256, 3))
    material = CylindricalTexture(ramp, (0, 0, 0), (0, 0, 2), period=1.0)
    R = np.array([[0.0, 1, 0], [0, 0, 1], [1, 0, 0]])  # looking along +x at the -x side
    camera = OrthographicCamera(50.0, R, np.array([40.0, 30.0]))
    out = render_rgbd(
        [ShadedMesh(cylinder.vertices, cylinder.faces, material)],
        camera,
        SIZE,
        light=DirectionalLight(diffuse=0.0, ambient=1.0),
    )
    rows, cols = np.nonzero(ndimage.binary_erosion(out["silhouette"], iterations=2))
    cam = np.c_[(cols - 40.0) / 50, (rows - 30.0) / 50, out["depth"][rows, cols]]
    world = cam @ R  # R^T applied to each camera-frame point
    theta = np.arctan2(world[:, 1], world[:, 0])
    assert (theta > 2.8).sum() > 50 and (theta < -2.8).sum() > 50  # both sides of the seam
    u = theta / (2 * np.pi) % 1.0  # the ramp's own wrap, u = 0, is on the far side
    assert np.abs(out["rgb"][rows, cols, 0] - 255 * u).max() <= 1.5


def test_background_photo_and_composite():
    back = background_photo("chelsea", SIZE)
    assert back.shape == (*SIZE, 3) and back.dtype == np.uint8
    quad = image_quad(margin=-10.0)  # inset by 10 px on every side
    out = render_rgbd(
        [ShadedMesh(quad, FACES, SolidColour((1.0, 0, 0)), labels=5)],
        identity_ortho(),
        SIZE,
        background=back,
    )
    m = out["silhouette"]
    assert m.sum() == (SIZE[0] - 21) * (SIZE[1] - 21)
    assert np.array_equal(out["rgb"][~m], back[~m])
    assert np.all(out["labels"][m] == 5) and np.all(out["labels"][~m] == -1)
    assert np.all(np.isinf(out["depth"][~m]))


def test_pixel_noise_statistics_and_determinism():
    grey = np.full((200, 200, 3), 128, np.uint8)
    noisy = add_pixel_noise(grey, 6.0, np.random.default_rng(7))
    residual = noisy.astype(float) - 128
    assert abs(residual.mean()) < 0.1
    assert abs(residual.std() - np.sqrt(6.0**2 + 1 / 12)) < 0.1  # plus rounding noise
    assert np.array_equal(noisy, add_pixel_noise(grey, 6.0, np.random.default_rng(7)))
    assert not np.array_equal(noisy, add_pixel_noise(grey, 6.0, np.random.default_rng(8)))


def test_motion_blur_spreads_a_point_along_a_line():
    dot = np.zeros((31, 31), np.uint8)
    dot[15, 15] = 252
    for angle, axis in ((0.0, 1), (90.0, 0)):
        out = motion_blur(dot, 7, angle)
        rows, cols = np.nonzero(out)
        line = cols if axis == 1 else rows
        assert len(rows) == 7 and np.ptp(line) == 6 and np.all(out[rows, cols] == 36)
    diagonal = np.nonzero(motion_blur(dot, 5, 45.0))
    assert np.array_equal(diagonal[0] - 15, diagonal[1] - 15)


def test_defocus_blur_matches_scipy_gaussian_filter():
    image = np.random.default_rng(1).integers(0, 256, (40, 50, 3)).astype(np.uint8)
    out = defocus_blur(image, 1.5).astype(float)
    ref = ndimage.gaussian_filter(image.astype(float), (1.5, 1.5, 0), mode="reflect", truncate=3)
    assert np.abs(out - ref)[5:-5, 5:-5].max() <= 1.5


def test_adjust_lighting_hand_values():
    rgb = np.array([[[100, 200, 10]]], np.uint8)
    assert adjust_lighting(rgb, 1.5, -10).tolist() == [[[140, 255, 5]]]
    assert adjust_lighting(rgb, (1.0, 0.5, 2.0)).tolist() == [[[100, 100, 20]]]


def test_depth_noise_follows_the_quadratic_model():
    depth = np.full((300, 300), 2.4)
    depth[0, :5] = np.inf
    noisy = add_depth_noise(depth, np.random.default_rng(3))
    expected = 0.0012 + 0.0019 * (2.4 - 0.4) ** 2
    residual = noisy[1:] - depth[1:]
    assert abs(residual.std() / expected - 1) < 0.02 and abs(residual.mean()) < 2e-4
    assert np.all(np.isinf(noisy[0, :5]))
    again = add_depth_noise(depth, np.random.default_rng(3))
    assert np.array_equal(noisy, again)


def test_depth_holes_random_and_at_edges():
    depth = np.full((100, 100), 1.0)
    depth[:, 50:] = 3.0
    holes = add_depth_holes(depth, np.random.default_rng(4), 0.1)
    assert abs(np.isnan(holes).mean() - 0.1) < 0.01
    edges = add_depth_holes(depth, np.random.default_rng(4), 0.0, edge_jump=0.5)
    assert np.array_equal(np.nonzero(np.isnan(edges).any(0))[0], [49, 50])
    assert np.all(np.isnan(edges[:, 49:51]))


def test_16_bit_depth_round_trip():
    depth = np.array([[0.0004, 0.0006, 1.2344, 1.2346], [65.535, 65.536, np.inf, np.nan]])
    mm = encode_depth_mm(depth)
    assert mm.dtype == np.uint16
    assert mm.tolist() == [[0, 1, 1234, 1235], [65535, 0, 0, 0]]
    back = decode_depth_mm(mm)
    valid = mm > 0
    assert np.all(np.abs(back[valid] - depth[valid]) <= 0.0005 + 1e-7)
    assert np.all(np.isnan(back[~valid]))
    rng = np.random.default_rng(5)
    z = rng.uniform(0.3, 8.0, (50, 50))
    assert np.abs(decode_depth_mm(encode_depth_mm(z)) - z).max() <= 0.0005 + 1e-6


def test_lambert_clamps_light_from_behind():
    n = np.array([[0.0, 0, 1], [0, 0, 1]])
    out = lambert([[0.5, 0.5, 0.5]] * 2, n, [[0, 0, 1], [0, 0, -1]], DirectionalLight())
    np.testing.assert_allclose(out, [[0.5] * 3, [0.1] * 3], atol=1e-6)


def test_bad_input_is_rejected_with_the_argument_named():
    quad = ShadedMesh(image_quad(), FACES, SolidColour((1, 0, 0)))
    cam = identity_ortho()
    rgb = np.zeros((4, 4, 3), np.uint8)
    cases = [
        (
            lambda: render_rgbd([quad._replace(material=SolidColour((2, 0, 0)))], cam, SIZE),
            r"meshes\[0\]\.material\.colour",
        ),
        (
            lambda: render_rgbd(
                [quad._replace(material=VertexColours(np.zeros((3, 3))))], cam, SIZE
            ),
            r"meshes\[0\]\.material\.colours",
        ),
        (lambda: render_rgbd([quad._replace(material="red")], cam, SIZE), r"meshes\[0\]\.material"),
        (
            lambda: render_rgbd([quad], cam, SIZE, background=np.zeros((5, 5, 3), np.uint8)),
            "background",
        ),
        (
            lambda: render_rgbd([quad], cam, SIZE, light=DirectionalLight(direction=(0, 0, 0))),
            "light.direction",
        ),
        (
            lambda: render_rgbd([quad], cam, SIZE, light=DirectionalLight(ambient=-1)),
            "light.ambient",
        ),
        (lambda: render_rgbd([(quad.vertices, quad.faces)], cam, SIZE), r"meshes\[0\]"),
        (lambda: add_pixel_noise(rgb, 2.0, 123), "rng"),
        (lambda: add_pixel_noise(rgb.astype(float), 2.0, np.random.default_rng()), "rgb"),
        (lambda: motion_blur(rgb, 4, 0.0), "length"),
        (lambda: defocus_blur(rgb, 0.0), "sigma"),
        (lambda: add_depth_holes(np.ones((3, 3)), np.random.default_rng(), 1.5), "fraction"),
        (lambda: decode_depth_mm(np.ones((3, 3))), "depth_mm"),
        (lambda: photo("lena"), "name"),
        (lambda: cylindrical_uv(np.zeros((2, 3)), (0, 0, 0), (0, 0, 0), 1.0), "axis"),
        (lambda: sample_texture(np.ones((4, 4, 3)) * 2, [[0.5, 0.5]]), "image"),
    ]
    for call, name in cases:
        with pytest.raises(ValueError, match=name):
            call()
