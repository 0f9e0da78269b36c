"""The trained model of paper 003's parser (:class:`AssemblyModel`).

Trained by :meth:`AssemblyModel.train` from annotated video folders: the state space (every
state of the training sequences plus the empty state at index 0, sec. 4.2.1), two transition
models estimated from the same videos (empirical counts with the empty-state smoothing of sec.
5.3.2: ``keyframe_transitions`` from the state sequences, since consecutive keyframes always
show different states, and ``frame_transitions`` from the per-frame sequences, which mostly hold
a state), the blocks/hands pixel classifier of sec. 5.2.2 (minibatch k-means with M = 32
components on the proxy set: the foreground pixels of the hand-free keyframes and of the action
frames) and the :class:`~jaxpose.methods.assembly.settings.ParserSettings`.

Public API: ``AssemblyModel``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from jaxtyping import Array

from jaxpose._checks import (
    check_choice,
    check_int,
    check_key,
)
from jaxpose.assembly.boxes import BlockBoxes, boxes_from_layout
from jaxpose.assembly.state import AssemblyState, layout
from jaxpose.assembly.state_space import StateSpace, TransitionModel, transition_model
from jaxpose.core.hmm_transitions import SMOOTHINGS
from jaxpose.io.block_video import BlockVideoFolder
from jaxpose.methods.assembly.preprocess import _foreground
from jaxpose.methods.assembly.settings import (
    DEFAULT_SETTINGS,
    ParserSettings,
    _check_settings,
    _open,
)
from jaxpose.vision.pixel_classifier import (
    BLOCKS,
    HANDS,
    PixelClassifier,
    proxy_pixels,
)

__all__ = [
    "AssemblyModel",
]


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
