"""jaxpose.body.asf_amc: a hand-computed Acclaim chain, scipy-built references, the CMU files
and malformed files whose errors must name the file and line."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from jaxpose.body import asf_amc as aa
from jaxpose.data import data_path

ASF = """# a comment line
:version 1.10
:name tiny
:units
  mass 1.0
  length 0.45
  angle deg
:root
   order TX TY TZ RX RY RZ
   axis XYZ
   position 0 0 0
   orientation 0 0 0
:bonedata
  begin
     id 1
     name upper
     direction 0 0 1
     length 1
     axis 0 0 90 XYZ
    dof rx
    limits (-180.0 180.0)
  end
  begin
     id 2
     name lower
     direction 1 0 0
     length 2
     axis 0 0 0 XYZ
    dof ry rz
    limits (-180 180)
           (-180 180)
  end
:hierarchy
  begin
    root upper
    upper lower
  end
"""

AMC = """:FULLY-SPECIFIED
:DEGREES
1
root 1 2 3 0 0 0
upper 90
lower 0 0
2
root 0 0 0 10 20 30
upper -35
lower 40 -50
"""


@pytest.fixture
def tiny(tmp_path):
    (tmp_path / "tiny.asf").write_text(ASF)
    skeleton = aa.read_asf(tmp_path / "tiny.asf")
    return skeleton, aa.parse_amc(AMC, "tiny.amc", skeleton=skeleton)


def test_tiny_parse(tiny):
    skeleton, motion = tiny
    assert [b.name for b in skeleton.bones] == ["upper", "lower"]
    assert skeleton.children == {"root": ("upper",), "upper": ("lower",)}
    assert skeleton.bone("lower").dof == ("ry", "rz")
    assert skeleton.bone("lower").limits == ((-180, 180), (-180, 180))
    np.testing.assert_allclose(skeleton.metres_per_unit, (1 / 0.45) * 2.54 / 100)
    names, parents, offsets = aa.asf_joint_tree(skeleton)
    assert names == ("root", "upper", "lower", "lower_end") and parents == (-1, 0, 1, 2)
    np.testing.assert_array_equal(offsets, [[0, 0, 0], [0, 0, 0], [0, 0, 1], [2, 0, 0]])
    np.testing.assert_array_equal(motion.frame_numbers, [1, 2])
    np.testing.assert_array_equal(motion.values["lower"], [[0, 0], [40, -50]])


def test_hand_computed_axis_convention(tiny):
    # Frame 1: C = Rz(90), M = Rx(90), so L = C M C^-1 = +90 deg about world Y. The upper bone
    # (0,0,1) turns to (1,0,0) and the lower one (2,0,0) to (0,0,-2). (The opposite convention
    # C^-1 M C would turn about -Y and put the upper bone's end at (0,2,3) + (-1,0,0).)
    frames = aa.amc_forward_kinematics(*tiny)
    np.testing.assert_allclose(
        frames.positions[0], [[1, 2, 3], [1, 2, 3], [2, 2, 3], [2, 2, 1]], atol=1e-5
    )
    np.testing.assert_allclose(
        frames.rotations[0, 1], Rotation.from_euler("y", 90, degrees=True).as_matrix(), atol=1e-6
    )


def test_general_frame_against_scipy(tiny):
    frames = aa.amc_forward_kinematics(*tiny)
    root = Rotation.from_euler("xyz", [10, 20, 30], degrees=True)  # extrinsic, RX first
    c_upper = Rotation.from_euler("xyz", [0, 0, 90], degrees=True)
    upper = root * c_upper * Rotation.from_euler("x", -35, degrees=True) * c_upper.inv()
    lower = upper * Rotation.from_euler("yz", [40, -50], degrees=True)
    want = [np.zeros(3), np.zeros(3), upper.apply([0, 0, 1])]
    want.append(want[2] + lower.apply([2, 0, 0]))
    np.testing.assert_allclose(frames.positions[1], want, atol=1e-5)
    np.testing.assert_allclose(frames.rotations[1, 2], lower.as_matrix(), atol=1e-5)


@pytest.mark.requires_data
def test_cmu_files():
    skeleton = aa.read_asf(data_path("cmu_mocap", "asf_amc", "01.asf"))
    assert len(skeleton.bones) == 30
    assert skeleton.root_order == ("tx", "ty", "tz", "rx", "ry", "rz")
    femur = skeleton.bone("lfemur")
    assert femur.dof == ("rx", "ry", "rz") and femur.axis_order == "XYZ"
    np.testing.assert_allclose(femur.axis, [0, 0, 20])
    np.testing.assert_allclose(femur.length * skeleton.metres_per_unit, 0.404, atol=1e-3)
    assert skeleton.bone("lhipjoint").dof == ()
    motion = aa.read_amc(data_path("cmu_mocap", "asf_amc", "01_01.amc"), skeleton)
    assert motion.num_frames == 2751 and motion.degrees
    np.testing.assert_array_equal(motion.frame_numbers, np.arange(1, 2752))
    first = [9.37216, 17.8693, -17.3198, -2.01677, -7.59696, -3.23164]
    np.testing.assert_allclose(motion.values["root"][0], first)
    names, _, _ = aa.asf_joint_tree(skeleton)
    assert len(names) == 31 + 7  # root, 30 bones, 7 leaf end joints
    kick = aa.read_amc(
        data_path("cmu_mocap", "asf_amc", "11_01.amc"),
        aa.read_asf(data_path("cmu_mocap", "asf_amc", "11.asf")),
    )
    assert kick.num_frames == 597


def _replace(text, line, new):
    lines = text.split("\n")
    lines[line - 1 : line] = [] if new is None else [new]
    return "\n".join(lines)


@pytest.mark.parametrize(
    "line, new, at, message",
    [
        (9, "upper -35 3", 9, "expects 1 values, got 2"),
        (10, "lower 40 x", 10, "non-numeric"),
        (10, "lower 40 inf", 10, "non-finite"),
        (5, "uper 90", 5, "unknown bone 'uper'"),
        (6, "upper 3", 6, "twice"),
        (10, None, 7, r"frame 2 lacks bones \['lower'\]"),
        (1, ":SOMETHING", 1, "unexpected AMC keyword"),
        (3, "root 1 2 3 0 0 0", 3, "before the first frame"),
    ],
)
def test_malformed_amc(tiny, tmp_path, line, new, at, message):
    path = tmp_path / "bad.amc"
    path.write_text(_replace(AMC, line, new))
    with pytest.raises(ValueError, match=message) as err:
        aa.read_amc(path, tiny[0])
    assert f"{path}:{at}:" in str(err.value)


@pytest.mark.parametrize(
    "line, new, at, message",
    [
        (18, "     lenght 1", 18, "unknown bone keyword 'lenght'"),
        (17, "     direction 0 0 one", 17, "non-numeric"),
        (19, "     axis 0 0 90 XXY", 19, "axis order"),
        (20, "    dof rx tx", 20, "dofs among rx ry rz"),
        (36, "    upper lowr", 36, "unknown bone 'lowr'"),
        (8, ":rooot", 8, "unknown ASF section"),
        (22, None, 22, "'begin' inside the bone block of line 14"),
        (37, "    lower upper", 37, "two parents"),
    ],
)
def test_malformed_asf(tmp_path, line, new, at, message):
    path = tmp_path / "bad.asf"
    path.write_text(_replace(ASF, line, new))
    with pytest.raises(ValueError, match=message) as err:
        aa.read_asf(path)
    assert f"{path}:{at}:" in str(err.value)


def test_missing_files(tmp_path, tiny):
    with pytest.raises(FileNotFoundError, match="none.asf"):
        aa.read_asf(tmp_path / "none.asf")
    with pytest.raises(FileNotFoundError, match="none.amc"):
        aa.read_amc(tmp_path / "none.amc", tiny[0])
    with pytest.raises(ValueError, match="skeleton"):
        aa.parse_amc(AMC, skeleton="not a skeleton")
    with pytest.raises(ValueError, match="text"):
        aa.parse_asf(ASF.encode())
    with pytest.raises(ValueError, match="skeleton"):
        aa.asf_joint_tree(None)
