"""People scenes: ground truth consistent with the pixels, determinism, the CLI."""

import numpy as np
import pytest

from jaxpose import cli
from jaxpose.body.joints import JOINT_INDEX
from jaxpose.body.mocap import CLIPS, load_clip
from jaxpose.io import people_scene
from jaxpose.synth import people

SMALL = people.SceneOptions(views=4, image_size=(120, 160))
INTERIOR = ("pelvis", "spine", "neck", "l_elbow", "r_elbow", "l_knee", "r_knee", "l_hip", "r_hip")
pytestmark = pytest.mark.requires_data  # every scene poses a real clip (10_04)


@pytest.fixture(scope="module")
def walk():
    return load_clip([c for c in CLIPS if c.name == "10_04"][0].path)


@pytest.fixture(scope="module")
def scene(walk):
    return people.render_scene(walk, "40:46:3", seed=7, options=SMALL)


@pytest.mark.slow
def test_shapes_and_meta(scene):
    assert scene.rgb.shape == (4, 2, 120, 160, 3) and scene.rgb.dtype == np.uint8
    assert scene.masks.shape == scene.labels.shape == (4, 2, 120, 160)
    assert scene.backgrounds.shape == (4, 120, 160, 3)
    assert scene.ground_truth["joints_3d"].shape == (2, 21, 3)
    assert scene.ground_truth["joints_2d"].shape == (4, 2, 21, 2)
    assert scene.meta["frames"] == [40, 43]
    assert scene.meta["frame_time"] == pytest.approx(3 / 120)
    assert len(set(scene.meta["appearance"]["backgrounds"])) == 4


@pytest.mark.slow
def test_joints_2d_are_the_projections_of_joints_3d(scene):
    joints = scene.ground_truth["joints_3d"].astype(np.float64)
    for v, camera in enumerate(scene.cameras):
        P = np.asarray(camera.projection_matrix(), np.float64)
        homogeneous = np.concatenate([joints, np.ones(joints.shape[:-1] + (1,))], -1) @ P.T
        pixels = homogeneous[..., :2] / homogeneous[..., 2:]
        np.testing.assert_allclose(scene.ground_truth["joints_2d"][v], pixels, atol=1e-3)
        np.testing.assert_allclose(scene.ground_truth["joint_depth"][v], homogeneous[..., 2],
                                   rtol=1e-5)  # fmt: skip


@pytest.mark.slow
def test_interior_joints_fall_on_the_silhouette(scene):
    """Joints lie inside the body, so their projections are on its silhouette in every view."""
    index = [JOINT_INDEX[n] for n in INTERIOR]
    pixels = np.rint(scene.ground_truth["joints_2d"][:, :, index]).astype(int)
    on = []
    for v in range(4):
        for f in range(2):
            x, y = pixels[v, f].T
            assert ((x >= 0) & (x < 160) & (y >= 0) & (y < 120)).all(), "subject out of frame"
            on.append(scene.masks[v, f, y, x])
    assert np.mean(on) >= 0.97


@pytest.mark.slow
def test_silhouette_differs_from_the_background_plate(scene):
    """Outside the silhouette the image is the plate (up to sensor noise, blur, light drift)."""
    for v in range(4):
        for f in range(2):
            diff = np.abs(scene.rgb[v, f].astype(float) - scene.backgrounds[v].astype(float))
            outside = ~scene.masks[v, f]
            assert np.median(diff[outside]) < 20
            assert scene.masks[v, f].mean() > 0.02


@pytest.mark.slow
def test_labels_cover_exactly_the_silhouette(scene):
    np.testing.assert_array_equal(scene.labels >= 0, scene.masks)
    assert scene.labels.max() <= people.BACKPACK_LABEL


@pytest.mark.slow
def test_deterministic_for_a_seed(walk, scene):
    again = people.render_scene(walk, "40:46:3", seed=7, options=SMALL)
    np.testing.assert_array_equal(again.rgb, scene.rgb)
    for name, value in scene.ground_truth.items():
        np.testing.assert_array_equal(again.ground_truth[name], value)
    other = people.render_scene(walk, "40:46:3", seed=8, options=SMALL)
    assert not np.array_equal(other.rgb, scene.rgb)


def test_cli_writes_a_readable_scene(tmp_path, capsys):
    out = tmp_path / "scene"
    code = cli.main(["synth", "people", "--clip", "10_04", "--frames", "10:12", "--views", "1",
                     "--size", "160x120", "--out", str(out), "--quiet", "--seed", "3"])  # fmt: skip
    assert code == 0
    scene = people_scene.read_scene(out)
    assert scene.n_views == 1 and scene.n_frames == 2 and scene.image_size == (120, 160)
    assert scene.meta["clip"] == "10_04" and scene.meta["seed"] == 3
    assert scene.rgb(0, 1).shape == (120, 160, 3)
    assert scene.ground_truth["model_part10_quaternions"].shape == (2, 10, 4)
    assert scene.ground_truth["model_elliptic_dof"].shape == (2, 22)


@pytest.mark.parametrize(
    "extra, message",
    [
        (["--frames", "5:2"], "frames: expected 0 <= A < B"),
        (["--frames", "x"], "frames: expected A:B"),
        (["--clip", "no_such_trial"], "--clip"),
        (["--size", "big"], "--size"),
        (["--views", "0"], "options.views"),
    ],
)
def test_cli_bad_input_is_one_line_exit_2(tmp_path, capsys, extra, message):
    args = {"--clip": "10_04", "--frames": "0:2", "--views": "1", "--size": "160x120",
            "--out": str(tmp_path / "scene")}  # fmt: skip
    for flag, value in zip(extra[::2], extra[1::2], strict=True):
        args[flag] = value
    argv = ["synth", "people", "--quiet"] + [x for kv in args.items() for x in kv]
    assert cli.main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and message in err
    assert not (tmp_path / "scene").exists()
