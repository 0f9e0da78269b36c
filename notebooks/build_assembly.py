"""Write and execute ``notebooks/assembly.ipynb`` (run from the repository root).

The walkthrough of paper 003's assembly parser: the pre-processing pipeline of Fig. 7, registered
templates on frames, a decoded keyframe sequence next to its ground truth with the sec. 6.1
metrics, and pruning curves in the style of Fig. 8. The notebook's source lives here so that
reviews see plain Python; ``python notebooks/build_assembly.py`` rebuilds the executed notebook
with its figures in the full configuration. With ``JAXPOSE_QUICK=1`` in the environment (as
``tests/test_notebooks.py`` sets it) the same cells run on fewer and shorter test-world videos
with 8 registration rotations instead of 25.
"""

from pathlib import Path

from _builder import Cells

NB = Cells()
md, code = NB.md, NB.code


md(
    """# Parsing block assembly from RGB-D video (paper 003)

Paper 003 recognises the sequence of *assembly states* of DUPLO-like blocks from overhead
RGB-D video: each state is a graph whose vertices are blocks and whose directed edges carry the
relative pose of two joined blocks (sec. 3.1). Every image is explained by rendering a template
of each sub-part of a hypothesised state and registering it to the image (eqs. 2, 7); the best
sequence of states is decoded with Viterbi max-sum and beam pruning (eqs. 5, 6). This
walkthrough runs `jaxpose.methods.assembly` on videos of the synthetic test world
(`jaxpose.synth.blocks`, sec. 5.1) and shows

1. the image pre-processing pipeline of Fig. 7 (sec. 5.2) on a child's-play frame with a hand,
2. registered templates on frames of a parsed video, with the decoded states' edges,
3. a decoded keyframe sequence next to the ground truth and its sec. 6.1 metrics for the RGB,
   depth and combined modalities (Table 1),
4. pruning curves in the style of Fig. 8 (sec. 6.1.3).

Every number below is computed by the library's public functions. Setting `JAXPOSE_QUICK=1`
runs the same cells on fewer, shorter videos with 8 instead of 25 registration rotations (the
tests do)."""
)

code(
    """%matplotlib inline
import dataclasses
import os
import tempfile
import time
from pathlib import Path

import jax
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import ListedColormap
from skimage.segmentation import find_boundaries

from jaxpose.assembly.rig import CAMERA_HEIGHT_MM
from jaxpose.assembly.state import edges_with_poses
from jaxpose.eval.assembly_metrics import macro_average, video_metrics
from jaxpose.methods import assembly as parser
from jaxpose.synth import block_scene as scene
from jaxpose.synth import block_scripts as scripts
from jaxpose.synth import blocks
from jaxpose.io.block_video import read_block_video
from jaxpose.vision.pixel_classifier import BLOCKS, HANDS, classify_pixels
from jaxpose.vision.plane import (
    fit_table_plane,
    foreground_mask,
    height_above_plane,
    mask_left_region,
)
from jaxpose.vision.segments import segment_frame

QUICK = os.environ.get("JAXPOSE_QUICK") == "1"
ROTATIONS = 8 if QUICK else 25  # registration starts per proposal centroid (25 in sec. 5.3.2)
# Every state of the space is registered to every parsed frame: the walkthrough keeps to the
# tower model so that the full configuration runs in minutes on two cores.
TARGETS = ["tower"]
# (target model, kind, seed): rendered training videos (the pixel classifier's proxy set and
# their sequences), annotated state sequences without frames, held-out test videos
TRAIN = [("tower", "controlled", 1)]
SEQUENCES = [(t, "controlled", 100 + s) for t in TARGETS for s in range(2 if QUICK else 4)]
SEQUENCES += [(t, "child", 200 + s) for t in TARGETS for s in range(1 if QUICK else 4)]
TEST_CONTROLLED = [("tower", "controlled", 3)] + ([] if QUICK else [("tower", "controlled", 4)])
TEST_CHILD = [("tower", "child", 7)]
# Short holds keep the videos small (as `jaxpose assembly --demo` does); the child videos keep
# the CHILD preset's mistakes, hands, blur and depth holes.
CONFIGS = {
    "controlled": scripts.VideoConfig(hold_frames=(4, 4), reach_frames=1),
    "child": dataclasses.replace(scripts.CHILD, hold_frames=(4, 5), reach_frames=1),
}
plt.rcParams.update({"figure.dpi": 60, "savefig.dpi": 60, "font.size": 9})
print("configuration:", "quick" if QUICK else "full", f"({ROTATIONS} rotations)")"""
)

md(
    """## 0. Test-world videos and the trained model

`blocks.build_video(target, kind, seed)` renders someone building one of the six target models
(`TARGET_MODELS`, cf. Fig. 5) under the overhead camera of the paper's rig (320x240, sec. 5.1.1)
with its ground truth: the state sequence, the state of every frame and one keyframe per state
(the least-occluded frame, sec. 5.1.2). *Controlled* videos follow the build order with hands
only around the actions (sec. 5.1.1); *child* videos add wrong placements, removals, swapped
colours, hands passing over the blocks, blur and depth holes (sec. 5.1.2). The videos are written
in the on-disk format `jaxpose assembly` reads, into a temporary folder.

`AssemblyModel.train` builds the state space (every state of the training sequences plus the
empty state, sec. 4.2.1), the transition model (empirical counts with the empty-state add-one
smoothing of sec. 5.3.2) and the blocks/hands pixel classifier of sec. 5.2.2 (minibatch k-means,
M = 32 components, on the proxy set: the hand-free keyframes and the frames with hands). As the
paper trains its transitions on more annotated sequences than it has keyframes for (sec. 6.1.2),
further ground-truth state sequences come from `scripts.state_sequence` (the script of a video
without rendering it); the child's-play ones bring wrong placements and removals into the
space. Every state of the space is registered to every parsed frame, so the space's size sets
the cost of scoring: this walkthrough keeps to the tower model."""
)

code(
    """scratch = tempfile.TemporaryDirectory(prefix="jaxpose-assembly-notebook-")
root = Path(scratch.name)
start = time.perf_counter()
folders, videos = {}, {}
for target, kind, seed in TRAIN + TEST_CONTROLLED + TEST_CHILD:
    name = f"{target}_{kind}_{seed}"
    videos[name] = blocks.build_video(target, kind, seed, config=CONFIGS[kind])
    folders[name] = read_block_video(blocks.save_video(videos[name], root / name))
print(f"rendered {len(videos)} videos in {time.perf_counter() - start:.0f} s")
print(f"{'video':<24} {'role':<6} {'frames':>6} {'states':>6}  max hand occlusion")
for target, kind, seed in TRAIN + TEST_CONTROLLED + TEST_CHILD:
    name = f"{target}_{kind}_{seed}"
    role = "train" if (target, kind, seed) in TRAIN else "test"
    video = videos[name]
    print(
        f"{name:<24} {role:<6} {len(video.frame_states):>6} {len(video.states):>6}"
        f"  {video.occlusion.max():.0%}"
    )

start = time.perf_counter()
settings = parser.ParserSettings(num_rotations=ROTATIONS)
sequences = [scripts.state_sequence(t, k, s, config=CONFIGS[k]) for t, k, s in SEQUENCES]
model = parser.AssemblyModel.train(
    [folders["_".join(map(str, spec))] for spec in TRAIN],
    jax.random.key(0),
    settings=settings,
    sequences=sequences,
)
print(
    f"trained in {time.perf_counter() - start:.0f} s on {len(TRAIN)} videos and "
    f"{len(sequences)} further state sequences: {len(model.space)} states (empty state at "
    f"index 0), {model.classifier.means.shape[0]} colour components"
)"""
)

md(
    """## 1. The pre-processing pipeline (Fig. 7, sec. 5.2)

A child's-play frame with a hand in view, taken from a held-out child video: of the frames with
a hand of at least 1000 pixels, the one that shows the most block pixels. The stages are those
of `parser.preprocess_frame`, called here one by one through `jaxpose.vision`:

* **table plane** (sec. 5.2.1): RANSAC with MSAC scoring and total-least-squares refits on the
  back-projected depth (`fit_table_plane`), then every pixel's height above that plane;
* **foreground**: pixels more than `min_height_mm` above the plane (the background subtraction
  of 5.2.1 and the depth threshold of 5.2.2), with the left-most tenth of the image masked
  (5.2.1: that region "frequently contains distracting objects");
* **pixel classes** (sec. 5.2.2, eq. 8): each foreground pixel goes to its nearest colour
  component and the component to its most probable class, blocks or hands; low-saturation
  pixels go to the background;
* **segments**: SLIC superpixels (scikit-image) inside the foreground, each taking the majority
  class of its pixels; contiguous blocks-class superpixels are grouped, too large and too small
  groups go to the background, and the rest are the object proposals whose centroids initialise
  the registration (sec. 5.3.2). Hand pixels are the registration's missing data."""
)

code(
    """child_name = "_".join(map(str, TEST_CHILD[0]))
child, child_folder = videos[child_name], folders[child_name]
# the frame showing the most block pixels among those with a hand of 1000 pixels or more in view
hand_pixels = (child.labels == scene.HAND).sum(axis=(1, 2))
block_pixels = (child.labels >= 0).sum(axis=(1, 2))
frame = int(np.argmax(np.where(hand_pixels >= 1000, block_pixels, -1)))
rgb, depth, K = child_folder.rgb(frame), child_folder.depth_mm(frame), child_folder.intrinsics.K
truth_labels = child_folder.labels(frame)

fit = fit_table_plane(depth, K, inlier_mm=settings.inlier_mm, rng=settings.plane_seed)
height = height_above_plane(depth, K, fit.plane)
foreground = mask_left_region(
    foreground_mask(depth, K, fit.plane, settings.min_height_mm), settings.left_fraction
)
pixel_labels = classify_pixels(
    model.classifier, rgb, foreground, min_saturation=settings.min_saturation
)
seg = segment_frame(rgb, foreground, pixel_labels)
pre = parser.preprocess_frame(rgb, depth, K, model.classifier, settings)
same = np.array_equal(pre.segmentation.segments, seg.segments)

CLASS_COLOURS = ListedColormap(["0.15", "tab:cyan", "tab:orange"])  # background, blocks, hands
left = round(settings.left_fraction * rgb.shape[1])
fig, axes = plt.subplots(2, 4, figsize=(14, 6))
axes[0, 0].imshow(rgb)
axes[0, 0].set_title(f"{child_name}, frame {frame}")
im = axes[0, 1].imshow(depth, cmap="viridis")
fig.colorbar(im, ax=axes[0, 1], shrink=0.8, label="mm")
axes[0, 1].set_title("depth (holes white)")
im = axes[0, 2].imshow(np.clip(height, -10, 120), cmap="magma")
fig.colorbar(im, ax=axes[0, 2], shrink=0.8, label="mm")
axes[0, 2].set_title("height above the fitted plane")
axes[0, 3].imshow(foreground, cmap="gray")
axes[0, 3].axvline(left - 0.5, color="tab:red", lw=1)
axes[0, 3].set_title("foreground, left region masked")
axes[1, 0].imshow(pixel_labels, cmap=CLASS_COLOURS, vmin=0, vmax=2, interpolation="nearest")
axes[1, 0].set_title("pixel classes (blocks cyan, hands orange)")
axes[1, 1].imshow(np.where(find_boundaries(seg.superpixels)[..., None], [255, 255, 0], rgb))
axes[1, 1].set_title(f"{seg.superpixels.max()} SLIC superpixels")
axes[1, 2].imshow(seg.labels, cmap=CLASS_COLOURS, vmin=0, vmax=2, interpolation="nearest")
axes[1, 2].set_title("classes after voting and size filter")
axes[1, 3].imshow(np.where(seg.segments[..., None] > 0, rgb, rgb // 4))
axes[1, 3].plot(*seg.proposals.centroids.T, "w+", ms=12, mew=2)
axes[1, 3].set_title(f"{len(seg.proposals.centroids)} object proposals, centroids")
for ax in axes.flat:
    ax.axis("off")
fig.tight_layout()

on_table = truth_labels == scene.TABLE
print(
    f"plane: normal {np.round(fit.plane.normal, 4)}, camera {float(fit.plane.offset):.1f} mm "
    f"above it (rig: {CAMERA_HEIGHT_MM:.0f} mm), inlier RMS {fit.rms_mm:.2f} mm, "
    f"{fit.inliers.mean():.0%} of the pixels inliers"
)
print(
    f"foreground: {foreground.sum()} px; table pixels in it: {(foreground & on_table).sum()}"
)
for label, name, truth in [
    (BLOCKS, "blocks", truth_labels >= 0),
    (HANDS, "hands", truth_labels == scene.HAND),
]:
    inside = truth & foreground
    print(
        f"true {name} pixels in the foreground: {inside.sum():5d}; "
        f"classified {name}: {(pixel_labels[inside] == label).mean():.1%} per pixel, "
        f"{(seg.labels[inside] == label).mean():.1%} after voting"
    )
print("parser.preprocess_frame gives the same proposals:", same)"""
)

md(
    """## 2. Registered templates on frames (sec. 4.2.2, eq. 7)

`score_video` pre-processes every parsed frame and registers every state of the space to it:
each sub-part's template (rendered in a canonical pose) is moved by a planar rigid motion
`(theta, tx, ty)` in pixel coordinates, started at every proposal centroid with the rotations
uniformly spaced on the circle, and solved as least squares (eq. 7); several sub-parts get
distinct segments by the Hungarian algorithm (sec. 5.3.2). The state's score is the eq. 2
log-likelihood `log P(I_t, p*_t | s)` at the registered poses, so every frame gives one row of a
`(T, S)` matrix; `decode` then runs Viterbi from the empty state (eq. 5, G = 0 here).

Here the keyframes of a held-out controlled video are parsed (the paper's protocol scores one
keyframe per state, secs. 5.1.1 and 6.1); `overlay` blends the registered templates of the
decoded state over each frame. Below each panel: the decoded state's edges (block `b` on block
`a`, `b`'s offset in studs of 16 mm in `a`'s frame and its quarter turns, sec. 3.1). The panels
are zoomed on the registered templates (90 px of the 320 x 240 frame)."""
)

code(
    '''def edge_text(state):
    """One line per edge of ``state``: block b on block a at (dx, dy) studs, quarter turns."""
    edges = edges_with_poses(state)
    if not edges:
        return "empty"
    return "\\n".join(
        f"{e['b_name']} on {e['a_name']} "
        f"({e['dx_studs']:+d},{e['dy_studs']:+d}) q{e['quarter_turns']}"
        for e in edges
    )


test_name = "_".join(map(str, TEST_CONTROLLED[0]))
test_folder = folders[test_name]
true_states = test_folder.ground_truth_states()  # one state per keyframe, in order
start = time.perf_counter()
# Pre-process each keyframe once, register RGB and depth; combined is their sum (sec. 5.3.2).
scores = parser.score_modalities(model, test_folder, parser.MODALITIES, frames="keyframes")
decoded = {m: parser.decode(model, scores[m]) for m in parser.MODALITIES}
rgb_result = decoded["rgb"]
print(
    f"{test_name}: {len(rgb_result.frames)} keyframes x {len(model.space)} states scored in "
    f"{time.perf_counter() - start:.0f} s"
)
print("stage seconds (rgb):", {k: round(v, 2) for k, v in rgb_result.timings.items()})

CROP = 45  # half width (px) of the zoomed overlays
shown = np.linspace(1, len(rgb_result.frames) - 1, min(4, len(rgb_result.frames) - 1)).astype(int)
fig, axes = plt.subplots(1, len(shown), figsize=(3.2 * len(shown), 3.6))
for ax, t in zip(np.atleast_1d(axes), shown, strict=True):
    f, poses = int(rgb_result.frames[t]), rgb_result.poses[t]
    ax.imshow(parser.overlay(test_folder.rgb(f), rgb_result.states[t], poses))
    cx, cy = np.nanmean(poses[:, 1:], axis=0)  # zoom on the registered sub-parts
    ax.set(xlim=(cx - CROP, cx + CROP), ylim=(cy + CROP, cy - CROP))
    ok = rgb_result.states[t] == true_states[t]
    ax.set_title(f"keyframe {t} (frame {f}): {'right' if ok else 'WRONG'}",
                 color="k" if ok else "tab:red")  # fmt: skip
    ax.set_xlabel(edge_text(rgb_result.states[t]), fontsize=7, loc="left")
    ax.set_xticks([])
    ax.set_yticks([])
fig.tight_layout()
for t in shown:
    poses = np.round(rgb_result.poses[t], 2).tolist()
    print(f"keyframe {t}: registered (theta rad, tx px, ty px) per sub-part {poses}")'''
)

md(
    """## 3. The decoded sequence next to the ground truth (sec. 6.1, Table 1)

Per keyframe: the true state (its edges) and whether the RGB, depth and combined decodes equal
it exactly (`AssemblyState` equality: the same blocks, edges and edge labels, i.e. the state
level of sec. 6.1). The combined modality adds the RGB and depth log-probabilities (sec. 5.3.2).
Depth cannot tell same-shaped bricks of different colours apart (half the library, sec. 6.1.1),
so its decodes may join the right shapes with the wrong colours; in this tower space the states
differ in height, which depth sees."""
)

code(
    """print(f"{'key':>3} {'frame':>5}  {'rgb':<5} {'depth':<5} {'comb.':<5} true state")
for t, truth in enumerate(true_states):
    marks = ["ok" if decoded[m].states[t] == truth else "WRONG" for m in parser.MODALITIES]
    lines = edge_text(truth).split("\\n")
    print(f"{t:>3} {int(rgb_result.frames[t]):>5}  " + " ".join(f"{m:<5}" for m in marks)
          + f" {lines[0]}")  # fmt: skip
    for line in lines[1:]:
        print(" " * 29 + line)
for m in parser.MODALITIES:
    for t, state in enumerate(decoded[m].states):
        if state != true_states[t]:
            print(f"{m} keyframe {t} decoded as: {edge_text(state).replace(chr(10), '; ')}")

metrics = {m: video_metrics(decoded[m].states, true_states) for m in parser.MODALITIES}
print(f"\\n{'modality':<9}" + "".join(f" {lvl + ' ' + q:>11}" for lvl in ("state", "edge", "block")
                                     for q in ("acc", "prec"))
      + f" {'state rec':>11}")  # fmt: skip
for m in parser.MODALITIES:
    row = [metrics[m][f"{lvl}_{q}"] for lvl in ("state", "edge", "block") for q in ("acc", "prec")]
    print(f"{m:<9}" + "".join(f" {100 * v:11.1f}" for v in row)
          + f" {100 * metrics[m]['state_rec']:11.1f}")  # fmt: skip"""
)

md(
    """The same sequence as a strip: state index in the model's space (0 = empty) per keyframe,
the ground truth as grey bars and each modality's decode as a marker; a filled marker is right,
a hollow one wrong."""
)

code(
    """index = model.space.encode(true_states)
keys = np.arange(len(true_states))
fig, ax = plt.subplots(figsize=(8, 2.8))
ax.bar(keys, index, color="0.85", width=0.8, label="ground truth")
for i, (m, marker) in enumerate(zip(parser.MODALITIES, "osD", strict=True)):
    right = np.array([decoded[m].states[t] == true_states[t] for t in keys])
    path, x = decoded[m].path, keys + 0.2 * (i - 1)
    ax.plot(x[right], path[right], marker, color=f"C{i}", label=m)
    ax.plot(x[~right], path[~right], marker, color=f"C{i}", mfc="none")
ax.set(xlabel="keyframe", ylabel="state index", xticks=keys,
       title=f"{test_name}: decoded vs true states")  # fmt: skip
ax.legend(fontsize=8, ncol=4, loc="upper left")
fig.tight_layout()"""
)

md(
    """## 4. Pruning (Fig. 8, sec. 6.1.3)

Beam pruning (eq. 6) drops at time t every state whose prefix score is below G times the best
one, `delta_t(s) < log G + max_r delta_t(r)`; the next hypothesis set is everything reachable
from the survivors. Scoring is the costly part and decoding is cheap, so each test video is
scored once (RGB) and the same scores are decoded for every G.

**Which G are informative.** The log-likelihoods are sums over every pixel of a 320x240 image,
in nats. With sigma^2 = 1 on colours in [0, 1] (sec. 5.3.1), a brick that is left unexplained
or explained in the wrong colour costs up to about 1.5 nats per pixel of its ~200-pixel top: the
best state of a keyframe leads the runner-up by tens to about a hundred nats (printed below),
by a few nats only where a hand hides the difference. For G = 10^-k the threshold `log G` is
-2.3 k nats, so every G from about 10^-15 up keeps only the near-ties, and G of 10^-20 to
10^-37 (-46 to -85 nats) is where runner-up states survive. The decoder runs in float32 (the
library default), where the smallest normal G is about 1.2e-38 (log G = -87 nats); a smaller G
is subnormal or 0 in float32, its log is -inf on the CPU, and it prunes nothing (as G = 0).
So the sweep runs from 10^-37 to 0.5."""
)

code(
    """start = time.perf_counter()
prune_scores = {"controlled": [], "child": []}
for group, specs in (("controlled", TEST_CONTROLLED), ("child", TEST_CHILD)):
    for spec in specs:
        name = "_".join(map(str, spec))
        sc = scores["rgb"] if name == test_name else parser.score_video(
            model, folders[name], modality="rgb", frames="keyframes")  # fmt: skip
        prune_scores[group].append((folders[name].ground_truth_states(), sc))
print(f"scored the pruning videos in {time.perf_counter() - start:.0f} s")
for group, runs in prune_scores.items():
    for truth, sc in runs:
        path = parser.decode(model, sc).states
        unseen = [t for t, state in enumerate(truth) if state not in model.space]
        wrong = [t for t, state in enumerate(truth) if path[t] != state]
        print(f"{group}: keyframes decoded wrong at G = 0: {wrong or 'none'}; "
              f"true state outside the space: {unseen or 'none'}")  # fmt: skip

gaps = []  # per keyframe with two or more hypotheses (the first keyframe has only the empty one)
for group in prune_scores:
    for _, sc in prune_scores[group]:
        top = np.sort(sc.log_lik, axis=1)
        gaps.append((top[:, -1] - top[:, -2])[np.isfinite(top[:, -2])])
gaps = np.concatenate(gaps)
print(f"gap best - second best state per keyframe (nats): min {gaps.min():.0f}, "
      f"median {np.median(gaps):.0f}, max {gaps.max():.0f}")  # fmt: skip

G_VALUES = [0.0, 1e-37, 1e-30, 1e-25, 1e-20, 1e-15, 1e-10, 1e-5, 1e-2, 0.5]
start = time.perf_counter()
curves = {}
for group, runs in prune_scores.items():
    rows = []
    for g in G_VALUES:
        per_video, visited = [], []
        for truth, sc in runs:
            result = parser.decode(model, sc, prune=g)
            per_video.append(video_metrics(result.states, truth))
            visited.append(result.visited_fraction)
        mean = macro_average(per_video)
        rows.append((g, mean["state_acc"], mean["edge_acc"], float(np.mean(visited))))
    curves[group] = np.array(rows)
print(f"{len(G_VALUES)} x {sum(map(len, prune_scores.values()))} decodes in "
      f"{time.perf_counter() - start:.1f} s")  # fmt: skip
print(f"{'G':>8} " + "".join(f"{g + ' ' + q:>22}" for g in curves
                             for q in ("state acc", "visited")))  # fmt: skip
for i, g in enumerate(G_VALUES):
    print(f"{g:8.0e} " + "".join(f"{100 * curves[k][i, 1]:21.1f}% {100 * curves[k][i, 3]:21.1f}%"
                                 for k in curves))  # fmt: skip"""
)

md(
    """Accuracy and visited share of the state space against G (G = 0, exact Viterbi, on the
left of the axis break), as Fig. 8: macro-averaged state and edge accuracy on top, the mean share
of states in the hypothesis sets below."""
)

code(
    """x = np.array([-44.0] + [np.log10(g) for g in G_VALUES[1:]])
fig, axes = plt.subplots(2, 1, figsize=(7, 5.4), sharex=True)
for group, colour in (("controlled", "C0"), ("child", "C3")):
    rows = curves[group]
    axes[0].plot(x, 100 * rows[:, 1], "o-", color=colour, label=f"{group}: state acc")
    axes[0].plot(x, 100 * rows[:, 2], "s--", color=colour, mfc="none", label=f"{group}: edge acc")
    axes[1].plot(x, 100 * rows[:, 3], "o-", color=colour, label=group)
axes[0].set(ylabel="accuracy (%)", ylim=(0, 105), title="Viterbi pruning (rgb keyframes)")
axes[1].set(ylabel="states visited (%)", xlabel="log10 G", ylim=(0, None))
axes[1].set_xticks(x, ["G=0"] + [f"{v:.0f}" if v < -1.5 else f"{10**v:g}" for v in x[1:]])
for ax in axes:
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
fig.tight_layout()
print(f"state space: {len(model.space)} states")"""
)

md("""The temporary video folder is removed at the end.""")

code("""scratch.cleanup()""")


NOTEBOOK = Path(__file__).with_name("assembly.ipynb")


if __name__ == "__main__":
    NB.build(NOTEBOOK)
