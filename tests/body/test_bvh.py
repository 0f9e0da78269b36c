"""jaxpose.body.bvh: hand-written files checked against scipy-built transforms, the real CMU
headers, and malformed files whose errors must name the file and line."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxpose.body import bvh
from jaxpose.data import data_path

# A 3-channel root, a 6-channel non-root joint with interleaved position channels, a joint with
# two rotation channels, an End Site, braces on the name line, tabs and CRLF line ends.
TINY = (
    "HIERARCHY\r\n"
    "ROOT base\r\n{\r\n"
    "\tOFFSET 1 2 3\r\n"
    "\tCHANNELS 3 Zrotation Xrotation Yrotation\r\n"
    "\tJOINT slider {\r\n"
    "\t\tOFFSET 0 10 0\r\n"
    "\t\tCHANNELS 6 Yrotation Zposition Xrotation Xposition Zrotation Yposition\r\n"
    "\t\tJOINT tip\r\n\t\t{\r\n"
    "\t\t\tOFFSET 0 0 5\r\n"
    "\t\t\tCHANNELS 2 Xrotation Zrotation\r\n"
    "\t\t\tEnd Site\r\n\t\t\t{\r\n\t\t\t\tOFFSET 2 0 0\r\n\t\t\t}\r\n"
    "\t\t}\r\n"
    "\t}\r\n"
    "}\r\n"
    "MOTION\r\n"
    "Frames:\t2\r\n"
    "Frame Time: 0.05\r\n"
    "10 20 30  40 1 50 2 60 3  70 80\r\n"
    "-5 0 15  0 0 90 0 0 0  -30 45\r\n"
)


def _write(tmp_path, text, name="clip.bvh"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_tiny_structure(tmp_path):
    data = bvh.read_bvh(_write(tmp_path, TINY))
    assert data.joint_names == ("base", "slider", "tip", "tip_end")
    assert data.parents == (-1, 0, 1, 2)
    assert data.channels[1] == tuple(
        "Yrotation Zposition Xrotation Xposition Zrotation Yposition".split()
    )
    assert data.channels[3] == ()
    assert data.channel_starts == (0, 3, 9, 11)
    assert data.motion.shape == (2, 11) and data.frame_time == 0.05
    np.testing.assert_array_equal(data.offsets[3], [2, 0, 0])


def test_tiny_forward_kinematics_against_scipy(tmp_path):
    data = bvh.read_bvh(_write(tmp_path, TINY))
    got = bvh.bvh_forward_kinematics(data)
    for f, row in enumerate(data.motion):
        r_base = Rotation.from_euler("ZXY", row[0:3], degrees=True)
        # slider: rotations Y, X, Z in that order; positions X=row[6], Y=row[8], Z=row[4].
        r_slider = Rotation.from_euler("YXZ", row[[3, 5, 7]], degrees=True)
        t_slider = np.array([0, 10, 0]) + row[[6, 8, 4]]
        r_tip = Rotation.from_euler("XZ", row[9:11], degrees=True)
        p_base = np.array([1, 2, 3])
        p_slider = p_base + r_base.apply(t_slider)
        p_tip = p_slider + (r_base * r_slider).apply([0, 0, 5])
        p_end = p_tip + (r_base * r_slider * r_tip).apply([2, 0, 0])
        want = np.stack([p_base, p_slider, p_tip, p_end])
        np.testing.assert_allclose(got.positions[f], want, atol=1e-4)
        np.testing.assert_allclose(
            got.rotations[f, 2], (r_base * r_slider * r_tip).as_matrix(), atol=1e-5
        )
        np.testing.assert_allclose(got.rotations[f, 3], got.rotations[f, 2], atol=0)


@pytest.mark.parametrize("order", ["ZYX", "ZXY", "XYZ"])
def test_rotation_channel_order(tmp_path, order):
    channels = " ".join(f"{a}rotation" for a in order)
    text = (
        f"HIERARCHY\nROOT r\n{{\nOFFSET 0 0 0\nCHANNELS 3 {channels}\n"
        "End Site\n{\nOFFSET 0 1 2\n}\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n25 -60 110\n"
    )
    got = bvh.bvh_forward_kinematics(bvh.read_bvh(_write(tmp_path, text)))
    rot = Rotation.from_euler(order, [25, -60, 110], degrees=True)
    np.testing.assert_allclose(got.rotations[0, 0], rot.as_matrix(), atol=1e-5)
    np.testing.assert_allclose(got.positions[0, 1], rot.apply([0, 1, 2]), atol=1e-5)


@pytest.mark.requires_data
def test_real_headers():
    mb2 = bvh.read_bvh(data_path("cmu_mocap", "bvh_mb2", "01_01.bvh"))
    assert len(mb2.joint_names) == 31 + 7 and mb2.motion.shape == (2752, 96)
    assert mb2.channels[0] == tuple(
        "Xposition Yposition Zposition Zrotation Yrotation Xrotation".split()
    )
    np.testing.assert_allclose(mb2.frame_time, 1 / 120, rtol=1e-4)
    # The mb2 reference frame 0: integer angles (the README's +-17, +-5 ...).
    assert np.all(mb2.motion[0, 6:] == np.round(mb2.motion[0, 6:]))
    daz = bvh.read_bvh(data_path("cmu_mocap", "bvh_daz", "10_04.bvh"))  # CRLF file
    assert len(daz.joint_names) == 43 + 14 and daz.motion.shape == (550, 132)
    assert daz.channels[1] == ("Zrotation", "Xrotation", "Yrotation")
    mx = bvh.read_bvh(data_path("cmu_mocap", "bvh_max", "131_01.bvh"))
    arm = mx.joint_names.index("LeftElbow")
    assert mx.channels[arm] == ("Zrotation", "Xrotation", "Yrotation")  # mixed orders per file
    assert mx.channels[mx.joint_names.index("LeftHip")] == ("Zrotation", "Yrotation", "Xrotation")


def _lines(text):
    return text.replace("\r\n", "\n").split("\n")


@pytest.mark.parametrize(
    "edit, line, message",
    [
        (lambda ls: ls[:-2] + [""], 23, "truncated"),  # one motion row missing
        (lambda ls: ls[:-1] + [ls[-2], ""], 25, "overlong"),  # one row too many
        (lambda ls: ls[:22] + ["10 20 30 40 1 50 2 60 3 70"] + ls[23:], 23, "expected 11"),
        (lambda ls: ls[:23] + ["-5 0 15 0 abc 90 0 0 0 -30 45"] + ls[24:], 24, "non-numeric"),
        (lambda ls: ls[:23] + ["-5 0 15 0 0 nan 0 0 0 -30 45"] + ls[24:], 24, "non-finite"),
        (lambda ls: ls[:3] + ["\tOFSET 1 2 3"] + ls[4:], 4, "unknown keyword 'OFSET'"),
        (lambda ls: ls[:4] + ["\tCHANNELS 3 Zrotation Wrotation Yrotation"] + ls[5:], 5, "Wrot"),
        (lambda ls: ls[:18] + ls[19:], 19, "unbalanced braces"),  # the root's closing brace
        (lambda ls: ls[:13] + ls[14:], 14, "expected '{'"),  # an End Site's opening brace
        (lambda ls: ls[:20] + ["Frames: x"] + ls[21:], 21, "Frames"),
        (lambda ls: ls[:19], 19, "missing MOTION"),
        (lambda ls: ["HIERARCHY", "ROOT"] + ls[2:], 2, "expected a joint name"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path, edit, line, message):
    path = _write(tmp_path, "\n".join(edit(_lines(TINY))), name="bad.bvh")
    with pytest.raises(ValueError, match=message) as err:
        bvh.read_bvh(path)
    assert f"{path}:{line}:" in str(err.value)


def test_missing_file_and_bad_data(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.bvh"):
        bvh.read_bvh(tmp_path / "nope.bvh")
    with pytest.raises(ValueError, match="text"):
        bvh.parse_bvh(TINY.encode())
    with pytest.raises(ValueError, match="data"):
        bvh.bvh_forward_kinematics("not a BVHData")
