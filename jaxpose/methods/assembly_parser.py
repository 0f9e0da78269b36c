"""Paper 003's assembly parser: an RGB-D video folder to its decoded sequence of assembly states.

The pieces live in the lower layers; this module trains them together and runs them in order.

**Model** (:class:`AssemblyModel`, trained by :meth:`AssemblyModel.train` from annotated
video folders, ``jaxpose.synth.block_video_io``): the state space (every state of the training
sequences plus the empty state at index 0, sec. 4.2.1), the transition model (empirical counts
with the empty-state smoothing of sec. 5.3.2), the blocks/hands pixel classifier of sec. 5.2.2
(minibatch k-means with M = 32 components on the proxy set: the foreground pixels of the
hand-free keyframes and of frames with hands, the action frames) and the pre-processing
settings (:class:`ParserSettings`).

**Per parsed frame** (:func:`score_video`): sec. 5.2 pre-processing (:func:`preprocess_frame`:
RANSAC table plane, foreground above it, left-most columns masked, pixel classes, SLIC voting
and object proposals), then every state of the space is registered to the frame (eq. 7, all
sub-parts of all hypotheses from all proposal centroids with 25 rotations by compiled programs,
Hungarian assignment of sub-parts to segments, hands regions or the bare table) and scored by
eq. 2: one row of the ``(T, S)`` log-likelihood matrix log P(I_t, p*_t | s). **Decoding**
(:func:`decode`): Viterbi max-sum (eq. 5) with beam pruning coefficient G (eq. 6) from the empty
state.

**Granularity.** The paper annotates one keyframe per state and evaluates there (secs. 5.1.1,
6.1); ``frames="keyframes"`` decodes the keyframe sequence, ``frames=None`` every frame. The
transition model must match the granularity: consecutive keyframes always show different states,
consecutive frames mostly the same one. The model therefore holds two transition models estimated
from the same training videos, one from the state sequences (``keyframe_transitions``) and one
from the per-frame state sequences (``frame_transitions``).

Images: RGB uint8 (``[0, 1]`` floats inside), depth in mm (NaN = missing), pixel ``(x, y)`` =
(column, row). Registered poses are ``(theta [rad], tx [px], ty [px])`` of eq. 7
(:func:`jaxpose.render.render_template`).

Public API: ``MODALITIES``, ``ParserSettings``, ``DEFAULT_SETTINGS``, ``QUICK_SETTINGS``,
``AssemblyModel``, ``Preprocessed``, ``preprocess_frame``, ``VideoScores``, ``score_modalities``,
``score_video``, ``ParseResult``,
``decode``, ``parse_video``, ``overlay``, ``parse_video_folder``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import cv2
import numpy as np
from jaxtyping import Array, ArrayLike, Bool, Float, Int

from jaxpose._checks import (
    check_array,
    check_choice,
    check_int,
    check_key,
    check_nonnegative,
    check_probability,
)
from jaxpose._io import check_new_folder, staged_folder
from jaxpose.assembly.registration import NUM_ROTATIONS, score_hypotheses
from jaxpose.assembly.state import AssemblyState, edges_with_poses, layout
from jaxpose.assembly.state_space import StateSpace, TransitionModel, transition_model
from jaxpose.core.hmm import SMOOTHINGS, max_sum
from jaxpose.render.templates import BlockBoxes, boxes_from_layout, render_template
from jaxpose.synth.block_video_io import BlockVideoFolder, read_block_video
from jaxpose.vision.pixel_classifier import (
    BLOCKS,
    DEFAULT_MIN_SATURATION,
    HANDS,
    PixelClassifier,
    classify_pixels,
    proxy_pixels,
)
from jaxpose.vision.plane import (
    DEFAULT_INLIER_MM,
    DEFAULT_MIN_HEIGHT_MM,
    fit_table_plane,
    height_above_plane,
    mask_left_region,
)
from jaxpose.vision.segments import Segmentation, segment_frame

__all__ = [
    "MODALITIES",
    "ParserSettings",
    "DEFAULT_SETTINGS",
    "QUICK_SETTINGS",
    "AssemblyModel",
    "Preprocessed",
    "preprocess_frame",
    "VideoScores",
    "score_modalities",
    "score_video",
    "ParseResult",
    "decode",
    "parse_video",
    "overlay",
    "parse_video_folder",
]

MODALITIES = ("rgb", "depth", "combined")
_STAGES = ("plane", "classify", "segment", "register", "decode")


class ParserSettings(NamedTuple):
    """Pre-processing and registration settings (secs. 5.2, 5.3.2).

    Attributes:
        left_fraction: share of the image width masked on the left (sec. 5.2.1); those columns
            are also missing data for the registration.
        min_height_mm: foreground height above the table plane, mm (sec. 5.2.1 and the depth
            threshold of 5.2.2).
        inlier_mm: RANSAC inlier band of the plane fit, mm.
        min_saturation: HSV saturation below which a pixel is background (sec. 5.2.2).
        num_rotations: rotation starts per proposal centroid (25 in sec. 5.3.2).
        coarse_to_fine: register on a coarse image level first and refine the best starts
            (``jaxpose.assembly.registration``; a deviation from sec. 5.3.2 for speed).
        parallax: move each height layer of a multi-level sub-part by its own parallax about
            the video's principal point (``jaxpose.assembly.parallax``, an extension of eq.
            7); off by default: it fixes the depth registration of tall towers far from the
            optical axis, but grows the template grids of multi-level sub-parts and costs
            several times the registration time.
        plane_seed: seed of the RANSAC samples (the fit is deterministic per frame).
    """

    left_fraction: float = 0.1
    min_height_mm: float = DEFAULT_MIN_HEIGHT_MM
    inlier_mm: float = DEFAULT_INLIER_MM
    min_saturation: float = DEFAULT_MIN_SATURATION
    num_rotations: int = NUM_ROTATIONS
    coarse_to_fine: bool = True
    parallax: bool = False
    plane_seed: int = 0


DEFAULT_SETTINGS = ParserSettings()
"""The paper's settings (25 rotations, left tenth masked, the vision layer's thresholds)."""

QUICK_SETTINGS = DEFAULT_SETTINGS._replace(num_rotations=8)
"""The paper's settings with 8 rotation starts: ``jaxpose assembly --demo`` and the tests, which
thereby share their compiled registration programs."""


def _check_settings(settings: Any) -> ParserSettings:
    if not isinstance(settings, ParserSettings):
        raise ValueError(f"settings: expected a ParserSettings, got {type(settings).__name__}")
    check_probability("settings.left_fraction", settings.left_fraction)
    check_nonnegative("settings.min_height_mm", settings.min_height_mm)
    check_nonnegative("settings.inlier_mm", settings.inlier_mm)
    check_probability("settings.min_saturation", settings.min_saturation)
    check_int("settings.num_rotations", settings.num_rotations, minimum=1)
    if not isinstance(settings.coarse_to_fine, bool):
        raise ValueError(f"settings.coarse_to_fine: expected a bool, got "
                         f"{settings.coarse_to_fine!r}")
    if not isinstance(settings.parallax, bool):
        raise ValueError(f"settings.parallax: expected a bool, got {settings.parallax!r}")
    check_int("settings.plane_seed", settings.plane_seed, minimum=0)
    return settings


def _open(video: Any, name: str = "video") -> BlockVideoFolder:
    """A :class:`BlockVideoFolder` from itself or a folder path (validated on opening)."""
    if isinstance(video, BlockVideoFolder):
        return video
    if isinstance(video, str | os.PathLike):
        return read_block_video(video)
    raise ValueError(f"{name}: expected a video folder path or BlockVideoFolder, got {video!r}")


# ----------------------------------------------------------------------------- pre-processing


class Preprocessed(NamedTuple):
    """One frame after sec. 5.2, ready for registration.

    Attributes:
        rgb: ``(H, W, 3)`` float32 colour in [0, 1] on the object proposals, 0 elsewhere.
        height: ``(H, W)`` float32 height above the table plane (mm) on the proposals, 0
            elsewhere (the depth image of the registration).
        missing: ``(H, W)`` bool missing data: hand pixels and the masked left region.
        centroids: ``(K, 2)`` float32 proposal centroids ``(x, y)`` px (``K`` may be 0).
        occluders: ``(J, 2)`` float32 centroids ``(x, y)`` px of the hands regions where a
            sub-part may lie hidden (``J`` may be 0).
        segmentation: the :class:`~jaxpose.vision.segments.Segmentation` (for figures).
        timings: seconds spent in ``"plane"``, ``"classify"`` and ``"segment"``.
    """

    rgb: Float[np.ndarray, "H W 3"]
    height: Float[np.ndarray, "H W"]
    missing: Bool[np.ndarray, "H W"]
    centroids: Float[np.ndarray, "K 2"]
    occluders: Float[np.ndarray, "J 2"]
    segmentation: Segmentation
    timings: dict[str, float]


def _foreground(depth_mm, K, settings: ParserSettings) -> tuple[np.ndarray, np.ndarray]:
    """``(foreground, height)``: plane removal and left mask (sec. 5.2.1), height in mm."""
    fit = fit_table_plane(depth_mm, K, inlier_mm=settings.inlier_mm, rng=settings.plane_seed)
    height = height_above_plane(depth_mm, K, fit.plane)
    with np.errstate(invalid="ignore"):
        above = height > settings.min_height_mm
    return mask_left_region(above, settings.left_fraction), height


def preprocess_frame(
    rgb: ArrayLike,
    depth_mm: ArrayLike,
    K: ArrayLike,
    classifier: PixelClassifier,
    settings: ParserSettings = DEFAULT_SETTINGS,
) -> Preprocessed:
    """Sec. 5.2 on one frame: background removal, pixel and segment classes, proposals.

    Args:
        rgb: ``(H, W, 3)`` uint8 colour image.
        depth_mm: ``(H, W)`` depth along the optical axis, mm; 0 or NaN where missing.
        K: ``(3, 3)`` camera intrinsics, px.
        classifier: the fitted blocks/hands :class:`PixelClassifier`.
        settings: :class:`ParserSettings`.

    Returns:
        A :class:`Preprocessed`.

    Raises:
        ValueError: naming the argument, for images of the wrong shape or dtype, or bad K.
    """
    settings = _check_settings(settings)
    dims: dict[str, int] = {}
    rgb = np.asarray(check_array("rgb", rgb, ("H", "W", 3), dims=dims, dtype="any"))
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb: expected uint8 colours, got dtype {rgb.dtype}")
    check_array("depth_mm", depth_mm, ("H", "W"), dims=dims, finite=False)
    check_array("K", K, (3, 3))
    if not isinstance(classifier, PixelClassifier):
        raise ValueError(f"classifier: expected a PixelClassifier, got {type(classifier).__name__}")

    t0 = time.perf_counter()
    foreground, height = _foreground(depth_mm, K, settings)
    t1 = time.perf_counter()
    labels = classify_pixels(classifier, rgb, foreground, min_saturation=settings.min_saturation)
    t2 = time.perf_counter()
    seg = segment_frame(rgb, foreground, labels)
    t3 = time.perf_counter()

    on = seg.segments > 0
    missing = ~mask_left_region(seg.labels != HANDS, settings.left_fraction)
    return Preprocessed(
        rgb=np.where(on[..., None], rgb / np.float32(255), 0).astype(np.float32),
        height=np.where(on, np.nan_to_num(height), 0).astype(np.float32),
        missing=missing,
        centroids=seg.proposals.centroids,
        occluders=seg.occluders.centroids,
        segmentation=seg,
        timings={"plane": t1 - t0, "classify": t2 - t1, "segment": t3 - t2},
    )


# ----------------------------------------------------------------------------- model


def _ground_truth(folder: BlockVideoFolder) -> tuple[list[AssemblyState], np.ndarray, list[int]]:
    """``(states, frame_states, action frames)`` of an annotated folder, validated."""
    where = folder.root / "ground_truth.json"
    states = folder.ground_truth_states()
    truth = folder.ground_truth()
    frame_states = truth.get("frame_states")
    if (
        not isinstance(frame_states, list)
        or len(frame_states) != folder.n_frames
        or not all(isinstance(i, int) and 0 <= i < len(states) for i in frame_states)
    ):
        raise ValueError(
            f"{where}: frame_states: expected {folder.n_frames} indices into states "
            f"(0..{len(states) - 1})"
        )
    actions = truth.get("actions", [])
    if not isinstance(actions, list) or not all(
        isinstance(a, Mapping) and isinstance(a.get("frame"), int) for a in actions
    ):
        raise ValueError(f"{where}: actions: expected a list of objects with a 'frame'")
    action_frames = sorted({a["frame"] for a in actions if 0 <= a["frame"] < folder.n_frames})
    return states, np.asarray(frame_states, np.int32), action_frames


def _hand_free_keyframes(folder: BlockVideoFolder) -> list[int]:
    """Keyframes to use as hand-free proxy frames: those the ground truth marks unoccluded
    (all keyframes when it has no ``occlusion``)."""
    truth = folder.ground_truth() or {}
    keyframes = folder.keyframes if folder.keyframes is not None else truth.get("keyframes", [])
    occlusion = truth.get("occlusion")
    if isinstance(occlusion, list) and len(occlusion) == folder.n_frames:
        return [k for k in keyframes if occlusion[k] == 0]
    return list(keyframes)


def _fit_classifier(proxies: dict, key: Array, settings: ParserSettings, max_pixels: int):
    """The blocks/hands classifier of sec. 5.2.2 from ``{label: [(rgb, foreground), ...]}``."""
    for label, what in ((BLOCKS, "hand-free keyframe"), (HANDS, "action frame")):
        if not proxies[label]:
            raise ValueError(f"videos: no {what} to train the pixel classifier on")
    pixels = {
        label: proxy_pixels(
            np.stack([p[0] for p in pairs]),
            np.stack([p[1] for p in pairs]),
            min_saturation=settings.min_saturation,
            max_pixels=max_pixels,
            rng=label,
        )
        for label, pairs in proxies.items()
    }
    return PixelClassifier.fit(pixels[BLOCKS], pixels[HANDS], key)


@dataclass(frozen=True)
class AssemblyModel:
    """Everything :func:`parse_video` needs, learnt from annotated training videos.

    Attributes:
        space: the :class:`StateSpace` (empty state at index 0).
        keyframe_transitions: :class:`TransitionModel` of the state sequences (keyframes).
        frame_transitions: :class:`TransitionModel` of the per-frame state sequences.
        classifier: the blocks/hands :class:`PixelClassifier` (sec. 5.2.2).
        settings: :class:`ParserSettings`.
    """

    space: StateSpace
    keyframe_transitions: TransitionModel
    frame_transitions: TransitionModel
    classifier: PixelClassifier
    settings: ParserSettings

    @classmethod
    def train(
        cls,
        videos: Sequence[Any],
        key: Array,
        *,
        smoothing: str = "empty_state",
        settings: ParserSettings = DEFAULT_SETTINGS,
        max_pixels: int = 100_000,
        classifier: PixelClassifier | None = None,
        sequences: Sequence[Sequence[AssemblyState]] = (),
    ) -> AssemblyModel:
        """Train on annotated video folders (``ground_truth.json`` beside the frames).

        States and both transition models come from the ground-truth state sequences
        (secs. 4.2.1, 5.3.1-5.3.2); the pixel classifier from the foreground pixels of the
        hand-free keyframes (blocks) and of the action frames, where a hand places a block
        (hands), as the proxy set of sec. 5.2.2.

        Args:
            videos: video folder paths or :class:`BlockVideoFolder` s, one library for all.
            key: PRNG key of the classifier's k-means.
            smoothing: transition smoothing (``jaxpose.core.hmm.SMOOTHINGS``);
                ``"empty_state"`` is the paper's (sec. 5.3.2).
            settings: :class:`ParserSettings`.
            max_pixels: cap on each class's proxy pixels.
            classifier: a fitted :class:`PixelClassifier` to use instead of fitting one (e.g.
                one classifier for all folds of a cross-validation); no proxy pixels are read.
            sequences: further annotated state sequences without frames (each from the empty
                state, over the same library), added to the state space and the keyframe
                transitions, as paper 003 trains on all 145 annotated child's-play sequences
                but has keyframes for 72 videos (sec. 6.1.2).

        Raises:
            ValueError / FileNotFoundError: naming the argument or the file: no videos, a
                folder without ground truth, different libraries, no hand-free keyframe or
                no action frame in the whole set (when fitting the classifier), a bad
                sequence.
        """
        key = check_key("key", key)
        check_choice("smoothing", smoothing, SMOOTHINGS)
        settings = _check_settings(settings)
        max_pixels = check_int("max_pixels", max_pixels, minimum=1)
        if isinstance(videos, str | bytes | os.PathLike) or not isinstance(videos, Sequence):
            raise ValueError("videos: expected a sequence of video folders")
        if not videos:
            raise ValueError("videos: expected at least one training video")
        if classifier is not None and not isinstance(classifier, PixelClassifier):
            raise ValueError(
                f"classifier: expected a PixelClassifier or None, got {type(classifier).__name__}"
            )
        if isinstance(sequences, str | bytes) or not isinstance(sequences, Sequence):
            raise ValueError("sequences: expected a sequence of state sequences")
        folders = [_open(v, f"videos[{i}]") for i, v in enumerate(videos)]
        library = folders[0].library
        state_sequences, frame_sequences, proxies = [], [], {BLOCKS: [], HANDS: []}
        for i, folder in enumerate(folders):
            if folder.library != library:
                raise ValueError(f"videos[{i}]: block library differs from that of videos[0]")
            states, frame_states, action_frames = _ground_truth(folder)
            state_sequences.append(states)
            frame_sequences.append([states[s] for s in frame_states])
            if classifier is None:
                for label, frames in (
                    (BLOCKS, _hand_free_keyframes(folder)),
                    (HANDS, action_frames),
                ):
                    for f in frames:
                        fg, _ = _foreground(folder.depth_mm(f), folder.intrinsics.K, settings)
                        proxies[label].append((folder.rgb(f), fg))
        if classifier is None:
            classifier = _fit_classifier(proxies, key, settings, max_pixels)
        for i, sequence in enumerate(sequences):
            if not isinstance(sequence, Sequence) or not all(
                isinstance(state, AssemblyState) and state.library == library for state in sequence
            ):
                raise ValueError(
                    f"sequences[{i}]: expected a sequence of AssemblyState over the videos' library"
                )
            state_sequences.append(list(sequence))
        space = StateSpace.from_sequences(state_sequences, library)
        return cls(
            space=space,
            keyframe_transitions=transition_model(space, state_sequences, smoothing=smoothing),
            frame_transitions=transition_model(space, frame_sequences, smoothing=smoothing),
            classifier=classifier,
            settings=settings,
        )

    def hypotheses(self) -> list[list[BlockBoxes]]:
        """Per state of the space, the :class:`BlockBoxes` of each sub-part (in
        :func:`~jaxpose.assembly.state.layout` order); ``[]`` for the empty state."""
        return [
            [boxes_from_layout(part, self.space.library) for part in layout(state)]
            for state in self.space.states
        ]


def _check_model(model: Any) -> AssemblyModel:
    if not isinstance(model, AssemblyModel):
        raise ValueError(f"model: expected an AssemblyModel, got {type(model).__name__}")
    return model


# ----------------------------------------------------------------------------- scoring


class VideoScores(NamedTuple):
    """Hypothesis scores of the parsed frames of a video.

    Attributes:
        frames: ``(T,)`` int32 frame numbers.
        granularity: ``"frames"`` (every frame) or ``"keyframes"``; selects the transitions.
        modality: ``"rgb"``, ``"depth"`` or ``"combined"``.
        log_lik: ``(T, S)`` float64 log P(I_t, p*_t | s) of eq. 2 for every scored state
            ``s``; ``-inf`` where ``scored`` is False.
        scored: ``(T, S)`` bool, the (frame, state) pairs that were registered: every pair, or
            with ``reachable_only`` the hypothesis sets of exact Viterbi (sec. 4.2.1).
        poses: ``poses[t][s]``: ``(C_s, 3)`` registered ``(theta, tx, ty)`` of each sub-part of
            state ``s`` at frame ``t`` (NaN where no segment was assigned or not scored).
        timings: seconds per stage (``"plane"``, ``"classify"``, ``"segment"``,
            ``"register"``), summed over the frames.
    """

    frames: Int[np.ndarray, " T"]
    granularity: str
    modality: str
    log_lik: Float[np.ndarray, "T S"]
    scored: Bool[np.ndarray, "T S"]
    poses: list[list[np.ndarray]]
    timings: dict[str, float]

    def select(self, states: Sequence[int]) -> VideoScores:
        """The scores of the states ``states`` (indices into this space), in that order: the
        scores of a smaller space whose states all lie in this one (e.g. a cross-validation
        fold's, from scores over the union of the folds' spaces)."""
        index = np.asarray(states, np.int64).reshape(-1)
        if index.size and (index.min() < 0 or index.max() >= self.log_lik.shape[1]):
            raise ValueError(f"states: expected indices in [0, {self.log_lik.shape[1]})")
        return self._replace(
            log_lik=self.log_lik[:, index],
            scored=self.scored[:, index],
            poses=[[row[s] for s in index] for row in self.poses],
        )


def _chosen_frames(folder: BlockVideoFolder, frames: str | None) -> np.ndarray:
    check_choice("frames", frames, (None, "keyframes"))
    if frames == "keyframes":
        if not folder.keyframes:
            raise ValueError(f"frames: {folder.root} has no keyframes.json to parse")
        return np.asarray(folder.keyframes, np.int32)
    return np.arange(folder.n_frames, dtype=np.int32)


def _transitions(model: AssemblyModel, granularity: str) -> TransitionModel:
    return model.keyframe_transitions if granularity == "keyframes" else model.frame_transitions


def _reachable(tm: TransitionModel, num_steps: int) -> np.ndarray:
    """``(T, S)`` hypothesis sets of exact Viterbi (G = 0): every state reachable from the
    initial distribution in t moves of nonzero probability. Scores of eq. 2 are finite, so the
    sets do not depend on them; ``jaxpose.core.hmm`` computes them on zero likelihoods."""
    zeros = np.zeros((num_steps, tm.log_transition.shape[0]), np.float32)
    return np.asarray(max_sum(tm.log_initial, tm.log_transition, zeros).visited)


#: Version of :func:`score_modalities`' output, part of the key of stored scores
#: (``jaxpose.methods.assembly_store``): bump it in the commit that changes any score.
SCORER_VERSION = 1


def score_modalities(
    model: AssemblyModel,
    video: Any,
    modalities: Sequence[str] = MODALITIES,
    *,
    frames: str | None = None,
    reachable_only: bool = True,
) -> dict[str, VideoScores]:
    """Pre-process the parsed frames once and score the states on each, per modality.

    Every scored state is registered to the frame (eq. 7, all sub-parts from all proposal
    centroids with ``settings.num_rotations`` rotations by compiled programs per modality,
    Hungarian assignment of sub-parts to segments, hands regions or the bare table) and scored
    by eq. 2 (sec. 4.2.2), in RGB and in depth separately; the combined RGB-D score is their
    sum (sec. 5.3.2).

    Args:
        model: a trained :class:`AssemblyModel`.
        video: a video folder path or :class:`BlockVideoFolder` over the model's library.
        modalities: any of ``"rgb"``, ``"depth"``, ``"combined"``; each image is registered
            once however many of them need it.
        frames: ``None`` for every frame, ``"keyframes"`` for the folder's keyframes.
        reachable_only: register only the states of exact Viterbi's hypothesis sets (the
            states reachable from the empty state under the model's transitions, sec.
            4.2.1). Decoding with any pruning coefficient G then gives the same result as
            with every state scored (pruned sets are subsets of these), for less work when
            the transitions are sparse.

    Returns:
        ``{modality: VideoScores}`` for the requested modalities.

    Raises:
        ValueError: naming the argument: an unknown modality or frame selection, a video
            without keyframes for ``"keyframes"``, a library other than the model's.
    """
    model = _check_model(model)
    if isinstance(modalities, str) or not isinstance(modalities, Sequence) or not modalities:
        raise ValueError(f"modalities: expected a non-empty sequence of {MODALITIES}")
    for i, modality in enumerate(modalities):
        check_choice(f"modalities[{i}]", modality, MODALITIES)
    bases = tuple(b for b in ("rgb", "depth") if b in modalities or "combined" in modalities)
    folder = _open(video)
    if folder.library != model.space.library:
        raise ValueError(f"video: {folder.root}: block library differs from the model's")
    chosen = _chosen_frames(folder, frames)
    granularity = "keyframes" if frames == "keyframes" else "frames"
    num_states = len(model.space)
    if reachable_only:
        scored = _reachable(_transitions(model, granularity), len(chosen))
    else:
        scored = np.ones((len(chosen), num_states), bool)

    hypotheses = model.hypotheses()
    principal = folder.intrinsics.K[:2, 2] if model.settings.parallax else None
    timings = {base: dict.fromkeys(_STAGES[:-1], 0.0) for base in bases}
    log_lik = {base: np.full(scored.shape, -np.inf) for base in bases}
    poses = {base: [] for base in bases}
    for t, f in enumerate(chosen):
        pre = preprocess_frame(
            folder.rgb(f), folder.depth_mm(f), folder.intrinsics.K, model.classifier,
            model.settings,
        )  # fmt: skip
        states = np.flatnonzero(scored[t])
        for base in bases:
            for stage, seconds in pre.timings.items():
                timings[base][stage] += seconds
            t0 = time.perf_counter()
            scores = score_hypotheses(
                [hypotheses[s] for s in states],
                pre.centroids,
                pre.missing,
                rgb=pre.rgb,
                depth=pre.height,
                modality=base,
                num_rotations=model.settings.num_rotations,
                coarse_to_fine=model.settings.coarse_to_fine,
                principal_point=principal,
                occluders=pre.occluders,
            )
            timings[base]["register"] += time.perf_counter() - t0
            log_lik[base][t, states] = scores.log_lik
            row = [np.full((len(h), 3), np.nan) for h in hypotheses]
            for s, pose in zip(states, scores.poses, strict=True):
                row[s] = pose
            poses[base].append(row)
    out = {
        base: VideoScores(chosen, granularity, base, log_lik[base], scored, poses[base],
                          timings[base])
        for base in bases
    }  # fmt: skip
    if "combined" in modalities:  # pre-processing ran once, both registrations count
        both = {**timings["rgb"], "register": sum(timings[b]["register"] for b in bases)}
        out["combined"] = out["rgb"]._replace(
            modality="combined", log_lik=log_lik["rgb"] + log_lik["depth"], timings=both
        )
    return {modality: out[modality] for modality in modalities}


def score_video(
    model: AssemblyModel,
    video: Any,
    *,
    modality: str = "rgb",
    frames: str | None = None,
    reachable_only: bool = True,
) -> VideoScores:
    """:func:`score_modalities` for one modality (``"rgb"``, ``"depth"`` or ``"combined"``).

    Raises:
        ValueError: naming the argument, as :func:`score_modalities`, or an unknown modality.
    """
    check_choice("modality", modality, MODALITIES)
    scores = score_modalities(
        model, video, (modality,), frames=frames, reachable_only=reachable_only
    )
    return scores[modality]


# ----------------------------------------------------------------------------- decoding


class ParseResult(NamedTuple):
    """The decoded state sequence of a video (paper 003 eq. 5).

    Attributes:
        frames: ``(T,)`` int32 parsed frame numbers.
        path: ``(T,)`` int32 decoded state index (into ``model.space``) per parsed frame.
        states: the decoded :class:`AssemblyState` per parsed frame.
        log_score: max over paths (inside the pruned hypothesis sets) of
            log p(I_1:T, s_1:T); ``-inf`` if no path is possible.
        visited_fraction: mean share of the states in the hypothesis sets (Fig. 8).
        poses: per parsed frame, ``(C, 3)`` registered ``(theta, tx, ty)`` of the sub-parts of
            the decoded state (``layout`` order; NaN on the bare table), for overlays.
        timings: seconds per stage, ``"plane"``, ``"classify"``, ``"segment"``,
            ``"register"``, ``"decode"``.
    """

    frames: Int[np.ndarray, " T"]
    path: Int[np.ndarray, " T"]
    states: tuple[AssemblyState, ...]
    log_score: float
    visited_fraction: float
    poses: list[np.ndarray]
    timings: dict[str, float]


def decode(model: AssemblyModel, scores: VideoScores, *, prune: float = 0.0) -> ParseResult:
    """Viterbi max-sum over the scored frames with beam pruning (secs. 4.2, 4.2.1).

    The empty state starts every sequence (the transition model's initial distribution); the
    transitions are the model's keyframe or frame transitions, as ``scores.granularity``.

    Args:
        model: the model that produced ``scores``.
        scores: :func:`score_video` output.
        prune: the pruning coefficient G in [0, 1); 0 is exact Viterbi.

    Raises:
        ValueError: naming the argument, for G outside [0, 1) or scores of another space.
    """
    model = _check_model(model)
    if not isinstance(scores, VideoScores):
        raise ValueError(f"scores: expected VideoScores, got {type(scores).__name__}")
    check_probability("prune", prune)
    if prune >= 1:
        raise ValueError(f"prune: expected G in [0, 1), got {prune}")
    if scores.log_lik.shape[1] != len(model.space):
        raise ValueError(
            f"scores: log_lik has {scores.log_lik.shape[1]} states, the model's space "
            f"{len(model.space)}"
        )
    tm = _transitions(model, scores.granularity)
    t0 = time.perf_counter()
    result = max_sum(tm.log_initial, tm.log_transition, scores.log_lik, prune=prune)
    path = np.asarray(result.path, np.int32)
    elapsed = time.perf_counter() - t0
    return ParseResult(
        frames=scores.frames,
        path=path,
        states=tuple(model.space.states[s] for s in path),
        log_score=float(result.log_score),
        visited_fraction=float(result.visited_fraction),
        poses=[scores.poses[t][s] for t, s in enumerate(path)],
        timings={**scores.timings, "decode": elapsed},
    )


def parse_video(
    model: AssemblyModel,
    video: Any,
    *,
    modality: str = "rgb",
    prune: float = 0.0,
    frames: str | None = None,
) -> ParseResult:
    """:func:`score_video` then :func:`decode`: the video's decoded state sequence.

    Args:
        model: a trained :class:`AssemblyModel`.
        video: a video folder path or :class:`BlockVideoFolder`.
        modality: ``"rgb"``, ``"depth"`` or ``"combined"``.
        prune: the pruning coefficient G in [0, 1).
        frames: ``None`` (every frame) or ``"keyframes"`` (the paper's evaluation frames).
    """
    check_probability("prune", prune)
    if prune >= 1:
        raise ValueError(f"prune: expected G in [0, 1), got {prune}")
    scores = score_video(model, video, modality=modality, frames=frames)
    return decode(model, scores, prune=prune)


# ----------------------------------------------------------------------------- output


def overlay(
    frame_rgb: ArrayLike,
    state: AssemblyState,
    poses: ArrayLike,
    *,
    opacity: float = 0.6,
) -> Int[np.ndarray, "H W 3"]:
    """The frame with the registered templates of ``state`` blended over it (``--out`` PNGs).

    Args:
        frame_rgb: ``(H, W, 3)`` uint8 frame.
        state: the state whose sub-parts were registered.
        poses: ``(C, 3)`` ``(theta, tx, ty)`` per sub-part (``layout`` order); rows with NaN
            (sub-parts on the bare table) are not drawn.
        opacity: template opacity in [0, 1].

    Returns:
        ``(H, W, 3)`` uint8 RGB (write with ``cv2.imwrite`` after ``[..., ::-1]``).
    """
    frame = np.asarray(check_array("frame_rgb", frame_rgb, (None, None, 3), dtype="any"))
    if frame.dtype != np.uint8:
        raise ValueError(f"frame_rgb: expected uint8, got dtype {frame.dtype}")
    if not isinstance(state, AssemblyState):
        raise ValueError(f"state: expected an AssemblyState, got {type(state).__name__}")
    parts = layout(state)
    poses = np.asarray(check_array("poses", poses, (len(parts), 3), finite=False, allow_empty=True))
    check_probability("opacity", opacity)
    out = frame.astype(np.float32) / 255
    for part, pose in zip(parts, poses, strict=True):
        if not np.all(np.isfinite(pose)):
            continue
        t = render_template(boxes_from_layout(part, state.library), frame.shape[:2], pose)
        a = opacity * np.asarray(t.alpha)[..., None]
        out = out * (1 - a) + opacity * np.asarray(t.rgb)
    return np.clip(np.rint(out * 255), 0, 255).astype(np.uint8)


def _json_pose(pose: np.ndarray) -> list[list[float | None]]:
    return [[float(v) if np.isfinite(v) else None for v in row] for row in pose]


def _to_json(model: AssemblyModel, folder: BlockVideoFolder, result: ParseResult, **run) -> dict:
    runs, start = [], 0
    for t in range(1, len(result.path) + 1):
        if t == len(result.path) or result.path[t] != result.path[start]:
            s = int(result.path[start])
            runs.append(
                {
                    "state": s,
                    "first_frame": int(result.frames[start]),
                    "last_frame": int(result.frames[t - 1]),
                    "edges": edges_with_poses(model.space.states[s]),
                }
            )
            start = t
    return {
        "video": str(folder.root),
        **run,
        "n_states": len(model.space),
        "log_score": result.log_score,
        "visited_fraction": result.visited_fraction,
        "frames": result.frames.tolist(),
        "path": result.path.tolist(),
        "sequence": runs,
        "poses": [_json_pose(p) for p in result.poses],
        "timings": result.timings,
    }


def _write_overlays(out_dir: Path, folder: BlockVideoFolder, result: ParseResult) -> list[str]:
    """Overlay PNGs staged in a temporary sibling, renamed into place at the end."""
    names = []
    with staged_folder(out_dir, "out_dir") as staging:
        for f, state, pose in zip(result.frames, result.states, result.poses, strict=True):
            name = f"overlay_{int(f):06d}.png"
            image = overlay(folder.rgb(int(f)), state, pose)
            if not cv2.imwrite(str(staging / name), np.ascontiguousarray(image[..., ::-1])):
                raise OSError(f"{staging / name}: could not write the image")
            names.append(name)
    return names


def parse_video_folder(
    video_dir: str | os.PathLike,
    model: AssemblyModel | Sequence[str | os.PathLike],
    *,
    modality: str = "rgb",
    prune: float = 0.0,
    frames: str | None = None,
    out_dir: str | os.PathLike | None = None,
    key: Array | None = None,
) -> dict[str, Any]:
    """Parse one video folder and return a JSON-ready summary (``jaxpose assembly``).

    Args:
        video_dir: the video folder (``jaxpose.synth.block_video_io`` format).
        model: a trained :class:`AssemblyModel`, or training video folders to train one on.
        modality, prune, frames: as :func:`parse_video`.
        out_dir: if given, a new (or empty) folder receiving ``overlay_%06d.png`` per parsed
            frame; it is only created once parsing succeeded.
        key: PRNG key when training (required then).

    Returns:
        ``{"video", "modality", "prune", "granularity", "n_states", "log_score",
        "visited_fraction", "frames", "path", "sequence": [{"state", "first_frame",
        "last_frame", "edges": edges_with_poses(state)}, ...], "poses", "timings"[,
        "overlays"]}``; ``poses`` per parsed frame, ``null`` for sub-parts on the bare table.

    Raises:
        ValueError / FileNotFoundError: bad folders or arguments, before anything is written.
    """
    folder = read_block_video(video_dir)
    out = None if out_dir is None else Path(out_dir)
    if out is not None:
        check_new_folder("out_dir", out)
    if not isinstance(model, AssemblyModel):
        if key is None:
            raise ValueError("key: required to train a model from training video folders")
        model = AssemblyModel.train(model, key)
    result = parse_video(model, folder, modality=modality, prune=prune, frames=frames)
    summary = _to_json(
        model,
        folder,
        result,
        modality=modality,
        prune=float(prune),
        granularity="keyframes" if frames == "keyframes" else "frames",
    )
    if out is not None:
        summary["overlays"] = _write_overlays(out, folder, result)
    return summary
