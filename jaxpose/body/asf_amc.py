"""Acclaim skeleton (ASF) and motion (AMC) files, as in the original CMU motion capture release.

**ASF** sections: ``:units`` (``length`` L: a file unit is L^-1 inches, so CMU's ``length
0.45`` gives metres = units * 2.54 / 100 / 0.45; ``angle deg|rad``), ``:root`` (``order`` of the
root's AMC values, e.g. ``TX TY TZ RX RY RZ``; ``axis`` order of ``orientation``; ``position``),
``:bonedata`` (``begin ... end`` blocks with ``id``, ``name``, ``direction`` (unit vector in
world axes, rest pose), ``length``, ``axis ax ay az ORDER``, optional ``dof`` and ``limits``) and
``:hierarchy`` (``parent child ...`` lines). **AMC**: ``:FULLY-SPECIFIED``, ``:DEGREES`` (or
``:RADIANS``), then per frame a frame-number line and one ``bone v1 ... vn`` line per bone with
degrees of freedom, values in the bone's ``dof`` order.

**Forward kinematics**, the Acclaim convention as described with the format (J. Thingvold,
"Acclaim ASF/AMC", University of Wisconsin CS 838 notes, 1999) and checked here against the
cgspeed BVH conversion of the same trial (tests/body/test_mocap.py, 01_01: micrometre agreement).
Acclaim writes rotations for row vectors, ``v' = v Cinv M C B``, with
``C`` the bone's axis rotation (Euler angles ``axis`` applied in the written order), ``M`` the
motion rotation built from the AMC values applied in ``dof`` order and ``B`` the translation to
the bone. With column vectors, as everywhere in jaxpose, the local rotation of bone ``b`` relative
to its parent is

    L_b = C_b M_b C_b^-1,     C_b = euler(axis_b, order_b extrinsic),  M_b = euler(dofs, extrinsic),

(extrinsic = lower-case orders of :mod:`jaxpose.core.rotations`: the first listed rotation is
applied first), its world rotation ``R_b = R_parent L_b`` and its end point

    end_b = end_parent + R_b (direction_b * length_b).

The root is placed at ``position + (TX, TY, TZ)`` with ``L_root = C M C^-1`` from its
``orientation``/``axis`` and its rotation values. Missing dofs are zero.

As a joint tree (:func:`asf_joint_tree`), joint ``b`` sits at the *start* of bone ``b`` (the
end of its parent bone, so its offset is the parent bone's vector ``direction * length``) and
carries ``R_b``; leaf bones get an end joint ``<bone>_end``. This is exactly the BVH convention
of :mod:`jaxpose.body.kinematics`, and the skeleton the cgspeed BVH conversions were made from.
CMU's ASF is Y up. Malformed files raise ``ValueError`` naming the file and line.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from jaxpose.body._parsing import first_bad_number
from jaxpose.body.kinematics import (
    JointFrames,
    forward_kinematics,
    joint_euler_matrices,
    map_frame_blocks,
)

__all__ = [
    "ASFBone",
    "ASFSkeleton",
    "AMCMotion",
    "read_asf",
    "parse_asf",
    "read_amc",
    "parse_amc",
    "asf_joint_tree",
    "amc_forward_kinematics",
]

_ROTATION_DOFS = ("rx", "ry", "rz")
_ROOT_DOFS = ("tx", "ty", "tz", "rx", "ry", "rz")
_IGNORED_BONE_KEYS = ("bodymass", "cofmass")
_SECTIONS = (":version", ":name", ":units", ":documentation", ":root", ":bonedata", ":hierarchy")


@dataclass(frozen=True, eq=False)
class ASFBone:
    """One ``:bonedata`` block.

    Attributes:
        name: bone name; ``line``: the line of its ``begin``.
        direction: ``(3,)`` unit direction in world axes (rest pose).
        length: length in file units.
        axis: ``(3,)`` axis Euler angles (file angle unit), applied in ``axis_order``.
        axis_order: e.g. ``"XYZ"``.
        dof: rotational degrees of freedom in AMC order, a subset of ``rx ry rz``.
        limits: ``(lo, hi)`` per dof (informative; not enforced).
    """

    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray
    axis_order: str
    dof: tuple[str, ...]
    limits: tuple[tuple[float, float], ...]
    line: int


@dataclass(frozen=True, eq=False)
class ASFSkeleton:
    """An ASF file.

    Attributes:
        source: the file, for messages.
        length_unit: ``:units length`` (CMU: 0.45; metres = units * 0.0254 / length_unit).
        degrees: ``:units angle`` is ``deg``.
        root_order: root dofs in AMC order (e.g. ``("tx", "ty", "tz", "rx", "ry", "rz")``).
        root_axis: order of ``root_orientation`` (e.g. ``"XYZ"``).
        root_position: ``(3,)`` and root_orientation ``(3,)``.
        bones: the bones in file order; children: ``{parent: (child, ...)}``, ``"root"`` first.
    """

    source: str
    length_unit: float
    degrees: bool
    root_order: tuple[str, ...]
    root_axis: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: tuple[ASFBone, ...]
    children: dict[str, tuple[str, ...]]

    @property
    def metres_per_unit(self) -> float:
        """Metres per file length unit (``0.0254 / length_unit``; CMU: 0.05644)."""
        return 0.0254 / self.length_unit

    def bone(self, name: str) -> ASFBone:
        return next(b for b in self.bones if b.name == name)


@dataclass(frozen=True, eq=False)
class AMCMotion:
    """An AMC file: ``values[bone]`` is ``(F, len(dof))`` float64 in the bone's dof order
    (``values["root"]`` in ``root_order``), angles in degrees unless ``degrees`` is False."""

    source: str
    frame_numbers: np.ndarray
    degrees: bool
    values: dict[str, np.ndarray]

    @property
    def num_frames(self) -> int:
        return int(self.frame_numbers.shape[0])


def _require_text(text: str, what: str) -> None:
    if not isinstance(text, str):
        raise ValueError(
            f"text: expected the {what} file content as str, got {type(text).__name__}"
        )


def _lines(text: str) -> list[tuple[int, list[str]]]:
    """Non-empty ``(line number, tokens)`` with ``#`` comments removed."""
    out = []
    for number, line in enumerate(text.splitlines(), 1):
        tokens = (line.split("#", 1)[0] if "#" in line else line).split()
        if tokens:
            out.append((number, tokens))
    return out


def _read(path: str | Path, what: str) -> tuple[str, str]:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path: {what} file {path} does not exist")
    return path.read_text(encoding="utf-8", errors="replace"), str(path)


def _numbers(source: str, line: int, tokens: list[str], count: int, what: str) -> np.ndarray:
    if len(tokens) != count:
        raise ValueError(f"{source}:{line}: expected {count} values for {what}, got {len(tokens)}")
    try:
        values = np.array([float(t) for t in tokens])
    except ValueError:
        raise ValueError(f"{source}:{line}: non-numeric value in {what}: {tokens}") from None
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{source}:{line}: non-finite value in {what}: {tokens}")
    return values


def _order(source: str, line: int, token: str) -> str:
    if len(token) != 3 or set(token.upper()) != set("XYZ"):
        raise ValueError(f"{source}:{line}: expected an axis order such as XYZ, got '{token}'")
    return token.upper()


def read_asf(path: str | Path) -> ASFSkeleton:
    """Read an ASF skeleton (module docstring). ``FileNotFoundError`` / ``ValueError``."""
    return parse_asf(*_read(path, "ASF"))


def parse_asf(text: str, source: str = "<asf>") -> ASFSkeleton:
    """Parse ASF ``text``; errors name ``source`` and the line."""
    _require_text(text, "ASF")
    units: dict[str, str] = {}
    root: dict[str, tuple[int, list[str]]] = {}
    bones: list[dict] = []
    hierarchy: list[tuple[int, list[str]]] = []
    section, block, in_hierarchy = None, None, False
    for line, tokens in _lines(text):
        key = tokens[0]
        if key.startswith(":"):
            if block is not None:
                raise ValueError(f"{source}:{line}: bone block (line {block['line']}) lacks 'end'")
            section = key.lower()
            if section not in _SECTIONS:
                raise ValueError(f"{source}:{line}: unknown ASF section '{key}'")
            continue
        if section in (":version", ":name", ":documentation"):
            continue
        if section == ":units":
            units[key.lower()] = tokens[1] if len(tokens) > 1 else ""
        elif section == ":root":
            if key.lower() not in ("order", "axis", "position", "orientation"):
                raise ValueError(f"{source}:{line}: unknown :root keyword '{key}'")
            root[key.lower()] = (line, tokens[1:])
        elif section == ":bonedata":
            block = _bone_line(source, line, tokens, block, bones)
        elif section == ":hierarchy":
            if key == "begin" or key == "end":
                in_hierarchy = key == "begin"
            elif not in_hierarchy:
                raise ValueError(f"{source}:{line}: hierarchy line outside begin/end")
            else:
                hierarchy.append((line, tokens))
        else:
            raise ValueError(f"{source}:{line}: '{key}' outside any ASF section")
    if block is not None:
        raise ValueError(f"{source}:{block['line']}: bone block lacks 'end'")
    return _assemble(source, units, root, bones, hierarchy)


def _bone_line(source: str, line: int, tokens: list[str], block: dict | None, bones: list[dict]):
    """Feed one ``:bonedata`` line; returns the open block (``None`` after ``end``)."""
    key = tokens[0].lower()
    if key == "begin":
        if block is not None:
            raise ValueError(
                f"{source}:{line}: 'begin' inside the bone block of line {block['line']}"
            )
        return {"line": line, "limits": []}
    if block is None:
        raise ValueError(f"{source}:{line}: '{tokens[0]}' outside a bone begin/end block")
    if key == "end":
        for need in ("name", "direction", "length"):
            if need not in block:
                raise ValueError(f"{source}:{block['line']}: bone block lacks '{need}'")
        bones.append(block)
        return None
    args = tokens[1:]
    if key == "id" or key in _IGNORED_BONE_KEYS:
        pass
    elif key == "name":
        block["name"] = args[0] if args else ""
    elif key == "direction":
        block["direction"] = _numbers(source, line, args, 3, "direction")
    elif key == "length":
        block["length"] = float(_numbers(source, line, args, 1, "length")[0])
    elif key == "axis":
        block["axis"] = _numbers(source, line, args[:3], 3, "axis")
        block["axis_order"] = _order(source, line, args[3] if len(args) > 3 else "")
    elif key == "dof":
        dof = tuple(a.lower() for a in args)
        if any(d not in _ROTATION_DOFS for d in dof) or len(set(dof)) != len(dof):
            raise ValueError(f"{source}:{line}: expected distinct dofs among rx ry rz, got {args}")
        block["dof"] = dof
    elif key == "limits" or key.startswith("("):
        text = " ".join(tokens[1:] if key == "limits" else tokens)
        numbers = text.replace("(", " ").replace(")", " ").split()
        if len(numbers) % 2:
            raise ValueError(f"{source}:{line}: limits come in (lo hi) pairs, got {tokens}")
        values = _numbers(source, line, numbers, len(numbers), "limits").reshape(-1, 2)
        block["limits"].extend(tuple(map(float, pair)) for pair in values)
    else:
        raise ValueError(f"{source}:{line}: unknown bone keyword '{tokens[0]}'")
    return block


def _assemble(source, units, root, bones, hierarchy) -> ASFSkeleton:
    length_unit = float(units.get("length", "1"))
    angle = units.get("angle", "deg").lower()
    if angle not in ("deg", "rad") or not length_unit > 0:
        raise ValueError(f"{source}: :units must give length > 0 and angle deg|rad")
    for need in ("order", "position"):
        if need not in root:
            raise ValueError(f"{source}: the :root section lacks '{need}'")
    line, order = root["order"]
    root_order = tuple(t.lower() for t in order)
    if sorted(root_order) != sorted(_ROOT_DOFS):
        raise ValueError(f"{source}:{line}: root order must list TX TY TZ RX RY RZ, got {order}")
    axis_line, axis = root.get("axis", (line, ["XYZ"]))
    parsed = []
    names = set()
    for b in bones:
        if b["name"] in names or b["name"] == "root":
            raise ValueError(f"{source}:{b['line']}: duplicate bone name '{b['name']}'")
        names.add(b["name"])
        dof = b.get("dof", ())
        if b["limits"] and len(b["limits"]) != len(dof):
            raise ValueError(f"{source}:{b['line']}: {len(dof)} dofs but {len(b['limits'])} limits")
        parsed.append(
            ASFBone(
                name=b["name"],
                direction=b["direction"],
                length=b["length"],
                axis=b.get("axis", np.zeros(3)),
                axis_order=b.get("axis_order", "XYZ"),
                dof=dof,
                limits=tuple(b["limits"]),
                line=b["line"],
            )
        )
    children: dict[str, tuple[str, ...]] = {}
    has_parent: set[str] = set()
    for line, tokens in hierarchy:
        for name in tokens:
            if name != "root" and name not in names:
                raise ValueError(f"{source}:{line}: hierarchy names unknown bone '{name}'")
        if tokens[0] in children:
            raise ValueError(f"{source}:{line}: '{tokens[0]}' has two hierarchy lines")
        twice = has_parent.intersection(tokens[1:])
        if twice or "root" in tokens[1:]:
            raise ValueError(f"{source}:{line}: bones with two parents: {sorted(twice) or 'root'}")
        has_parent.update(tokens[1:])
        children[tokens[0]] = tuple(tokens[1:])
    orphans = [b for b in parsed if b.name not in has_parent]
    if orphans:
        raise ValueError(f"{source}:{orphans[0].line}: bone '{orphans[0].name}' has no parent")
    return ASFSkeleton(
        source=source,
        length_unit=length_unit,
        degrees=angle == "deg",
        root_order=root_order,
        root_axis=_order(source, axis_line, axis[0] if axis else ""),
        root_position=_numbers(source, root["position"][0], root["position"][1], 3, "position"),
        root_orientation=_numbers(
            source, *root.get("orientation", (line, ["0", "0", "0"])), 3, "orientation"
        ),
        bones=tuple(parsed),
        children=children,
    )


def read_amc(path: str | Path, skeleton: ASFSkeleton) -> AMCMotion:
    """Read an AMC motion of ``skeleton`` (module docstring). ``FileNotFoundError`` /
    ``ValueError`` naming the file and line (unknown bone, wrong value count, non-numeric or
    non-finite value, a frame missing a bone, a bone line before the first frame number)."""
    return parse_amc(*_read(path, "AMC"), skeleton=skeleton)


def parse_amc(text: str, source: str = "<amc>", *, skeleton: ASFSkeleton) -> AMCMotion:
    """Parse AMC ``text`` against ``skeleton``; errors name ``source`` and the line."""
    _require_text(text, "AMC")
    if not isinstance(skeleton, ASFSkeleton):
        raise ValueError(f"skeleton: expected an ASFSkeleton, got {type(skeleton).__name__}")
    counts = {b.name: len(b.dof) for b in skeleton.bones if b.dof}
    counts["root"] = len(skeleton.root_order)
    rows: dict[str, list[list[str]]] = {name: [] for name in counts}
    frame_lines: list[tuple[int, int]] = []
    degrees = skeleton.degrees
    seen: set[str] = set()

    def close_frame(at: int) -> None:
        missing = set(counts) - seen
        if frame_lines and missing:
            line, number = frame_lines[-1]
            raise ValueError(
                f"{source}:{line}: frame {number} lacks bones {sorted(missing)} (frame ends at "
                f"line {at})"
            )

    last = 0
    for line, tokens in _lines(text):
        last = line
        name = tokens[0]
        if name.startswith(":"):
            if frame_lines or name.upper() not in (":FULLY-SPECIFIED", ":DEGREES", ":RADIANS"):
                raise ValueError(f"{source}:{line}: unexpected AMC keyword '{name}'")
            degrees = {":DEGREES": True, ":RADIANS": False}.get(name.upper(), degrees)
        elif len(tokens) == 1 and name.isdigit():
            close_frame(line - 1)
            frame_lines.append((line, int(name)))
            seen = set()
        elif not frame_lines:
            raise ValueError(f"{source}:{line}: bone values before the first frame number")
        elif name not in counts:
            raise ValueError(f"{source}:{line}: unknown bone '{name}' (not in {skeleton.source})")
        elif name in seen:
            raise ValueError(f"{source}:{line}: bone '{name}' twice in frame {frame_lines[-1][1]}")
        elif len(tokens) - 1 != counts[name]:
            raise ValueError(
                f"{source}:{line}: '{name}' expects {counts[name]} values, got {len(tokens) - 1}"
            )
        else:
            seen.add(name)
            rows[name].append(tokens[1:])
    if not frame_lines:
        raise ValueError(f"{source}:{last}: no frames in the AMC file")
    close_frame(last)
    values = {}
    for name, block in rows.items():
        try:
            values[name] = np.array(block, dtype=np.float64).reshape(len(frame_lines), -1)
        except ValueError:
            values[name] = None
        if values[name] is None or not np.all(np.isfinite(values[name])):
            raise _bad_value_error(text, source, name)
    return AMCMotion(
        source=source,
        frame_numbers=np.array([n for _, n in frame_lines]),
        degrees=degrees,
        values=values,
    )


def _bad_value_error(text: str, source: str, bone: str) -> ValueError:
    """The error for the first non-numeric or non-finite value of ``bone``'s lines."""
    for line, tokens in _lines(text):
        if tokens[0] == bone:
            bad = first_bad_number(tokens[1:])
            if bad is not None:
                return ValueError(f"{source}:{line}: non-numeric or non-finite value '{bad}'")
    return ValueError(f"{source}: bad values for '{bone}'")


def asf_joint_tree(
    skeleton: ASFSkeleton,
) -> tuple[tuple[str, ...], tuple[int, ...], np.ndarray]:
    """The skeleton as a joint tree: ``(names, parents, offsets (J, 3))`` in file units.

    Joint ``"root"`` first, then one joint per bone at the bone's start (depth first from the
    root, in hierarchy order), with an end joint ``<bone>_end`` after each leaf bone. The offset
    of a joint is its parent bone's ``direction * length`` (zero below the root).
    """
    if not isinstance(skeleton, ASFSkeleton):
        raise ValueError(f"skeleton: expected an ASFSkeleton, got {type(skeleton).__name__}")
    names, parents, offsets = ["root"], [-1], [np.zeros(3)]

    def visit(bone: str, parent_index: int, parent_vector: np.ndarray) -> None:
        b = skeleton.bone(bone)
        index = len(names)
        names.append(bone)
        parents.append(parent_index)
        offsets.append(parent_vector)
        vector = np.asarray(b.direction) * b.length
        kids = skeleton.children.get(bone, ())
        for child in kids:
            visit(child, index, vector)
        if not kids:
            names.append(f"{bone}_end")
            parents.append(index)
            offsets.append(vector)

    for child in skeleton.children.get("root", ()):
        visit(child, 0, np.zeros(3))
    return tuple(names), tuple(parents), np.asarray(offsets)


def amc_forward_kinematics(skeleton: ASFSkeleton, motion: AMCMotion) -> JointFrames:
    """World positions ``(F, J, 3)`` (file units) and orientations ``(F, J, 3, 3)`` of the
    joints of :func:`asf_joint_tree` (Acclaim convention, module docstring). float32."""
    if not isinstance(skeleton, ASFSkeleton) or not isinstance(motion, AMCMotion):
        raise ValueError("skeleton, motion: expected an ASFSkeleton and its AMCMotion")
    names, parents, offsets = asf_joint_tree(skeleton)
    num = motion.num_frames
    angles = np.zeros((num, len(names), 3))
    orders, axes, axis_orders = [], np.zeros((len(names), 3)), []
    bone_names = {b.name for b in skeleton.bones}
    for j, name in enumerate(names):
        if name == "root":
            dof = tuple(d for d in skeleton.root_order if d.startswith("r"))
            columns = [skeleton.root_order.index(d) for d in dof]
            axes[j], axis_order = skeleton.root_orientation, skeleton.root_axis
        elif name in bone_names:
            bone = skeleton.bone(name)
            dof, columns = bone.dof, list(range(len(bone.dof)))
            axes[j], axis_order = bone.axis, bone.axis_order
        else:
            dof, columns, axis_order = (), [], "XYZ"
        if dof:
            angles[:, j, : len(dof)] = motion.values[name][:, columns]
        letters = "".join(d[1] for d in dof)
        orders.append(letters + "".join(a for a in "xyz" if a not in letters))
        axis_orders.append(axis_order.lower())
    if not motion.degrees:
        angles = np.rad2deg(angles)
    if not skeleton.degrees:
        axes = np.rad2deg(axes)
    axis_matrices = joint_euler_matrices(axes, axis_orders)
    root = motion.values["root"]
    shift = root[:, [skeleton.root_order.index(t) for t in ("tx", "ty", "tz")]]
    translation = skeleton.root_position + shift
    return map_frame_blocks(
        lambda a, t: _amc_fk(parents, tuple(orders), a, t, axis_matrices, offsets),
        angles.astype(np.float32),
        translation.astype(np.float32),
    )


@partial(jax.jit, static_argnums=(0, 1))
def _amc_fk(parents, orders, angles, translation, axis_matrices, offsets) -> JointFrames:
    motion = joint_euler_matrices(angles, orders)
    local = axis_matrices @ motion @ jnp.swapaxes(axis_matrices, -1, -2)
    return forward_kinematics(parents, jnp.asarray(offsets, motion.dtype), local, translation)
