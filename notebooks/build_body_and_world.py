"""Write and execute ``notebooks/body_and_world.ipynb`` (run from the repository root).

The notebook's source lives here so that reviews see plain Python; ``python
notebooks/build_body_and_world.py`` rebuilds the executed notebook with its figures in the full
configuration. With ``JAXPOSE_QUICK=1`` in the environment (as ``tests/test_notebooks.py`` sets
it) the same cells run with fewer samples and frames and smaller images.
"""

from pathlib import Path

from _builder import Cells

NB = Cells()
md, code = NB.md, NB.code


md(
    """# Bodies, motion capture and the test world

This walkthrough shows the human body models of `jaxpose.body` and the synthetic world of
`jaxpose.synth` that the four systems are measured in:

1. real CMU motion capture as a skeleton over time (metres, Y up),
2. the documented train/test split of the clips,
3. paper 000's 10-part body and its limb priors, sampled per part in the style of paper 000
   Fig. 2, with their held-out likelihoods,
4. procedural bodies of different anthropometry (ANSUR II statistics), their part labels,
   girths and 73 landmarks, and a dressed body,
5. a rendered people scene from a calibrated rig of four cameras with its ground truth,
6. paper 001's elliptic-cylinder body and paper 002's tapered-cylinder skeleton.

Every number below is computed by the library's public functions. Setting `JAXPOSE_QUICK=1`
runs the same cells with fewer samples and frames and smaller images (the tests do)."""
)

code(
    """%matplotlib inline
import os

import jax
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Ellipse

from jaxpose.body import (
    anthropometry,
    clothing,
    elliptic,
    landmarks,
    mesher,
    mocap,
    parts10,
    parts15,
    priors,
    tapered,
)
from jaxpose.body.joints import JOINT_INDEX, SEMANTIC_JOINTS, joint_indices
from jaxpose.core.cameras import OrthographicCamera
from jaxpose.synth import people, rig, shading

QUICK = os.environ.get("JAXPOSE_QUICK") == "1"
N_PRIOR_SAMPLES = 600 if QUICK else 2000  # ancestral samples from the limb priors
TEST_STRIDE = 40 if QUICK else 4  # every n-th test frame scored (4: the fit's 30 fps)
BODY_PX_PER_M = 60 if QUICK else 150  # orthographic body renders
SCENE_SIZE = (120, 160) if QUICK else (300, 400)  # (H, W) of each scene view
SCENE_FRAMES = "100:101" if QUICK else "100:160:20"  # frames of the 10_04 walk
FIT_FRAMES = 2 if QUICK else 5  # walk frames converted to paper 001's 22 DOF
plt.rcParams.update({"figure.dpi": 72, "savefig.dpi": 72, "font.size": 9})
print("configuration:", "quick" if QUICK else "full")"""
)

code(
    '''# Bones of the semantic skeleton: the 15 parts of the procedural body plus the lateral bones
# from the neck to the shoulders and from the pelvis to the hips.
LATERAL = [("neck", "l_shoulder"), ("neck", "r_shoulder"), ("pelvis", "l_hip"), ("pelvis", "r_hip")]
BONES = list(parts15.PART_JOINTS) + [joint_indices(pair) for pair in LATERAL]
PART10_BONES = [joint_indices(pair) for pair in parts10.PART_JOINTS + tuple(LATERAL)]
SIDE_COLOURS = {"l_": "tab:red", "r_": "tab:blue"}


def bone_colour(distal):
    name = SEMANTIC_JOINTS[distal]
    return SIDE_COLOURS.get(name[:2], "k")


def draw_skeleton(ax, points, bones=BONES, **style):
    """Draw joints ``points`` (21, 2) as a stick figure: left red, right blue, centre black."""
    for a, b in bones:
        ax.plot(points[[a, b], 0], points[[a, b], 1], color=bone_colour(b), **style)


def rotate_y(points, angle):
    """Rotate ``points`` (..., 3) by ``angle`` radians about the world vertical (+Y)."""
    c, s = np.cos(angle), np.sin(angle)
    return points @ np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]).T


# Frame 0 of the Daz-converted clips is the conversion's T-shaped reference pose, blended into
# the motion over the next few frames (joints jump by up to 0.2 m per frame there): start later.
FIRST = 10


def facing_forward(joints):
    """Joints (F, 21, 3) turned about Y so that frame FIRST faces +Z, its pelvis above 0."""
    heading = parts10.split_heading(parts10.torso_frame(joints[FIRST]).rotation)
    turned = rotate_y(joints, -float(heading.yaw))
    return turned - turned[FIRST, JOINT_INDEX["pelvis"]] * np.array([1.0, 0.0, 1.0])'''
)

md(
    """## 1. A motion-capture skeleton over time

`jaxpose.body.mocap` reads the CMU clips (three BVH skeleton conventions and the original
ASF/AMC), runs forward kinematics and maps every skeleton onto the 21 shared
`SEMANTIC_JOINTS`, in **metres with Y up**. Below: the 10_04 walk and the 14_12 wash-windows
clip at six instants, from the side (horizontal axis: the subject's forward direction at the
first frame shown) and from the front (the subject's left on the right of the plot), each
figure moved to its own slot. Red bones are the subject's left, blue the right. Time is
`frame * clip.frame_time` seconds (1/120 s for these clips).

Frame 0 of the Daz-converted clips (most of the catalogue) is the converter's T-shaped
reference pose, blended into the motion over the next few frames; it shows as the spike at
t = 0 in the trajectories below, and the figures start at frame 10 (the loader drops the
reference frame only for the mb2 files). All catalogued clips are loaded once here and reused
below."""
)

code(
    """loaded = {(info.name, info.skeleton): info.load() for info in mocap.CLIPS}
walk, wash = loaded[("10_04", "daz")], loaded[("14_12", "daz")]
fig, axes = plt.subplots(4, 1, figsize=(10, 9))
for row, (clip, label) in enumerate([(walk, "10_04 walk"), (wash, "14_12 wash windows")]):
    joints = facing_forward(clip.joints())
    frames = np.linspace(FIRST, clip.num_frames - 1, 6).astype(int)
    for view, (axis, name) in enumerate([(2, "side (z forward)"), (0, "front (x left)")]):
        ax = axes[2 * row + view]
        for slot, f in enumerate(frames):
            shift = slot * 1.1 - joints[f, JOINT_INDEX["pelvis"], axis]
            draw_skeleton(ax, joints[f][:, [axis, 1]] + [shift, 0.0], lw=2)
            ax.text(slot * 1.1, -0.12, f"t = {f * clip.frame_time:.2f} s", ha="center")
        ax.set(aspect="equal", ylim=(-0.2, 1.95), xticks=[], ylabel="height y (m)")
        ax.set_title(f"{label}: {name}", loc="left")
print(
    f"{walk.name}: {walk.skeleton} skeleton, {walk.num_frames} frames, "
    f"{walk.num_frames * walk.frame_time:.2f} s; joints array {walk.joints().shape} in metres"
)
print(
    f"{wash.name}: {wash.skeleton} skeleton, {wash.num_frames} frames, "
    f"{wash.num_frames * wash.frame_time:.2f} s"
)
fig.tight_layout()"""
)

md(
    """The trajectories: the pelvis path seen from above (the walk goes about 4 m forward in
4.6 s, the window washer stays in place), and the heights of the pelvis and both wrists over
time: the walk's pelvis bobs with every step and its wrists swing in antiphase; the washer's
right wrist works at head height while the left one stays near the hip."""
)

code(
    """fig, axes = plt.subplots(1, 3, figsize=(12, 3.6))
for clip, label in [(walk, "10_04 walk"), (wash, "14_12 wash windows")]:
    joints = facing_forward(clip.joints())
    pelvis = joints[:, JOINT_INDEX["pelvis"]]
    axes[0].plot(pelvis[FIRST:, 2], pelvis[FIRST:, 0], label=label)
for ax, (clip, label) in zip(
    axes[1:], [(walk, "10_04 walk"), (wash, "14_12 wash windows")], strict=True
):
    time = np.arange(clip.num_frames) * clip.frame_time
    for name in ("pelvis", "l_wrist", "r_wrist"):
        ax.plot(
            time, clip.joints([name])[:, 0, 1], label=name, color=SIDE_COLOURS.get(name[:2], "k")
        )
    ax.set(xlabel="time (s)", ylabel="height y (m)", title=label)
    ax.legend(fontsize=8)
axes[0].set(
    xlabel="z (m, forward)",
    ylabel="x (m, subject's left)",
    ylim=(-0.8, 0.8),
    title="pelvis path on the ground plane",
)
axes[0].legend(fontsize=8)
fig.tight_layout()"""
)

md(
    """## 2. The train/test split

The split is by trial (`mocap.clips(split=...)`, documented in `jaxpose.body.mocap`): every
action class present has training and test trials, except the calibration pose. 01_01 is
stored twice (BVH and ASF/AMC) and counts once. The limb priors below are fitted on the
training trials and scored on the test trials."""
)

code(
    """frames_of = {name: clip.num_frames for (name, _), clip in loaded.items()}
print(f"{'split':<6} {'trial':<7} {'format':<5} {'action':<12} {'frames':>7} {'seconds':>8}")
for split in mocap.SPLITS:
    for info in mocap.clips(split=split):
        clip = loaded[(info.name, info.skeleton)]
        print(
            f"{split:<6} {info.name:<7} {info.skeleton:<5} {info.action:<12} "
            f"{clip.num_frames:>7} {clip.num_frames * clip.frame_time:>8.1f}"
        )
print()
totals = {}
for split in mocap.SPLITS:
    trials = {info.name: info.action for info in mocap.clips(split=split)}
    totals[split] = {
        a: sum(frames_of[t] for t, b in trials.items() if b == a) for a in mocap.ACTIONS
    }
    print(f"{split}: {len(trials)} trials, {sum(frames_of[t] for t in trials)} frames")
fig, ax = plt.subplots(figsize=(8, 3))
x = np.arange(len(mocap.ACTIONS))
for offset, split in [(-0.2, "train"), (0.2, "test")]:
    ax.bar(x + offset, [totals[split][a] for a in mocap.ACTIONS], width=0.4, label=split)
ax.set_xticks(x, mocap.ACTIONS)
ax.set(ylabel="frames (120 / 60 fps)", title="frames per action class and split")
ax.legend();"""
)

md(
    """## 3. Paper 000's 10-part body and its limb priors

Paper 000 (Daubney & Xie, sec. 2) models the body as ten rigid parts of fixed length, each
part's state a unit quaternion in the torso frame (`jaxpose.body.parts10`: swing rotations from
a rest direction; the torso's own row holds its heading-free lean). For every edge of the tree a
Gaussian mixture over the child's and the parent's quaternions, with partitioned diagonal
covariances, gives the limb conditional `p(x_i | x_j)` of eq. 1 (`jaxpose.body.priors`). The
fitted mixtures ship in `jaxpose/body/assets/limb_priors.npz`, written by
`python -m jaxpose.body.priors fit`; the file also stores the model selection over `K` and the
held-out log-likelihoods on the test split:"""
)

code(
    """limb_priors = priors.load_priors()
with np.load(priors.DEFAULT_PATH) as stored:
    fit = {name: stored[name] for name in stored.files if not name.startswith(("edge_", "part_"))}
print(
    f"K = {int(fit['k'])} components per mixture, chosen over K = {fit['table_k'].min()}.."
    f"{fit['table_k'].max()} by the held-out tree log-likelihood"
)
print(
    f"train: {int(fit['n_train_frames'])} frames of {len(fit['train_clips'])} trials, "
    f"test: {int(fit['n_test_frames'])} frames of {len(fit['test_clips'])} trials "
    f"(every {int(fit['config_stride'])}th frame), "
    f"variance floor {float(fit['config_var_floor'])}"
)
print(
    f"held-out mean log-likelihood per frame: tree {float(fit['heldout_tree']):.2f}, "
    f"independent {float(fit['heldout_independent']):.2f} nats"
)
tree_by_k = fit["table_heldout_root"] + fit["table_heldout"].sum(axis=1)
fig, ax = plt.subplots(figsize=(6, 3))
ax.plot(fit["table_k"], tree_by_k, marker="o", label="tree: p(x_torso) prod p(x_i | x_j)")
ax.plot(
    fit["table_k"],
    fit["table_heldout_independent"].sum(axis=1),
    marker="s",
    label="independent: prod p(x_i)",
)
ax.axvline(int(fit["k"]), color="gray", ls=":")
ax.set(xlabel="components K", ylabel="nats / test frame", title="held-out log-likelihood")
ax.legend(fontsize=8);"""
)

md(
    """### Prior samples per part (paper 000 Fig. 2)

Whole bodies are drawn by ancestral sampling down the tree with an upright torso
(`LimbPriors.sample`), placed with the priors' body dimensions (`parts10.to_joints`) and the
end point of every part (head top, elbows, wrists, knees, ankles) is plotted, coloured by the
mixture component of that part's edge that generated it (left). On the right, as in the
paper's figure, a Gaussian is fitted in R^3 to each component's end points
(`priors.component_ellipsoids`) and its 2-sigma ellipse is drawn projected onto the front
(x-y) and side (z-y) planes. Different quaternion components land in different regions of
space, and several parts are clearly multi-modal (paper 000 sec. 2)."""
)

code(
    """key = jax.random.key(0)
sample = limb_priors.sample(key, N_PRIOR_SAMPLES)  # upright torso (identity lean)
upright = parts10.torso_rotation(sample.quats[:, 0])
sampled = np.asarray(parts10.to_joints(limb_priors.model, sample.quats, np.zeros(3), upright))
component = np.asarray(sample.component)
colours = plt.cm.tab20(np.arange(20))
torso_bones = [joint_indices(p) for p in [("pelvis", "neck")] + LATERAL]
fig, axes = plt.subplots(2, 2, figsize=(8.5, 9))
worst = 0.0
for part in range(1, len(parts10.PART_NAMES)):
    end = JOINT_INDEX[parts10.PART_JOINTS[part][1]]
    points, comp = sampled[:, end], component[:, part]
    ell = priors.component_ellipsoids(limb_priors, part, N_PRIOR_SAMPLES, key)
    for k in np.flatnonzero(np.asarray(ell.count) > 0):  # same key: the same samples
        worst = max(worst, float(np.abs(points[comp == k].mean(0) - ell.mean[k]).max()))
    for row, h in enumerate([0, 2]):  # front (x, y) and side (z, y) planes
        axes[row, 0].scatter(points[:, h], points[:, 1], s=1.5, c=colours[comp % 20])
        for k in np.flatnonzero(np.asarray(ell.count) >= 10):
            cov = np.asarray(ell.cov[k])[np.ix_([h, 1], [h, 1])]
            values, vectors = np.linalg.eigh(cov)
            angle = np.degrees(np.arctan2(vectors[1, 1], vectors[0, 1]))
            axes[row, 1].add_patch(
                Ellipse(
                    np.asarray(ell.mean[k])[[h, 1]],
                    *(4 * np.sqrt(values[::-1])),
                    angle=angle,
                    fill=False,
                    color=colours[k % 20],
                    lw=1.2,
                )
            )
            axes[row, 1].plot(*np.asarray(ell.mean[k])[[h, 1]], ".", color=colours[k % 20])
for row, (h, plane) in enumerate([(0, "front: x (left)"), (2, "side: z (forward)")]):
    for col, what in enumerate(["samples by component", "2-sigma ellipse per component"]):
        ax = axes[row, col]
        draw_skeleton(ax, sampled[0][:, [h, 1]], bones=torso_bones, lw=3)
        ax.set(
            aspect="equal",
            xlim=(-1.0, 1.0),
            ylim=(-1.0, 1.3),
            xlabel=f"{plane} (m)",
            ylabel="y (m)",
            title=f"{what}, {plane.split(':')[0]}",
        )
print(
    f"{N_PRIOR_SAMPLES} bodies; {len(parts10.PART_NAMES) - 1} parts x {int(fit['k'])} "
    f"components; component means agree with component_ellipsoids to {worst:.1e} m"
)
fig.tight_layout()"""
)

md(
    """Whole bodies from the same prior (ancestral samples, upright torso; the 10-part body
defines 15 joints): plausible standing, stepping and reaching poses."""
)

code(
    """fig, axes = plt.subplots(2, 1, figsize=(11, 5.6))
for ax, (h, plane) in zip(axes, [(0, "front (x left)"), (2, "side (z forward)")], strict=True):
    for slot in range(8):
        draw_skeleton(ax, sampled[slot][:, [h, 1]] + [slot * 1.2, 0.0], bones=PART10_BONES, lw=2)
    ax.set(aspect="equal", xticks=[], ylabel="y (m)", title=f"prior samples, {plane}")
fig.tight_layout()"""
)

md(
    """### Scoring test frames

The tree model scores a body by `log p(x_torso) + sum log p(x_i | x_j)`, the independent model
by `sum log p(x_i)` (paper 000 Fig. 1 (a)-(b)). Both are evaluated here on the frames of every
test clip. With every 4th frame (the full configuration) the overall means reproduce the
figures stored in the priors file; the tree model scores higher on average, though not on
every clip or frame."""
)

code(
    """tests = mocap.clips(split="test")
test_clips = [loaded[(info.name, info.skeleton)].subsample(TEST_STRIDE) for info in tests]
states = parts10.to_quaternions(np.concatenate([clip.joints() for clip in test_clips]))
tree_all = np.asarray(limb_priors.log_prob(states))  # one batch: one compilation
indep_all = np.asarray(limb_priors.independent_log_prob(states))
clip_of = np.repeat(np.arange(len(tests)), [clip.num_frames for clip in test_clips])
print(f"{'test clip':<10} {'action':<11} {'frames':>6} {'tree':>8} {'indep':>8} {'tree wins':>9}")
for i, info in enumerate(tests):
    tree, indep = tree_all[clip_of == i], indep_all[clip_of == i]
    print(
        f"{info.name:<10} {info.action:<11} {len(tree):>6} {tree.mean():>8.2f} "
        f"{indep.mean():>8.2f} {np.mean(tree > indep):>9.0%}"
    )
print(
    f"all {len(tree_all)} frames: tree {tree_all.mean():.2f}, independent {indep_all.mean():.2f}"
    f" nats/frame (stored: {float(fit['heldout_tree']):.2f}, "
    f"{float(fit['heldout_independent']):.2f} on {int(fit['n_test_frames'])} frames)"
)
fig, ax = plt.subplots(figsize=(6, 3))
ax.hist(tree_all - indep_all, bins=40)
ax.axvline(0, color="k", lw=0.8)
ax.set(
    xlabel="log p_tree - log p_independent (nats)",
    ylabel="test frames",
    title="per-frame difference on the test clips",
);"""
)

md(
    """## 4. Bodies of different anthropometry

`jaxpose.body.anthropometry` holds sex-specific means and standard deviations of 22
measurements (ANSUR II, Gordon et al. 2014; see the module docstring for the table and its
caveat) and draws correlated parameter vectors from a two-factor model.
`jaxpose.body.mesher.build_body` deforms one watertight template mesh to each parameter vector,
so every body has the same vertices, 15 part labels, skinning weights and 73 landmarks (the
"registered scan" population of paper 002 sec. 3). Below, three female and three male bodies
are rendered with the test world's z-buffer rasteriser (`jaxpose.synth.shading.render_rgbd`)
through an orthographic camera (`core.cameras.OrthographicCamera`, oriented with
`synth.rig.look_at`), coloured by part label, each from the front and from its left side
at one scale."""
)

code(
    '''sexes = ("female", "male")
draws = {sex: anthropometry.sample_parameters(seed, sex, 3) for seed, sex in enumerate(sexes)}
bodies = [mesher.build_body(p, sex) for sex in sexes for p in draws[sex]]
PART_COLOURS = plt.cm.tab20(np.arange(len(parts15.PARTS15)))[:, :3]
VIEWS = {"front": (0.0, 0.0, 1.0), "side": (1.0, 0.0, 0.0)}  # camera direction from the body
EXTENTS = {"front": (2.1, 1.45), "side": (2.1, 0.8)}  # (height, width) of the field, metres


def ortho_camera(view, size, px_per_m, centre=(0.0, 0.9, 0.0)):
    """An orthographic camera looking at ``centre`` from ``VIEWS[view]``, Y up in the image."""
    centre = np.asarray(centre)
    R, _ = rig.look_at(centre + 3.0 * np.asarray(VIEWS[view]), centre)
    middle = (np.array(size[::-1]) - 1) / 2  # (u, v) of the image centre
    return OrthographicCamera(px_per_m, R, middle - px_per_m * (R @ centre)[:2])


def render(meshes, view, px_per_m=BODY_PX_PER_M, extent=None):
    """Render ShadedMeshes on white; ``extent`` (height, width) of the field in metres."""
    extent = EXTENTS[view] if extent is None else extent
    size = (round(extent[0] * px_per_m), round(extent[1] * px_per_m))
    camera = ortho_camera(view, size, px_per_m)
    light = shading.DirectionalLight(direction=(0.3, 0.6, 1.0), ambient=0.35, diffuse=0.65)
    out = shading.render_rgbd(meshes, camera, size, background=(1.0, 1.0, 1.0), light=light)
    return out, camera


def part_coloured(body):
    labels = np.asarray(body.part_labels)
    faces = np.asarray(body.faces)
    material = shading.VertexColours(PART_COLOURS[labels])
    return shading.ShadedMesh(body.vertices, faces, material, labels=labels[faces[:, 0]])


ratios = [EXTENTS[view][1] for view in VIEWS] * 3  # one scale for every panel
fig, axes = plt.subplots(2, len(ratios), figsize=(11, 7.6), width_ratios=ratios)
for i, body in enumerate(bodies):
    row, col = divmod(i, 3)
    for j, view in enumerate(VIEWS):
        out, _ = render([part_coloured(body)], view)
        axes[row, 2 * col + j].imshow(out["rgb"])
        axes[row, 2 * col + j].axis("off")
    stature = np.ptp(np.asarray(body.vertices)[:, 1])
    axes[row, 2 * col].set_title(f"{body.sex} {col + 1}: {stature:.2f} m", loc="left")
handles = [plt.Rectangle((0, 0), 1, 1, color=c) for c in PART_COLOURS]
fig.legend(handles, parts15.PARTS15, loc="lower center", ncol=8, fontsize=8)
fig.tight_layout(rect=(0, 0.06, 1, 1))'''
)

md(
    """Stature and girths of the six bodies: the anthropometric parameter (target) and the value
measured on the mesh (height of the rest-pose mesh; perimeters of slices normal to the bone at
`mesher.GIRTH_SITES`, `mesher.measure_girths`), in centimetres."""
)

code(
    """names = [
    "chest_circumference",
    "waist_circumference",
    "hip_circumference",
    "thigh_circumference",
    "upper_arm_circumference",
]
print(f"{'body':<9} {'stature':>15}" + "".join(f" {n.split('_circ')[0]:>15}" for n in names))
print(f"{'':<9} {'param / mesh':>15}" + f" {'param / mesh':>15}" * len(names))
for i, body in enumerate(bodies):
    p = dict(zip(anthropometry.PARAMETER_NAMES, np.asarray(body.parameters), strict=True))
    girths = mesher.measure_girths(body)
    height = np.ptp(np.asarray(body.vertices)[:, 1])
    cells = [f"{100 * p['stature']:6.1f} / {100 * height:6.1f}"]
    cells += [f"{100 * p[n]:6.1f} / {100 * girths[n]:6.1f}" for n in names]
    print(f"{body.sex + ' ' + str(i % 3 + 1):<9}" + "".join(f" {c:>15}" for c in cells))"""
)

md(
    """The 73 named landmarks (after the CAESAR list) on the first body, front and side views.
Filled markers are visible from the camera (the rendered depth at the landmark's pixel equals
the landmark's own depth within 3 cm), hollow ones are hidden behind the surface. A few are
named."""
)

code(
    """body = bodies[0]
marks = np.stack(list(body.landmarks.values()))
named = [
    "vertex",
    "cervicale",
    "suprasternale",
    "l_acromion",
    "r_olecranon",
    "l_dactylion",
    "crotch",
    "r_patella",
    "l_lateral_malleolus",
    "l_digit_ii",
    "l_asis",
    "r_psis",
]
fig, axes = plt.subplots(1, 2, figsize=(8, 7), width_ratios=[EXTENTS[v][1] for v in VIEWS])
for ax, view in zip(axes, VIEWS, strict=True):
    out, camera = render([part_coloured(body)], view, px_per_m=1.5 * BODY_PX_PER_M)
    uv = np.asarray(camera.project(marks))
    col, row = np.rint(uv).astype(int).T
    height, width = out["depth"].shape
    inside = (col >= 0) & (col < width) & (row >= 0) & (row < height)
    surface = np.where(
        inside, out["depth"][row.clip(0, height - 1), col.clip(0, width - 1)], np.inf
    )
    seen = np.abs(surface - np.asarray(camera.depth(marks))) < 0.03
    ax.imshow(out["rgb"])
    ax.scatter(*uv[seen].T, s=18, c="k", edgecolors="w", linewidths=0.5)
    ax.scatter(*uv[~seen].T, s=18, facecolors="none", edgecolors="k", linewidths=0.8)
    for name in named:
        i = landmarks.LANDMARK_NAMES.index(name)
        if seen[i]:
            ax.annotate(name, uv[i], xytext=(4, -4), textcoords="offset points", fontsize=7)
    ax.set_title(f"{view}: {seen.sum()} of {len(marks)} landmarks visible")
    ax.axis("off")
fig.tight_layout()"""
)

md(
    """A dressed body (`jaxpose.body.clothing`): loose trousers and sleeves are the skin
inflated along its normals, flaring towards the cuffs; the backpack is a tapered rounded box
rigidly skinned to the torso (paper 002 sec. 7.1). Posed by a frame of the wash-windows clip
(retargeting onto the body's own bone lengths and linear blend skinning, paper 002 sec. 6);
the label map gives the part below each garment and one label to the backpack."""
)

code(
    """wearer = bodies[4]
dressed = clothing.dress(
    wearer,
    clothing.trousers(wearer, loose=True),
    clothing.shirt(wearer, loose_sleeves=True),
    clothing.backpack(wearer),
)
pose = facing_forward(wash.joints())[[wash.num_frames // 3]]
posed_body, posed_layers, _ = clothing.pose_dressed(dressed, pose)
cloth_colours = {
    "shirt": (0.2, 0.45, 0.7),
    "trousers": (0.25, 0.25, 0.3),
    "backpack": (0.8, 0.5, 0.1),
}
labels = np.asarray(wearer.part_labels)
meshes = [
    shading.ShadedMesh(
        np.asarray(posed_body)[0],
        wearer.faces,
        shading.SolidColour((0.88, 0.67, 0.52)),
        labels=labels[np.asarray(wearer.faces)[:, 0]],
    )
]
for layer, vertices in zip(dressed.layers, posed_layers, strict=True):
    faces = np.asarray(layer.faces)
    below = (
        np.full(len(faces), people.BACKPACK_LABEL)
        if layer.name == "backpack"
        else labels[np.asarray(layer.vertex_index)[faces[:, 0]]]
    )
    meshes.append(
        shading.ShadedMesh(
            np.asarray(vertices)[0],
            faces,
            shading.SolidColour(cloth_colours[layer.name]),
            labels=below,
        )
    )
fig, axes = plt.subplots(1, 4, figsize=(10, 6))
for i, view in enumerate(VIEWS):
    out, _ = render(meshes, view, extent=(2.3, 1.3))
    axes[2 * i].imshow(out["rgb"])
    axes[2 * i + 1].imshow(np.ma.masked_less(out["labels"], 0), cmap="tab20", vmin=0, vmax=19)
    axes[2 * i].set_title(f"dressed, {view}")
    axes[2 * i + 1].set_title(f"part labels, {view}")
for ax in axes:
    ax.axis("off")
fig.tight_layout()"""
)

md(
    """## 5. A people scene from four calibrated views

`jaxpose.synth.people.render_scene` draws a subject (sex, anthropometry, clothing textured with
scikit-image photographs or plain, maybe a backpack), poses it by the mocap frames, places a
ring of cameras around it (4 as in paper 002) and renders every view with real photographs as
backgrounds, lighting drift, blur and sensor noise. The ground truth travels with the images:
3D joints, their 2D projections and depths per view, silhouettes, part labels and per-model
parameters. The first frame of the scene is shown with the ground-truth 2D joints and
skeleton, and below it the part-label map with the silhouette outline."""
)

code(
    """options = people.SceneOptions(views=4, image_size=SCENE_SIZE)
scene = people.render_scene(walk, SCENE_FRAMES, seed=3, options=options)
truth = scene.ground_truth
fig, axes = plt.subplots(2, 4, figsize=(9.5, 4.3))
for v in range(len(scene.cameras)):
    axes[0, v].imshow(scene.rgb[v, 0])
    draw_skeleton(axes[0, v], truth["joints_2d"][v, 0], lw=1.5)
    axes[0, v].plot(*truth["joints_2d"][v, 0].T, "y.", ms=4)
    axes[1, v].imshow(np.ma.masked_less(scene.labels[v, 0], 0), cmap="tab20", vmin=0, vmax=19)
    axes[1, v].contour(scene.masks[v, 0], levels=[0.5], colors="k", linewidths=0.6)
    axes[0, v].set_title(f"view {v}: {scene.meta['appearance']['backgrounds'][v]}")
    for ax in axes[:, v]:
        ax.axis("off")
reprojected = np.stack([np.asarray(c.project(truth["joints_3d"])) for c in scene.cameras])
subject = scene.meta["subject"]
print(
    f"subject: {subject['sex']}, stature {subject['parameters']['stature']:.3f} m, "
    f"wearing {', '.join(subject['garments'])}; textures {scene.meta['appearance']}"
)
print(
    f"frames {scene.meta['frames']}, rgb {scene.rgb.shape}, joints_3d {truth['joints_3d'].shape}"
    f", joints_2d {truth['joints_2d'].shape}"
)
print(
    "max |camera.project(joints_3d) - joints_2d| =",
    f"{np.abs(reprojected - truth['joints_2d']).max():.1e} px",
)
print(
    f"paper 001 DOF fit of the posed joints: RMS {1000 * truth['model_elliptic_rms'].max():.1f}"
    " mm at most"
)
fig.tight_layout()"""
)

md(
    """The command line writes the same scene (same seed, size and frames) as a scene folder in
the on-disk format of `jaxpose.io.people_scene`, which `jaxpose pose`, `track` and `multiview`
read:"""
)

code(
    """height, width = SCENE_SIZE
print(
    f"jaxpose synth people --clip 10_04 --frames {SCENE_FRAMES} --views 4 "
    f"--size {width}x{height} --seed 3 --out scene_10_04"
)"""
)

md(
    """## 6. Paper 001's elliptic cylinders and paper 002's tapered skeleton

Paper 001 (sec. 2.1) poses truncated elliptic cylinders with 22 degrees of freedom (3 root
translations and 19 Euler angles) within joint limits; a surface point is a part with its
(length, angle) coordinates. `elliptic.fit_to_joints` converts mocap frames to those DOF by
bounded, batched least squares (the ground truth and initialisation of paper 001's tracker);
the surface points of the fitted bodies are drawn with the mocap joints they were fitted to
(black dots)."""
)

code(
    """walk_joints = facing_forward(walk.joints())
cylinders = elliptic.EllipticBody.from_joints(walk_joints)
frames = np.linspace(FIRST, walk.num_frames - 1, FIT_FRAMES).astype(int)
fitted = elliptic.fit_to_joints(cylinders, walk_joints[frames])
grid = elliptic.sample_surface(cylinders, 6, 12)
surface, _ = elliptic.surface_points(cylinders, fitted.dof, grid.part, grid.u, grid.theta)
surface = np.asarray(surface)
fig, ax = plt.subplots(figsize=(11, 3.6))
for f in range(len(frames)):
    ax.scatter(surface[f, :, 2], surface[f, :, 1], s=2, c=np.asarray(grid.part), cmap="tab10")
    ax.plot(walk_joints[frames[f], :, 2], walk_joints[frames[f], :, 1], "k.", ms=4)
ax.set(
    aspect="equal",
    xlabel="z (m, forward)",
    ylabel="y (m)",
    title="fitted elliptic-cylinder bodies along the walk (side view)",
)
print("fit RMS per frame (mm):", np.round(1000 * np.asarray(fitted.rms), 1))
print(
    "limit penalty of the fitted states (rad):",
    np.round(np.asarray(elliptic.limit_penalty(fitted.dof)), 4),
)"""
)

md(
    """Paper 002 (secs. 3 and 5) describes the skeleton by link lengths and every part by a
tapered cylinder `[l, r1, r2]`, posed by 30 joint angles within limits; its fitting needs the
Jacobian of the joints with respect to the angles and a self-penetration cost proportional to
`R1 + R2 - D` for pairs of parts whose axes come closer than their radii. Below, the skeleton
sized from the walk subject in its rest pose and in a pose with the left arm raised forward, the
right elbow bent across the chest and the right knee bent; the outlines are the tapered radii.
The self-penetration cost is printed for the default skeleton (free of penetration at rest)
and for the walk-sized one: `from_joints` takes the lengths and the shoulder and hip offsets
from the mocap but scales the default radii, so where the subject's shoulder joints sit closer
to the midline than the default's, the hanging arms overlap the thorax cylinder already at
rest. The forward-mode Jacobian is checked against central finite differences."""
)

code(
    """skeleton = tapered.TaperedSkeleton.from_joints(walk_joints)
root = np.array([1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0], np.float32)  # wxyz_xyz: pelvis at 1 m
pose = np.zeros(len(tapered.ANGLE_NAMES), np.float32)
for name, degrees in [
    ("l_shoulder_flexion", 100),
    ("r_shoulder_flexion", 60),
    ("r_shoulder_internal_rotation", 60),
    ("r_elbow_flexion", 120),
    ("r_hip_flexion", 40),
    ("r_knee_flexion", 80),
]:
    pose[tapered.ANGLE_NAMES.index(name)] = np.radians(degrees)
step = 1e-3
shifts = step * np.eye(len(pose), dtype=np.float32)
# One batch: the rest pose, the pose, and the pose +- step in every angle (finite differences).
angles = np.concatenate([np.zeros_like(pose)[None], pose[None], pose + shifts, pose - shifts])
posed = tapered.forward_kinematics(skeleton, root, angles)
fig, axes = plt.subplots(1, 4, figsize=(10, 4.6))
for i, title in enumerate(["rest", "posed"]):
    for j, (h, plane) in enumerate([(0, "front"), (2, "side")]):
        ax = axes[2 * i + j]
        start, end = np.asarray(posed.start[i]), np.asarray(posed.end[i])
        radii = np.asarray(posed.radii[i])
        for a, b, (r1, r2) in zip(start[:, [h, 1]], end[:, [h, 1]], radii, strict=True):
            d = (b - a) / max(np.linalg.norm(b - a), 1e-9)
            n = np.array([-d[1], d[0]])
            outline = np.stack([a + r1 * n, b + r2 * n, b - r2 * n, a - r1 * n, a + r1 * n])
            ax.fill(*outline.T, alpha=0.35, color="tab:green")
            ax.plot(*np.stack([a, b]).T, "k-", lw=0.8)
        ax.set(aspect="equal", xticks=[], title=f"{title}, {plane}")
for label, skel in [("default skeleton", tapered.TaperedSkeleton()), ("walk-sized", skeleton)]:
    cost = np.asarray(tapered.self_penetration(skel, root, angles[:2]))
    print(f"self-penetration cost, {label}: rest {cost[0]:.3f} m, posed {cost[1]:.3f} m")
jac = np.asarray(tapered.jacobian(skeleton, root, pose))
up, down = np.split(np.asarray(posed.joints[2:]), 2)
finite = np.moveaxis((up - down) / (2 * step), 0, -1)  # (21, 3, 30)
print(
    f"Jacobian {jac.shape}: max |forward-mode - finite differences| = "
    f"{np.abs(jac - finite).max():.1e} m/rad (entries up to {np.abs(jac).max():.2f})"
)
fig.tight_layout()"""
)


NOTEBOOK = Path(__file__).with_name("body_and_world.ipynb")


if __name__ == "__main__":
    NB.build(NOTEBOOK)
