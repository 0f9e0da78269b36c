"""jaxpose.body.mocap on every real clip: frame counts (data README table), units, Y up, the
semantic joint maps, the 01_01 BVH/AMC cross-check, malformed input, and the split."""

import time

import numpy as np
import pytest

from jaxpose.body import mocap
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS

pytestmark = pytest.mark.requires_data

# Frames per trial as stored in each file (data README section 1.1); mb2 loses frame 0.
README_FRAMES = {
    "01_01": 2752, "11_01": 597, "131_01": 994, "131_03": 1102, "10_01": 802, "10_04": 550,
    "14_07": 2219, "14_12": 2754, "14_17": 2501, "14_21": 1218, "14_27": 2153, "14_33": 1388,
    "88_01": 203, "88_03": 355, "88_05": 150, "88_06": 231, "88_07": 157, "10_03": 363,
    "10_06": 573, "14_04": 760, "14_08": 2626, "14_18": 3176, "14_22": 1218, "88_08": 290,
    "88_09": 377, "60_05": 1678, "61_05": 1678,
}  # fmt: skip
FILE_JOINTS = {"mb2": 31, "max": 31, "daz": 43, "asf": 31}  # without end sites
END_SITES = {"mb2": 7, "max": 7, "daz": 14 + 1, "asf": 7}  # daz: + the virtual head_end
J = JOINT_INDEX
LEGS_AND_SPINE = ["pelvis", "spine", "l_hip", "l_knee", "l_ankle", "l_toe"]
LEGS_AND_SPINE += ["r_hip", "r_knee", "r_ankle", "r_toe"]
ABOVE_NECK = ["head", "head_top", "l_shoulder", "l_elbow", "l_wrist"]
ABOVE_NECK += ["r_shoulder", "r_elbow", "r_wrist"]


@pytest.fixture(scope="module")
def loaded():
    """Every catalogued clip, loaded once; prints the per-clip load time (pytest -s)."""
    out = {}
    for info in mocap.CLIPS:
        start = time.perf_counter()
        out[info.name, info.skeleton] = info.load()
        print(f"load {info.name:7s} {info.skeleton}: {time.perf_counter() - start:.2f} s")
    return out


def test_every_clip_loads(loaded):
    assert len(loaded) == len(mocap.CLIPS) == 28
    for (name, skeleton), clip in loaded.items():
        lead_in = {"mb2": 1, "daz": 4 if name in ("60_05", "61_05") else 5}.get(skeleton, 0)
        frames = README_FRAMES[name] - lead_in - (name == "01_01" and skeleton == "asf")
        assert clip.positions.shape == (frames, len(clip.joint_names), 3), name
        assert clip.rotations.shape == (frames, len(clip.joint_names), 3, 3)
        assert clip.positions.dtype == np.float32 and clip.rotations.dtype == np.float32
        assert np.all(np.isfinite(clip.positions)) and np.all(np.isfinite(clip.rotations))
        ends = [n for n in clip.joint_names if n.endswith("_end")]
        assert len(clip.joint_names) - len(ends) == FILE_JOINTS[skeleton], name
        assert len(ends) == END_SITES[skeleton] and clip.skeleton == skeleton
        assert len(clip.parents) == len(clip.joint_names)
        assert clip.joints().shape == (frames, len(SEMANTIC_JOINTS), 3)


def test_units_are_metres(loaded):
    for (name, _), clip in loaded.items():
        joints = clip.joints()
        # Subjects start standing (hip-centre height of a grown person), except acrobatics that
        # start mid-move (88_05 cartwheel) and the seated motorcycle pose 88_03.
        if name not in ("88_03", "88_05"):
            assert 0.78 < joints[0, J["pelvis"], 1] < 1.1, name
        # Feet on the ground (Y = 0 floor), give or take a few cm of marker placement; the 88_03
        # subject sits on a motorcycle the whole clip, feet off the floor.
        if name != "88_03":
            assert abs(np.min(joints[:, [J["l_toe"], J["r_toe"], J["l_ankle"]], 1])) < 0.07, name
        # Bones are rigid: the shin length does not change over the clip.
        shin = np.linalg.norm(joints[:, J["l_knee"]] - joints[:, J["l_ankle"]], axis=-1)
        assert 0.3 < shin.mean() < 0.5 and shin.std() < 1e-4, name
    for skeleton in ("mb2", "asf"):
        thigh = loaded["01_01", skeleton].joints(["l_hip", "l_knee"])
        length = np.linalg.norm(thigh[:, 0] - thigh[:, 1], axis=-1)
        np.testing.assert_allclose(length, 0.404, atol=2e-3)

    # The salsa re-export, scaled by 1.28, has the cgspeed Daz figure's thigh exactly.
    def thigh(c):
        return np.linalg.norm(c.joints(["l_hip"])[0, 0] - c.joints(["l_knee"])[0, 0])

    salsa, daz = thigh(loaded["60_05", "daz"]), thigh(loaded["10_04", "daz"])
    np.testing.assert_allclose(salsa, daz, rtol=1e-4)


def test_y_up_and_left_right(loaded):
    for (name, skeleton), clip in loaded.items():
        joints = clip.joints()
        upright = joints[:, J["head"], 1] > joints[:, J["l_ankle"], 1]
        if clip.name in ("10_04", "131_01", "01_01", "14_12"):  # walks, jumps, standing work
            assert np.all(upright), (name, skeleton)
        # Subject's left is the pelvis frame's +X for every convention (rest pose faces +Z).
        pelvis_x = clip.rotations[:, clip.joint_index(["pelvis"])[0], :, 0]
        hips = np.einsum("fi,fi->f", joints[:, J["l_hip"]] - joints[:, J["r_hip"]], pelvis_x)
        assert np.all(hips > 0.05), (name, skeleton)


def test_frame_times(loaded):
    for (name, _), clip in loaded.items():
        want = 1 / 60 if name in ("60_05", "61_05") else 1 / 120
        np.testing.assert_allclose(clip.frame_time, want, rtol=1e-3)


def test_bvh_matches_amc_on_01_01(loaded):
    bvh, amc = loaded["01_01", "mb2"], loaded["01_01", "asf"]
    a, b = bvh.joints(), amc.joints()
    legs = [J[n] for n in LEGS_AND_SPINE]
    err = np.linalg.norm(a[:, legs] - b[:, legs], axis=-1)
    print(f"01_01 BVH vs AMC, pelvis/spine/legs: max {err.max() * 1e3:.3f} mm", end=", ")
    print(f"mean {err.mean() * 1e3:.3f} mm")
    assert err.max() < 2e-3 and err.mean() < 5e-4
    # mb2 drops the thorax bone: above it, joints agree relative to the neck base, and the neck
    # itself sits one thorax length (11.65 cm) lower.
    upper = [J[n] for n in ABOVE_NECK]
    rel = (a[:, upper] - a[:, [J["neck"]]]) - (b[:, upper] - b[:, [J["neck"]]])
    rel = np.linalg.norm(rel, axis=-1)
    print(f"01_01 upper body relative to the neck: max {rel.max() * 1e3:.3f} mm")
    assert rel.max() < 2e-3
    shift = np.linalg.norm(a[:, J["neck"]] - b[:, J["neck"]], axis=-1)
    np.testing.assert_allclose(shift, 2.06488 * mocap.CMU_METRES, atol=1e-3)
    # World orientations of corresponding joints agree too (both are rest-to-current rotations).
    ra = bvh.rotations[:, bvh.joint_index(LEGS_AND_SPINE)]
    rb = amc.rotations[:, amc.joint_index(LEGS_AND_SPINE)]
    cos = (np.einsum("fjik,fjik->fj", ra, rb) - 1) / 2
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() < 0.3


def test_unknown_and_mismatched_skeleton(tmp_path):
    path = tmp_path / "99_01.bvh"
    path.write_text(
        "HIERARCHY\nROOT Pelvis\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation Yrotation\n"
        "End Site\n{\nOFFSET 0 1 0\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n0 0 0\n"
    )
    with pytest.raises(ValueError, match="unknown skeleton") as err:
        mocap.load_clip(path)
    assert f"{path}:2:" in str(err.value)
    with pytest.raises(ValueError, match="skeleton"):
        mocap.load_clip(mocap.CLIPS[0].path, skeleton="daz")
    with pytest.raises(ValueError, match="skeleton"):
        mocap.load_clip(path, skeleton="vicon")
    with pytest.raises(FileNotFoundError, match="missing.bvh"):
        mocap.load_clip(tmp_path / "missing.bvh")
    amc = tmp_path / "98_01.amc"
    amc.write_text(":FULLY-SPECIFIED\n")
    with pytest.raises(FileNotFoundError, match="98.asf"):
        mocap.load_clip(amc)


def test_joints_selection(loaded):
    clip = loaded["10_04", "daz"]
    sub = clip.joints(["r_hand", "pelvis"])
    np.testing.assert_array_equal(sub[:, 1], clip.positions[:, clip.joint_names.index("hip")])
    np.testing.assert_array_equal(sub[:, 0], clip.positions[:, clip.joint_names.index("rMid1")])
    with pytest.raises(ValueError, match="names"):
        clip.joints(["nose"])
    # The virtual Daz head end sits above the head joint in the standing first frame.
    top, head = clip.joints(["head_top", "head"])[0]
    assert 0.05 < top[1] - head[1] < 0.1
    half = clip.subsample(2)
    assert half.num_frames == 273 and half.frame_time == pytest.approx(2 / 120)
    np.testing.assert_array_equal(half.positions[1], clip.positions[2])


def test_split_covers_classes_and_separates_trials():
    train, test = mocap.clips("train"), mocap.clips("test")
    assert len(train) + len(test) == len(mocap.CLIPS)
    assert not {c.name for c in train} & {c.name for c in test}
    for action in ("walk", "jump", "kick", "dance", "gesture", "everyday", "acrobatics"):
        assert mocap.clips("train", action) and mocap.clips("test", action), action
    assert {c.action for c in mocap.CLIPS} <= set(mocap.ACTIONS)
    assert {c.name for c in mocap.CLIPS} == set(README_FRAMES)
    for info in mocap.CLIPS:
        assert info.path.is_file()
    with pytest.raises(ValueError, match="split"):
        mocap.clips("validation")
    with pytest.raises(ValueError, match="action"):
        mocap.clips(action="run")


def test_load_split():
    acro = mocap.load_split("test", action="acrobatics", stride=3)
    assert [c.name for c in acro] == ["88_05", "88_07"]
    assert [c.num_frames for c in acro] == [49, 51]
    jumps = mocap.load_split("train", action="jump", stride=50)
    assert [(c.name, c.skeleton) for c in jumps] == [("01_01", "mb2"), ("14_07", "daz")]
    both = mocap.load_split("train", action="jump", stride=50, one_per_trial=False)
    assert len(both) == 3
    with pytest.raises(ValueError, match="stride"):
        mocap.load_split("test", stride=0)
    with pytest.raises(ValueError, match="split"):
        mocap.load_split(None)


def test_no_converter_lead_in_is_left(loaded):
    """Every clip starts with captured motion: no T-pose, no blend (the blend moves joints by
    0.2-1.5 m per 1/120 s frame; the fastest real start, the 88_05 cartwheel, by 0.12 m)."""
    for (name, _), clip in loaded.items():
        scale = clip.frame_time * 120.0  # 60 fps clips move twice as far per frame
        steps = np.linalg.norm(np.diff(clip.joints()[:6], axis=0), axis=-1).max(axis=-1)
        assert steps.max() < 0.15 * scale, (name, steps)
        first = clip.joints(["l_wrist", "r_wrist"])[0]
        assert np.linalg.norm(first[0] - first[1]) < 1.2, name  # the Daz T-pose spans 1.24 m
