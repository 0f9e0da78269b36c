"""Scene folders: round trip, atomic writes, malformed folders."""

import json

import numpy as np
import pytest

from jaxpose.core.cameras import OrthographicCamera, PerspectiveCamera
from jaxpose.io import people_scene


def _cameras():
    rotation = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
    return [
        PerspectiveCamera([[500.0, 0, 32], [0, 510.0, 24], [0, 0, 1]], rotation, [0.1, -0.2, 3.0]),
        OrthographicCamera(120.0, np.eye(3), [32.0, 24.0]),
    ]


def _arrays(seed=0, views=2, frames=3, size=(48, 64)):
    rng = np.random.default_rng(seed)
    shape = (views, frames, *size)
    rgb = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    masks = rng.random(shape) > 0.5
    labels = np.where(masks, rng.integers(0, 15, shape), -1)
    truth = {"joints_3d": rng.normal(size=(frames, 21, 3)).astype(np.float32)}
    return rgb, masks, labels, truth


def _write_default(out):
    rgb, masks, labels, truth = _arrays()
    return people_scene.write_scene(out, meta={}, cameras=_cameras(), rgb=rgb, masks=masks,
                                labels=labels, ground_truth=truth)  # fmt: skip


def test_round_trip(tmp_path):
    rgb, masks, labels, truth = _arrays()
    cameras = _cameras()
    plates = np.random.default_rng(5).integers(0, 256, (2, 48, 64, 3), dtype=np.uint8)
    out = people_scene.write_scene(
        tmp_path / "scene",
        meta={"clip": "01_01", "seed": 3},
        cameras=cameras,
        rgb=rgb,
        masks=masks,
        labels=labels,
        ground_truth=truth,
        backgrounds=plates,
    )
    scene = people_scene.read_scene(out)
    assert scene.n_views == 2 and scene.n_frames == 3 and scene.image_size == (48, 64)
    assert scene.meta["clip"] == "01_01" and scene.meta["seed"] == 3
    for view in range(2):
        for frame in range(3):
            np.testing.assert_array_equal(scene.rgb(view, frame), rgb[view, frame])
            np.testing.assert_array_equal(scene.mask(view, frame), masks[view, frame])
            np.testing.assert_array_equal(scene.labels(view, frame), labels[view, frame])
        np.testing.assert_array_equal(scene.background(view), plates[view])
    np.testing.assert_array_equal(scene.ground_truth["joints_3d"], truth["joints_3d"])
    points = np.random.default_rng(1).normal(size=(10, 3))
    for original, loaded in zip(cameras, scene.cameras, strict=True):
        assert type(loaded) is type(original)
        np.testing.assert_allclose(loaded.project(points), original.project(points), rtol=1e-6)
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):

    def broken_savez(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(people_scene.np, "savez_compressed", broken_savez)
    with pytest.raises(OSError, match="disk full"):
        _write_default(tmp_path / "scene")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: a.update(cameras=a["cameras"][:1]), "cameras: expected 2"),
        (lambda a: a.update(rgb=a["rgb"].astype(np.float32)), "rgb: expected"),
        (lambda a: a.update(masks=a["masks"][:, :2]), "masks: expected shape"),
        (lambda a: a.update(labels=a["labels"] + 300), "labels: expected values"),
        (lambda a: a.update(backgrounds=np.zeros((2, 4, 4, 3), np.uint8)), "backgrounds: exp"),
    ],
)
def test_bad_arguments(tmp_path, change, message):
    rgb, masks, labels, truth = _arrays()
    args = dict(
        meta={}, cameras=_cameras(), rgb=rgb, masks=masks, labels=labels, ground_truth=truth
    )
    change(args)
    with pytest.raises(ValueError, match=message):
        people_scene.write_scene(tmp_path / "scene", **args)
    assert list(tmp_path.iterdir()) == []


def test_existing_folder_is_refused(tmp_path):
    (tmp_path / "scene").mkdir()
    (tmp_path / "scene" / "keep.txt").write_text("x")
    with pytest.raises(ValueError, match="out: .* already exists"):
        _write_default(tmp_path / "scene")


def test_malformed_folders(tmp_path):
    with pytest.raises(FileNotFoundError, match="scene.json"):
        people_scene.read_scene(tmp_path)
    (tmp_path / "scene.json").write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        people_scene.read_scene(tmp_path)
    (tmp_path / "scene.json").write_text(json.dumps({"format": "other"}))
    with pytest.raises(ValueError, match="format must be"):
        people_scene.read_scene(tmp_path)
    header = {
        "format": people_scene.SCENE_FORMAT,
        "version": 1,
        "image_size": [4, 4],
        "n_frames": 1,
        "cameras": [{"kind": "fisheye"}],
    }
    (tmp_path / "scene.json").write_text(json.dumps(header))
    with pytest.raises(ValueError, match=r"cameras\[0\]: kind must be"):
        people_scene.read_scene(tmp_path)
