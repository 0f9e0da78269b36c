"""Motion-capture clips in metres, Y up, on the shared semantic joints; clip catalogue and split.

:func:`load_clip` reads a BVH file (:mod:`jaxpose.body.bvh`) or an AMC file with its subject's
ASF (:mod:`jaxpose.body.asf_amc`), runs forward kinematics and returns a :class:`Clip`: every
joint of the file (End Sites as ``<parent>_end``) in metres, Y up (the BVH and CMU ASF convention),
with world orientations, and :meth:`Clip.joints` picks the ``SEMANTIC_JOINTS`` of
:mod:`jaxpose.body.joints`.

**Skeleton conventions** (data README section 1.2), detected from the joint names (the
convention whose semantic-joint table below is fully present; none or several is a
``ValueError`` naming the file and its ROOT line):

* ``mb2`` (cgspeed MotionBuilder-friendly, 31 joints): CMU length units, x ``CMU_METRES``
  ``= (1/0.45) * 2.54 / 100``. Each mb2 file starts with a reference-pose frame 0 that is not
  motion; it is **dropped** (``read_bvh`` still returns it), which aligns 01_01.bvh frame by
  frame with 01_01.amc. Likewise the Daz files' converter lead-in (a T-pose and a 4-frame blend,
  :data:`DAZ_LEAD_IN`) is dropped.
* ``max`` (cgspeed 3dsMax-friendly, 31 joints): CMU units, x ``CMU_METRES``.
* ``daz`` (cgspeed Daz-friendly, 43 joints): centimetres, x 0.01. The beemsoft "metres"
  re-export of the salsa clips (``*_scaled.bvh``) is the same skeleton; it is recognised by
  the size of its offsets (thigh offset ``lShin`` below 2 file units; 36.8 in the cm files) and
  scaled by ``DAZ_SCALED_METRES = 1.28``: every offset of those files is exactly 1/128 of the
  cgspeed Daz figure's centimetre offset (checked on all 57 OFFSET lines), so the tool divided by
  128, not 100; taken at face value (x 1) the dancers would stand with a 0.66 m hip height, x 1.28
  gives the 0.84 m of every other Daz clip.
* ``asf`` (original CMU Acclaim): x ``0.0254 / length`` with the ASF ``:units length`` (0.45).

Frame times are as written (1/120 s) except for CMU subjects 60 and 61 (the salsa couple),
captured at 60 fps: ``frame_time = 1/60`` (README, "daz, metres" caveat).

**Semantic joints** (definitions in :mod:`jaxpose.body.joints`), per convention:

=============  ==============  ============  ==========  ===========
semantic       mb2             max           daz         asf
=============  ==============  ============  ==========  ===========
pelvis         Hips            Hips          hip         root
spine          Spine           Chest         abdomen     upperback
neck           Neck            lowerneck     neck        lowerneck
head           Head            Head          head        head
head_top       Head_end        Head_end      head_end*   head_end
l_shoulder     LeftArm         LeftShoulder  lShldr      lhumerus
l_elbow        LeftForeArm     LeftElbow     lForeArm    lradius
l_wrist        LeftHand        LeftWrist     lHand       lwrist
l_hand         LFingers**      LFingers      lMid1       lfingers
l_hip          LeftUpLeg       LeftHip       lThigh      lfemur
l_knee         LeftLeg         LeftKnee      lShin       ltibia
l_ankle        LeftFoot        LeftAnkle     lFoot       lfoot
l_toe          LeftToeBase     LeftToe       lFoot_end   ltoes
=============  ==============  ============  ==========  ===========

(right side alike). ASF joints are named by the bone that starts there (``lfemur`` = hip,
``ltoes`` = toe base, ``lfingers`` = end of the hand). ``spine`` is the mid-back joint at the
end of the lower-back bone: the joint above it (ASF ``thorax``) coincides with the neck base in
mb2 and max, whose conversion drops the thorax bone (11.65 cm for subject 1). That also shifts
every mb2/max joint above the spine by the rotated thorax vector relative to the ASF, so only
pelvis, spine and legs coincide between 01_01.bvh and 01_01.amc; the upper-body joints agree
relative to the neck base, except the hand, where mb2 also drops the ``lwrist`` bone.
``*`` Daz has no head End Site (only eyes): ``head_end`` is added as a virtual end site at the
eyes' height on the head's own Y axis, so that the head segment points like the other skeletons'.
``**`` or ``LeftHandIndex1`` (the name some mb2 files use). Daz has no toe joint: the foot's
end site; its finger base is the middle-finger knuckle ``lMid1``.

**Catalogue and split.** ``CLIPS`` lists every clip of the data README table with its action
class and split, decided per trial (the two formats of 01_01 are one trial). Each of walk,
jump/hop, kick, dance, arm gesture, everyday and acrobatics has train and test trials; the one
calibration pose (88_03) is training only. Where a class has two trials of one kind, one goes
each way (laughs 14_17/14_18, stairs 14_21/14_22, jump-to-grab 14_07/14_08); training keeps the
trials with the widest range of poses (wash windows, sit/stand, ladder, the 01_01 jumps), and
the plain 10_04 walk is a test clip (the stylised 131_01 walk trains). Train holds 17 trials,
21084 frames (64 %); test 10 trials, 11780 frames:

* train: 01_01 (both formats) jumps; 131_01 walk; 14_07 jump-to-grab; 10_01, 10_06, 11_01,
  88_06 kicks; 14_12 wash windows, 14_17 laugh; 14_21 stairs, 14_27 sit/stand, 14_33 ladder;
  88_01, 88_08, 88_09 acrobatics; 88_03 calibration; 60_05 salsa (leader).
* test: 10_04 walk; 131_03 hop, 14_08 jump-to-grab; 10_03 kick; 14_04 drink, 14_18 laugh;
  14_22 stairs; 88_05, 88_07 acrobatics; 61_05 salsa (follower).

The salsa pair is the only dance, so covering dance in both splits means splitting the
partners: they are different subjects in different roles, but they share one timeline and music,
so the follower's test motion is correlated with the leader's training motion (keep this in
mind when reading dance results).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from jaxpose._checks import check_choice, check_int
from jaxpose.body.asf_amc import amc_forward_kinematics, asf_joint_tree, read_amc, read_asf
from jaxpose.body.bvh import BVHData, bvh_forward_kinematics, read_bvh
from jaxpose.body.joints import SEMANTIC_JOINTS, joint_indices
from jaxpose.data import data_path

__all__ = [
    "CMU_METRES",
    "DAZ_SCALED_METRES",
    "SKELETONS",
    "ACTIONS",
    "SPLITS",
    "Clip",
    "ClipInfo",
    "CLIPS",
    "semantic_table",
    "detect_skeleton",
    "load_clip",
    "clips",
    "load_split",
]

CMU_METRES = (1 / 0.45) * 2.54 / 100
"""Metres per CMU ASF length unit (mb2, max and ASF files)."""
DAZ_SCALED_METRES = 1.28
"""Metres per unit of the beemsoft ``*_scaled`` Daz files (module docstring)."""
SKELETONS = ("mb2", "max", "daz", "asf")
ACTIONS = ("walk", "jump", "kick", "dance", "gesture", "everyday", "acrobatics", "calibration")
SPLITS = ("train", "test")
_SIXTY_FPS_SUBJECTS = ("60", "61")
_AMC_FRAME_TIME = 1 / 120  # AMC files state no rate; CMU captured at 120 fps

# Semantic joint -> the joint of each convention, in SEMANTIC_JOINTS order (module docstring).
# An entry "A|B" accepts either name. Right-side names are derived from the left-side ones.
_LEFT = {
    "mb2": "Hips Spine Neck Head Head_end LeftArm LeftForeArm LeftHand LFingers|LeftHandIndex1 "
    "LeftUpLeg LeftLeg LeftFoot LeftToeBase",
    "max": "Hips Chest lowerneck Head Head_end LeftShoulder LeftElbow LeftWrist LFingers "
    "LeftHip LeftKnee LeftAnkle LeftToe",
    "daz": "hip abdomen neck head head_end lShldr lForeArm lHand lMid1 "
    "lThigh lShin lFoot lFoot_end",
    "asf": "root upperback lowerneck head head_end lhumerus lradius lwrist lfingers "
    "lfemur ltibia lfoot ltoes",
}
_VIRTUAL = {"daz": ("head_end",)}  # joints the loader adds (not in the file)


def _right(name: str) -> str:
    """The right-side twin of a left-side joint name (``Left*``, ``L*`` or ``l*``)."""
    if name.startswith("Left"):
        return "Right" + name[4:]
    return {"L": "R", "l": "r"}[name[0]] + name[1:]


def semantic_table(skeleton: str) -> dict[str, tuple[str, ...]]:
    """``{semantic joint: accepted joint names}`` of a convention (the module's table)."""
    check_choice("skeleton", skeleton, SKELETONS)
    left = [entry.split("|") for entry in _LEFT[skeleton].split()]
    centre, arm, leg = left[:5], left[5:9], left[9:]
    rows = centre + arm + [[_right(n) for n in e] for e in arm]
    rows += leg + [[_right(n) for n in e] for e in leg]
    return dict(zip(SEMANTIC_JOINTS, map(tuple, rows), strict=True))


def _missing(skeleton: str, names: tuple[str, ...]) -> list[str]:
    present = set(names) | set(_VIRTUAL.get(skeleton, ()))
    return [alts[0] for alts in semantic_table(skeleton).values() if present.isdisjoint(alts)]


def detect_skeleton(joint_names: tuple[str, ...], source: str = "<clip>") -> str:
    """The BVH convention (``"mb2"``, ``"max"`` or ``"daz"``) whose semantic joints are all among
    ``joint_names``; ``ValueError`` naming ``source`` if none or several match."""
    found = [s for s in SKELETONS[:3] if not _missing(s, tuple(joint_names))]
    if len(found) != 1:
        raise ValueError(
            f"{source}: unknown skeleton: the joint names ({', '.join(joint_names[:6])}, ...) "
            f"match {'no' if not found else 'several'} of the conventions mb2, max, daz"
            + (f" ({found})" if found else "")
        )
    return found[0]


@dataclass(frozen=True, eq=False)
class Clip:
    """A motion-capture clip in metres, Y up.

    Attributes:
        name: trial id, e.g. ``"01_01"`` (``"60_05"`` for the salsa files).
        source: the file read.
        skeleton: ``"mb2"``, ``"max"``, ``"daz"`` or ``"asf"``.
        joint_names: the file's joints including ``<parent>_end`` end sites (and, for daz, the
            virtual ``head_end``); parents: their parent indices (``-1`` root).
        positions: ``(F, J, 3)`` float32 joint positions, metres, Y up.
        rotations: ``(F, J, 3, 3)`` float32 world orientation of each joint frame (identity in
            the file's rest pose).
        frame_time: seconds per frame.
    """

    name: str
    source: Path
    skeleton: str
    joint_names: tuple[str, ...]
    parents: tuple[int, ...]
    positions: np.ndarray
    rotations: np.ndarray
    frame_time: float

    @property
    def num_frames(self) -> int:
        return int(self.positions.shape[0])

    def joint_index(self, names: tuple[str, ...] | list[str] = SEMANTIC_JOINTS) -> np.ndarray:
        """Indices into ``joint_names`` of the semantic joints ``names`` (module table)."""
        joint_indices(tuple(names))  # ValueError naming unknown semantic joints
        table = semantic_table(self.skeleton)
        where = {n: i for i, n in enumerate(self.joint_names)}
        return np.array([next(where[a] for a in table[n] if a in where) for n in names])

    def joints(self, names: tuple[str, ...] | list[str] = SEMANTIC_JOINTS) -> np.ndarray:
        """``(F, len(names), 3)`` float32 positions (metres) of semantic joints ``names``."""
        return self.positions[:, self.joint_index(names)]

    def subsample(self, stride: int) -> Clip:
        """Every ``stride``-th frame (``frame_time`` scaled accordingly)."""
        stride = check_int("stride", stride, minimum=1)
        return replace(
            self,
            positions=self.positions[::stride],
            rotations=self.rotations[::stride],
            frame_time=self.frame_time * stride,
        )


def _trial(path: Path) -> str:
    match = re.match(r"(\d+_\d+)", path.stem)
    return match.group(1) if match else path.stem


def _bvh_scale(skeleton: str, data: BVHData) -> float:
    if skeleton != "daz":
        return CMU_METRES
    thigh = np.linalg.norm(data.offsets[data.joint_names.index("lShin")])
    return 0.01 if thigh > 2 else DAZ_SCALED_METRES


DAZ_LEAD_IN = 5
"""Leading frames of a cgspeed Daz BVH that are not capture: frame 0 is the Daz figure's
T-pose (wrist span 1.24 m in all 21 files) and frames 1-4 blend from it into the capture (joint
steps of 0.13-1.5 m per 1/120 s frame, i.e. > 15 m/s, until frame 5; from there steps are
the mm-to-cm of real motion). The beemsoft salsa re-exports dropped the T-pose frame but kept the
4 blend frames, so they lose ``DAZ_LEAD_IN - 1``."""


def _lead_in_frames(skeleton: str, data: BVHData) -> int:
    """Frames to drop at the start of a BVH clip: the mb2 reference pose (1), the Daz T-pose
    and blend (:data:`DAZ_LEAD_IN`, one fewer for the re-exported salsa files), else 0."""
    if skeleton == "mb2":
        return 1
    if skeleton == "daz":
        return DAZ_LEAD_IN if _bvh_scale(skeleton, data) == 0.01 else DAZ_LEAD_IN - 1
    return 0


def load_clip(path: str | Path, *, skeleton: str | None = None) -> Clip:
    """Load a ``.bvh`` file, or an ``.amc`` file with its subject's ``SS.asf`` beside it.

    Args:
        path: the file.
        skeleton: the convention (``SKELETONS``); ``None`` detects it from the joint names
            (module docstring). A given convention must match the file's joints.

    Raises:
        FileNotFoundError: the file (or the ASF of an AMC) does not exist.
        ValueError: malformed file (``file:line: ...``), or an unknown / mismatching skeleton
            (naming the file and the line of its ROOT).
    """
    path = Path(path)
    if skeleton is not None:
        check_choice("skeleton", skeleton, SKELETONS)
    if path.suffix.lower() == ".amc":
        if skeleton not in (None, "asf"):
            raise ValueError(f"skeleton: an AMC file has the 'asf' skeleton, got {skeleton!r}")
        return _load_amc(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: motion file {path} does not exist")
    data = read_bvh(path)
    found = detect_skeleton(data.joint_names, f"{path}:{data.joint_lines[0]}")
    if skeleton is not None and skeleton != found:
        raise ValueError(
            f"{path}:{data.joint_lines[0]}: skeleton {skeleton!r} given, joints are {found!r}"
        )
    frames = bvh_forward_kinematics(data)
    positions = np.asarray(frames.positions) * np.float32(_bvh_scale(found, data))
    rotations = np.asarray(frames.rotations)
    names, parents = data.joint_names, data.parents
    lead_in = _lead_in_frames(found, data)
    positions, rotations = positions[lead_in:], rotations[lead_in:]
    if found == "daz":
        names, parents, positions, rotations = _add_head_end(data, positions, rotations)
    name = _trial(path)
    subject = name.split("_")[0]
    return Clip(
        name=name,
        source=path,
        skeleton=found,
        joint_names=names,
        parents=parents,
        positions=np.ascontiguousarray(positions, np.float32),
        rotations=np.ascontiguousarray(rotations, np.float32),
        frame_time=1 / 60 if subject in _SIXTY_FPS_SUBJECTS else data.frame_time,
    )


def _add_head_end(data: BVHData, positions: np.ndarray, rotations: np.ndarray):
    """Append the virtual Daz ``head_end``: on the head's Y axis at the eyes' height."""
    index = {n: i for i, n in enumerate(data.joint_names)}
    head = index["head"]
    eyes = data.offsets[[index["leftEye"], index["rightEye"]], 1].mean()
    height = eyes * _bvh_scale("daz", data)
    tip = positions[:, head] + rotations[:, head, :, 1] * np.float32(height)
    return (
        data.joint_names + ("head_end",),
        data.parents + (head,),
        np.concatenate([positions, tip[:, None]], axis=1),
        np.concatenate([rotations, rotations[:, head][:, None]], axis=1),
    )


def _load_amc(path: Path) -> Clip:
    name = _trial(path)
    asf = path.with_name(f"{name.split('_')[0]}.asf")
    if not path.is_file():
        raise FileNotFoundError(f"path: motion file {path} does not exist")
    if not asf.is_file():
        raise FileNotFoundError(f"path: the skeleton {asf} of {path} does not exist")
    skeleton = read_asf(asf)
    motion = read_amc(path, skeleton)
    names, parents, _ = asf_joint_tree(skeleton)
    missing = _missing("asf", names)
    if missing:
        raise ValueError(f"{asf}: unknown skeleton: the CMU bones {missing} are missing")
    frames = amc_forward_kinematics(skeleton, motion)
    return Clip(
        name=name,
        source=path,
        skeleton="asf",
        joint_names=names,
        parents=parents,
        positions=np.asarray(frames.positions) * np.float32(skeleton.metres_per_unit),
        rotations=np.asarray(frames.rotations),
        frame_time=_AMC_FRAME_TIME,
    )


@dataclass(frozen=True)
class ClipInfo:
    """A catalogued clip: trial id, path under the data root, convention, action, split."""

    name: str
    relpath: str
    skeleton: str
    action: str
    split: str

    @property
    def path(self) -> Path:
        """The file under :func:`jaxpose.data.data_root` (``FileNotFoundError`` if absent)."""
        return data_path(self.relpath)

    def load(self) -> Clip:
        return load_clip(self.path, skeleton=self.skeleton)


def _catalogue(rows: str) -> tuple[ClipInfo, ...]:
    out = []
    for row in rows.strip().splitlines():
        name, folder, skeleton, action, split = row.split()
        stem = f"{name}_scaled" if folder.endswith("salsa") else name
        suffix = "amc" if skeleton == "asf" else "bvh"
        out.append(ClipInfo(name, f"cmu_mocap/{folder}/{stem}.{suffix}", skeleton, action, split))
    return tuple(out)


CLIPS: tuple[ClipInfo, ...] = _catalogue(
    """
    01_01  bvh_mb2              mb2  jump         train
    01_01  asf_amc              asf  jump         train
    11_01  asf_amc              asf  kick         train
    131_01 bvh_max              max  walk         train
    131_03 bvh_max              max  jump         test
    10_01  bvh_daz              daz  kick         train
    10_04  bvh_daz              daz  walk         test
    14_07  bvh_daz              daz  jump         train
    14_12  bvh_daz              daz  gesture      train
    14_17  bvh_daz              daz  gesture      train
    14_21  bvh_daz              daz  everyday     train
    14_27  bvh_daz              daz  everyday     train
    14_33  bvh_daz              daz  everyday     train
    88_01  bvh_daz              daz  acrobatics   train
    88_03  bvh_daz              daz  calibration  train
    88_05  bvh_daz              daz  acrobatics   test
    88_06  bvh_daz              daz  kick         train
    88_07  bvh_daz              daz  acrobatics   test
    10_03  bvh_daz              daz  kick         test
    10_06  bvh_daz              daz  kick         train
    14_04  bvh_daz              daz  gesture      test
    14_08  bvh_daz              daz  jump         test
    14_18  bvh_daz              daz  gesture      test
    14_22  bvh_daz              daz  everyday     test
    88_08  bvh_daz              daz  acrobatics   train
    88_09  bvh_daz              daz  acrobatics   train
    60_05  bvh_daz_scaled_salsa daz  dance        train
    61_05  bvh_daz_scaled_salsa daz  dance        test
    """
)
"""Every clip of the data README table (module docstring: actions and split)."""


def clips(split: str | None = None, action: str | None = None) -> tuple[ClipInfo, ...]:
    """Catalogue entries, optionally of one ``split`` (``SPLITS``) and/or ``action``."""
    if split is not None:
        check_choice("split", split, SPLITS)
    if action is not None:
        check_choice("action", action, ACTIONS)
    return tuple(c for c in CLIPS if split in (None, c.split) and action in (None, c.action))


def load_split(
    split: str, *, stride: int = 1, action: str | None = None, one_per_trial: bool = True
) -> tuple[Clip, ...]:
    """Load the clips of ``split`` (and ``action``), keeping every ``stride``-th frame.

    With ``one_per_trial`` a trial stored in two formats (01_01: BVH and AMC) is loaded once,
    from its first catalogue entry, so that no motion counts twice.
    """
    check_choice("split", split, SPLITS)
    stride = check_int("stride", stride, minimum=1)
    chosen, seen = [], set()
    for info in clips(split, action):
        if one_per_trial and info.name in seen:
            continue
        seen.add(info.name)
        chosen.append(info)
    return tuple(info.load().subsample(stride) for info in chosen)
