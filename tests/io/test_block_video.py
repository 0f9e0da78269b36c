"""Tests of the block-video folder format (jaxpose.io.block_video)."""

import json

import cv2
import numpy as np
import pytest

from jaxpose.assembly.blocks import LIBRARY
from jaxpose.assembly.rig import RIG_INTRINSICS
from jaxpose.io import block_video as io
from jaxpose.synth import block_scripts as scripts
from jaxpose.synth import blocks as B


def _arrays(n=3, seed=0):
    rng = np.random.default_rng(seed)
    rgb = rng.integers(0, 256, (n, 240, 320, 3), dtype=np.uint8)
    depth = rng.uniform(400, 700, (n, 240, 320)).astype(np.float32)
    depth[:, :5] = np.nan
    labels = rng.integers(-2, 8, (n, 240, 320))
    return rgb, depth, labels


def test_round_trip(tmp_path):
    rgb, depth, labels = _arrays()
    out = io.write_block_video(
        tmp_path / "v",
        rgb=rgb,
        depth_mm=depth,
        keyframes=[0, 2],
        ground_truth={"x": 1},
        labels=labels,
    )
    video = io.read_block_video(out)
    assert video.n_frames == 3 and video.keyframes == (0, 2) and video.fps == 30.0
    assert video.intrinsics == RIG_INTRINSICS and video.library == LIBRARY
    np.testing.assert_allclose(video.intrinsics.K[0, 0], 268.9122)
    for t in range(3):
        np.testing.assert_array_equal(video.rgb(t), rgb[t])
        np.testing.assert_array_equal(video.labels(t), labels[t])
        got = video.depth_mm(t)
        np.testing.assert_array_equal(np.isnan(got), np.isnan(depth[t]))
        np.testing.assert_allclose(got[~np.isnan(got)], depth[t][~np.isnan(got)], atol=0.5)
    assert video.ground_truth() == {"x": 1}
    intr = json.loads((out / "intrinsics.json").read_text())
    assert set(intr) >= {"fx", "fy", "cx", "cy", "k1", "k2", "width", "height"}
    assert cv2.imread(str(out / "depth/000001.png"), cv2.IMREAD_UNCHANGED).dtype == np.uint16


def test_saved_video_ground_truth_states(tmp_path):
    config = scripts.VideoConfig(hold_frames=(4, 4), reach_frames=1)
    video = B.build_video("pyramid", "controlled", 2, config=config)
    folder = io.read_block_video(B.save_video(video, tmp_path / "v"))
    assert folder.n_frames == len(video.frame_states)
    assert folder.ground_truth_states() == list(video.states)
    assert folder.keyframes == tuple(video.keyframes.tolist())
    truth = folder.ground_truth()
    assert truth["frame_states"] == video.frame_states.tolist()
    np.testing.assert_array_equal(folder.labels(5), video.labels[5])


@pytest.fixture
def folder(tmp_path):
    rgb, depth, _ = _arrays()
    return io.write_block_video(tmp_path / "v", rgb=rgb, depth_mm=depth)


def test_missing_frame(folder):
    (folder / "depth" / "000001.png").unlink()
    with pytest.raises(FileNotFoundError, match="depth/000001.png"):
        io.read_block_video(folder)


def test_wrong_depth_dtype(folder):
    cv2.imwrite(str(folder / "depth" / "000002.png"), np.zeros((240, 320), np.uint8))
    with pytest.raises(ValueError, match="depth/000002.png.*16-bit"):
        io.read_block_video(folder)


def test_size_mismatch(folder):
    cv2.imwrite(str(folder / "rgb" / "000000.png"), np.zeros((100, 120, 3), np.uint8))
    with pytest.raises(ValueError, match="rgb/000000.png.*120x100"):
        io.read_block_video(folder)


def test_bad_intrinsics_and_keyframes(folder):
    (folder / "keyframes.json").write_text(json.dumps({"keyframes": [7]}))
    with pytest.raises(ValueError, match="keyframes.json"):
        io.read_block_video(folder)
    data = json.loads((folder / "intrinsics.json").read_text())
    del data["fy"]
    (folder / "intrinsics.json").write_text(json.dumps(data))
    with pytest.raises(ValueError, match="intrinsics.json.*fy"):
        io.read_block_video(folder)


def test_bad_arguments(tmp_path, folder):
    rgb, depth, _ = _arrays(2)
    with pytest.raises(ValueError, match="rgb"):
        io.write_block_video(tmp_path / "a", rgb=rgb[:, :100], depth_mm=depth)
    with pytest.raises(ValueError, match="depth_mm"):
        io.write_block_video(tmp_path / "b", rgb=rgb, depth_mm=depth[:1])
    with pytest.raises(ValueError, match="out"):
        io.write_block_video(folder, rgb=rgb, depth_mm=depth)


def test_nothing_half_written(tmp_path, monkeypatch):
    rgb, depth, _ = _arrays()
    calls = []

    def failing(path, image):
        calls.append(path)
        if len(calls) > 3:
            raise OSError("disk full")
        return cv2.imwrite(path, image)

    monkeypatch.setattr(io.cv2, "imwrite", failing)
    with pytest.raises(OSError, match="disk full"):
        io.write_block_video(tmp_path / "v", rgb=rgb, depth_mm=depth)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_write_block_videos_index(tmp_path):
    config = scripts.VideoConfig(hold_frames=(4, 4), reach_frames=1)
    out = B.write_block_videos(tmp_path / "set", "controlled", 2, seed=4, config=config)
    index = json.loads((out / "index.json").read_text())
    assert [v["dir"] for v in index["videos"]] == ["video_000", "video_001"]
    assert [v["target"] for v in index["videos"]] == ["tower", "cross_stack"]
    for entry in index["videos"]:
        assert io.read_block_video(out / entry["dir"]).n_frames == entry["n_frames"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["set"]


def test_cli_synth_blocks(tmp_path, capsys, monkeypatch):
    """The command's plumbing (the full-length presets are exercised by the benchmark)."""
    from jaxpose import cli

    short = scripts.VideoConfig(hold_frames=(4, 4), reach_frames=1)
    monkeypatch.setattr(scripts, "CONTROLLED", short)
    out = tmp_path / "videos"
    assert cli.main(["synth", "blocks", "--kind", "controlled", "--videos", "1", "--seed", "2",
                     "--out", str(out), "--quiet"]) == 0  # fmt: skip
    index = json.loads((out / "index.json").read_text())
    assert index["kind"] == "controlled" and len(index["videos"]) == 1
    video = io.read_block_video(out / index["videos"][0]["dir"])
    assert video.n_frames == index["videos"][0]["n_frames"]
    assert video.depth_mm(0).shape == (240, 320)
    assert cli.main(["synth", "blocks", "--videos", "1", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "out:" in err[0]
