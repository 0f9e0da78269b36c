"""People scenes: procedural bodies posed by real motion capture, rendered from calibrated views.

A scene (issue "Body models, motion capture and the test world", section "The test world"):

1. **Subject.** Sex and anthropometric parameters are drawn from the published distributions
   (:mod:`jaxpose.body.anthropometry`), the body is built (:mod:`jaxpose.body.mesher`) and dressed
   in a shirt and trousers (loose or fitted) and, with some probability, a backpack
   (:mod:`jaxpose.body.clothing`).
2. **Pose.** Every requested mocap frame's semantic joints pose the dressed body by retargeting
   onto the body's own bone lengths and linear blend skinning; the ground-truth joints are the
   *posed body's* joints (its bone lengths, the mocap's bone directions and root path).
3. **Cameras.** One 640x480 view, or a ring of ``views`` cameras around the subject (4 as in
   paper 002), placed so that the whole motion stays in frame.
4. **Appearance.** Skin in plain colours, clothing in plain colours or textured with real
   photographs (scikit-image's brick, grass, gravel), a real photograph as background, a
   directional light with a slow gain drift (lighting changes), motion blur along the subject's
   image motion, defocus blur and sensor noise.
5. **Ground truth** (see :mod:`jaxpose.io.people_scene` for the folder format): 3D joints, their
   projections and depths per view, silhouettes, part labels, the subject's parameters and the
   per-model parameters that the estimators of papers 000 and 001 are scored on.

It uses only the z-buffer rasteriser and shading of :mod:`jaxpose.synth`; no estimator
likelihood or soft renderer. Everything random comes from ``seed``.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from jaxpose._atomic import check_new_folder
from jaxpose._checks import check_choice, check_int
from jaxpose.body import anthropometry, clothing, mesher, parts15
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS
from jaxpose.body.mocap import Clip, load_clip
from jaxpose.core.cameras import PerspectiveCamera
from jaxpose.io import people_scene
from jaxpose.synth import rig, shading

__all__ = [
    "BACKPACK_LABEL",
    "SceneOptions",
    "RenderedScene",
    "parse_frames",
    "render_scene",
    "write_people_scene",
]

BACKPACK_LABEL = len(parts15.PARTS15)
"""Part-label value of the backpack (body and clothing carry the label of the part below)."""

_BACKGROUNDS = ("coffee", "chelsea", "rocket", "motorcycle", "astronaut", "camera")
_CLOTH_TEXTURES = ("brick", "grass", "gravel")
_SKIN_TONES = ((0.96, 0.80, 0.69), (0.88, 0.67, 0.52), (0.74, 0.52, 0.37), (0.55, 0.37, 0.25),
               (0.36, 0.23, 0.15))  # fmt: skip


@dataclass(frozen=True)
class SceneOptions:
    """How a people scene looks.

    Attributes:
        views: number of cameras (1: a single view; >1: a ring around the subject).
        image_size: ``(H, W)`` pixels (640x480 by default).
        horizontal_fov_deg: horizontal field of view of every camera (degrees).
        sex: "female", "male" or None (drawn from the seed).
        backpack: True, False or None (drawn: one scene in three wears one).
        background: a photograph name from ``shading.PHOTOS`` for every view, or None (each
            view gets its own photograph, as cameras around a subject see different walls).
        noise_sigma: sensor noise (grey levels).
        max_defocus_sigma: defocus blur drawn uniformly up to this (pixels).
        motion_blur: blur each frame along the subject's image motion.
    """

    views: int = 1
    image_size: tuple[int, int] = (480, 640)
    horizontal_fov_deg: float = 55.0
    sex: str | None = None
    backpack: bool | None = None
    background: str | None = None
    noise_sigma: float = 2.0
    max_defocus_sigma: float = 0.8
    motion_blur: bool = True


@dataclass(frozen=True)
class RenderedScene:
    """A rendered scene in memory (what :func:`write_people_scene` puts on disk).

    Attributes:
        cameras: ``V`` cameras.
        rgb: ``(V, F, H, W, 3)`` uint8.
        masks: ``(V, F, H, W)`` bool silhouettes (body, clothing and backpack).
        labels: ``(V, F, H, W)`` int32, -1 background, else an index into ``PARTS15`` or
            ``BACKPACK_LABEL``.
        backgrounds: ``(V, H, W, 3)`` uint8 background plates (the empty scene through the same
            sensor), for background subtraction.
        ground_truth: arrays (``joints_3d`` ``(F, 21, 3)``, ``joints_2d`` ``(V, F, 21, 2)``,
            ``joint_depth`` ``(V, F, 21)``, ``model_*`` per-model parameters).
        meta: JSON-ready description (clip, frames, frame time, seed, subject, appearance).
    """

    cameras: tuple[PerspectiveCamera, ...]
    rgb: np.ndarray
    masks: np.ndarray
    labels: np.ndarray
    backgrounds: np.ndarray
    ground_truth: dict[str, np.ndarray]
    meta: dict[str, Any]


def parse_frames(text: str, n_frames: int) -> range:
    """Frames ``"A:B"`` or ``"A:B:S"`` (Python slice semantics, B exclusive) of a clip with
    ``n_frames`` frames; ``ValueError`` naming ``frames`` when empty or out of range."""
    parts = str(text).split(":")
    try:
        if len(parts) not in (2, 3):
            raise ValueError
        start, stop = int(parts[0]), int(parts[1])
        step = int(parts[2]) if len(parts) == 3 else 1
    except ValueError:
        raise ValueError(f"frames: expected A:B or A:B:S with integers, got {text!r}") from None
    if not 0 <= start < stop <= n_frames or step < 1:
        raise ValueError(
            f"frames: expected 0 <= A < B <= {n_frames} and S >= 1 for this clip, got {text!r}"
        )
    return range(start, stop, step)


def _subject(rng: np.random.Generator, seed: int, options: SceneOptions) -> clothing.DressedBody:
    sex = options.sex or str(rng.choice(anthropometry.SEXES))
    parameters = anthropometry.sample_parameters(seed, sex, 1)[0]
    body = mesher.build_body(parameters, sex)
    layers = [
        clothing.trousers(body, loose=bool(rng.random() < 0.5)),
        clothing.shirt(body, loose_sleeves=bool(rng.random() < 0.5)),
    ]
    wears_backpack = rng.random() < 1 / 3 if options.backpack is None else options.backpack
    if wears_backpack:
        layers.append(clothing.backpack(body))
    return clothing.dress(body, *layers)


def _cloth_material(rng: np.random.Generator, layer: clothing.Layer, pelvis: np.ndarray):
    colour = rng.uniform(0.1, 0.9, 3)
    if layer.name == "backpack" or rng.random() < 0.4:
        return shading.SolidColour(colour), "plain"
    name = str(rng.choice(_CLOTH_TEXTURES))
    texture = shading.texture_photo(name, tint=0.5 + 0.5 * colour)
    material = shading.CylindricalTexture(
        texture, origin=pelvis, axis=(0.0, 1.0, 0.0), period=0.6, repeats=2,
        points=np.asarray(layer.vertices),
    )  # fmt: skip
    return material, name


def _face_labels(dressed: clothing.DressedBody) -> list[np.ndarray]:
    """Part label of every face: the body's vertex labels, the part below for clothing."""
    body = dressed.body
    vertex_labels = np.asarray(body.part_labels)
    out = [vertex_labels[np.asarray(body.faces)[:, 0]]]
    for layer in dressed.layers:
        faces = np.asarray(layer.faces)
        if layer.name == "backpack":
            out.append(np.full(len(faces), BACKPACK_LABEL, np.int32))
        else:
            out.append(vertex_labels[np.asarray(layer.vertex_index)[faces[:, 0]]])
    return out


def _cameras(points: np.ndarray, rng: np.random.Generator, options: SceneOptions):
    """Cameras that keep every posed point ``(N, 3)`` in frame (with a 12% margin)."""
    K = rig.intrinsics_from_fov(options.image_size, options.horizontal_fov_deg)
    height, width = options.image_size
    centre = np.median(points, axis=0)
    low, high = points[:, 1].min(), points[:, 1].max()
    reach = np.linalg.norm((points - centre)[:, [0, 2]], axis=1).max()
    focal = K[0, 0]
    distance = reach + focal * max((high - low) / height, 2 * reach / width) / 0.88
    camera_height = 0.5 * (low + high) + rng.uniform(0.0, 0.4)
    azimuth = rng.uniform(0.0, 360.0)
    return rig.ring_rig(
        K, centre, distance, camera_height, options.views,
        start_azimuth_deg=azimuth, target_height=0.5 * (low + high),
    )  # fmt: skip


def _sensor(rgb, rng, options, defocus, velocity, gain):
    out = shading.adjust_lighting(rgb, gain=gain)
    speed = float(np.hypot(*velocity))
    if options.motion_blur and speed >= 2.0:
        length = int(min(2 * round(speed / 2) + 1, 15))
        angle = float(np.degrees(np.arctan2(velocity[1], velocity[0])))
        out = shading.motion_blur(out, length, angle)
    if defocus > 0.05:
        out = shading.defocus_blur(out, defocus)
    return shading.add_pixel_noise(out, options.noise_sigma, rng)


def _model_parameters(joints: np.ndarray) -> dict[str, np.ndarray]:
    """Per-model ground truth of the posed joints ``(F, 21, 3)``: paper 000's 10-part
    quaternions and paper 001's 22 elliptic-cylinder DOF (fitted, with the fit's RMS in m)."""
    from jaxpose.body import elliptic, parts10

    fit = elliptic.fit_to_joints(elliptic.EllipticBody.from_joints(joints), joints)
    return {
        "model_part10_quaternions": np.asarray(parts10.to_quaternions(joints), np.float32),
        "model_elliptic_dof": np.asarray(fit.dof, np.float32),
        "model_elliptic_rms": np.asarray(fit.rms, np.float32),
    }


def render_scene(
    clip: Clip | str | os.PathLike,
    frames: Sequence[int] | range | str,
    *,
    seed: int = 0,
    options: SceneOptions = SceneOptions(),
    progress: Callable[[int, int], None] | None = None,
) -> RenderedScene:
    """Render a people scene (module docstring) from a mocap clip.

    Args:
        clip: a loaded :class:`~jaxpose.body.mocap.Clip` or a BVH/AMC path.
        frames: frame indices of the clip, a ``range``, or ``"A:B[:S]"``.
        seed: everything random (subject, clothing, cameras, light, noise) derives from it.
        options: :class:`SceneOptions`.
        progress: optional callback ``(done, total)`` called after each rendered image.

    Returns:
        A :class:`RenderedScene`.
    """
    seed = check_int("seed", seed, minimum=0)
    check_int("options.views", options.views, minimum=1)
    if options.background is not None:
        check_choice("options.background", options.background, tuple(shading.PHOTOS))
    if not isinstance(clip, Clip):
        clip = load_clip(clip)
    if isinstance(frames, str):
        frames = parse_frames(frames, clip.num_frames)
    frames = np.asarray(list(frames), np.int64)
    if frames.size == 0 or frames.min() < 0 or frames.max() >= clip.num_frames:
        raise ValueError(f"frames: expected indices in [0, {clip.num_frames}) for {clip.name}")

    rng = np.random.default_rng(seed)
    dressed = _subject(rng, seed, options)
    body_vertices, layer_vertices, joints = clothing.pose_dressed(
        dressed, clip.joints()[frames].astype(np.float32)
    )
    surfaces = [np.asarray(body_vertices)] + [np.asarray(v) for v in layer_vertices]
    joints = np.asarray(joints, np.float32)
    cameras = _cameras(np.concatenate([s.reshape(-1, 3) for s in surfaces]), rng, options)

    pelvis = np.asarray(dressed.body.joints)[JOINT_INDEX["pelvis"]]
    skin = shading.SolidColour(_SKIN_TONES[rng.integers(len(_SKIN_TONES))])
    cloth = [_cloth_material(rng, layer, pelvis) for layer in dressed.layers]
    materials = [skin] + [m for m, _ in cloth]
    all_faces = [np.asarray(dressed.body.faces)] + [np.asarray(la.faces) for la in dressed.layers]
    face_labels = _face_labels(dressed)
    first = int(rng.integers(len(_BACKGROUNDS)))
    background_names = [
        options.background or _BACKGROUNDS[(first + v) % len(_BACKGROUNDS)]
        for v in range(len(cameras))
    ]
    to_light = rng.normal(size=3) * (1.0, 0.3, 1.0) + (0.0, 1.5, 0.0)
    light = shading.DirectionalLight(direction=to_light, diffuse=rng.uniform(0.6, 0.85),
                                     ambient=rng.uniform(0.2, 0.35))  # fmt: skip
    drift_phase, drift_period = rng.uniform(0, 2 * np.pi), rng.uniform(2.0, 6.0)

    n_views, n_frames = len(cameras), len(frames)
    joints_2d = np.empty((n_views, n_frames, len(SEMANTIC_JOINTS), 2), np.float32)
    joint_depth = np.empty((n_views, n_frames, len(SEMANTIC_JOINTS)), np.float32)
    height, width = options.image_size
    rgb = np.empty((n_views, n_frames, height, width, 3), np.uint8)
    masks = np.empty((n_views, n_frames, height, width), bool)
    labels = np.empty((n_views, n_frames, height, width), np.int32)
    plates = np.empty((n_views, height, width, 3), np.uint8)
    for v, camera in enumerate(cameras):
        joints_2d[v], joint_depth[v] = camera.project(joints), camera.depth(joints)
        defocus = rng.uniform(0.0, options.max_defocus_sigma)
        background = shading.background_photo(background_names[v], options.image_size)
        plates[v] = _sensor(background, rng, options, defocus, np.zeros(2), 1.0)
        pelvis_2d = joints_2d[v, :, JOINT_INDEX["pelvis"]]
        velocity = np.gradient(pelvis_2d, axis=0) if n_frames > 1 else np.zeros((1, 2))
        for f in range(n_frames):
            meshes = [
                shading.ShadedMesh(s[f], faces, material, labels=lab)
                for s, faces, material, lab in zip(surfaces, all_faces, materials, face_labels,
                                                   strict=True)
            ]  # fmt: skip
            out = shading.render_rgbd(meshes, camera, options.image_size,
                                      background=background, light=light)  # fmt: skip
            t = frames[f] * clip.frame_time
            gain = 1.0 + 0.08 * np.sin(2 * np.pi * t / drift_period + drift_phase)
            rgb[v, f] = _sensor(out["rgb"], rng, options, defocus, velocity[f], gain)
            masks[v, f] = out["silhouette"]
            labels[v, f] = out["labels"]
            if progress is not None:
                progress(v * n_frames + f + 1, n_views * n_frames)

    ground_truth = {"joints_3d": joints, "joints_2d": joints_2d, "joint_depth": joint_depth}
    ground_truth.update(_model_parameters(joints))
    meta = {
        "clip": clip.name,
        "clip_source": str(clip.source),
        "skeleton": clip.skeleton,
        "frames": frames.tolist(),
        "frame_time": clip.frame_time * (int(frames[1] - frames[0]) if n_frames > 1 else 1),
        "seed": seed,
        "joint_names": list(SEMANTIC_JOINTS),
        "part_names": list(parts15.PARTS15) + ["backpack"],
        "subject": {
            "sex": dressed.body.sex,
            "parameters": dict(
                zip(
                    anthropometry.PARAMETER_NAMES,
                    np.asarray(dressed.body.parameters).tolist(),
                    strict=True,
                )
            ),
            "garments": [layer.name for layer in dressed.layers],
        },  # fmt: skip
        "appearance": {
            "backgrounds": background_names,
            "garment_textures": [name for _, name in cloth],
            "noise_sigma": options.noise_sigma,
        },
    }
    return RenderedScene(tuple(cameras), rgb, masks, labels, plates, ground_truth, meta)


def write_people_scene(
    out: str | os.PathLike,
    clip: Clip | str | os.PathLike,
    frames: Sequence[int] | range | str,
    *,
    seed: int = 0,
    options: SceneOptions = SceneOptions(),
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render (:func:`render_scene`) and write a scene folder atomically
    (:func:`jaxpose.io.people_scene.write_scene`); returns the folder."""
    out = Path(out)
    check_new_folder("out", out)
    scene = render_scene(clip, frames, seed=seed, options=options, progress=progress)
    return people_scene.write_scene(
        out, meta=scene.meta, cameras=scene.cameras, rgb=scene.rgb, masks=scene.masks,
        labels=scene.labels, ground_truth=scene.ground_truth, backgrounds=scene.backgrounds,
    )  # fmt: skip
