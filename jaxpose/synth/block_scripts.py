"""Action scripts of paper 003's test world: which states a video shows, in which order.

From the empty state, the actions of a target model
(:data:`~jaxpose.assembly.state_space.TARGET_MODELS`) are applied one at a time.
``"controlled"`` scripts (:data:`CONTROLLED`) follow the build order (paper sec. 5.1.1);
``"child"`` scripts (:data:`CHILD`, sec. 5.1.2) add wrong placements that are later removed,
removals and re-placements, mis-copied (colour-swapped) models, unfinished models and
knocked-down models. :class:`VideoConfig` also holds the timing, hand and sensor settings that
:func:`jaxpose.synth.blocks.build_video` reads.

Public API: ``KINDS``, ``VideoConfig``, ``CONTROLLED``, ``CHILD``, ``state_sequence``,
``video_plan``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from jaxpose._checks import check_choice, check_int
from jaxpose.assembly.actions import (
    connect,
    disconnect,
    engaging_labels,
    placement_label,
)
from jaxpose.assembly.lattice import EdgeLabel
from jaxpose.assembly.state import AssemblyState, layout
from jaxpose.assembly.state_space import TARGET_MODELS, TargetModel, build_actions
from jaxpose.synth.block_scene import SensorEffects

__all__ = [
    "KINDS",
    "VideoConfig",
    "CONTROLLED",
    "CHILD",
    "state_sequence",
    "video_plan",
]

KINDS = ("controlled", "child")

# ----------------------------------------------------------------------------- video scripts

Step = tuple[str, int, int, EdgeLabel | None]  # ("connect", a, b, label) / ("disconnect", a, b)


@dataclass(frozen=True)
class VideoConfig:
    """How a video is acted and filmed (:data:`CONTROLLED` and :data:`CHILD` are the presets).

    Attributes:
        hold_frames: ``(lo, hi)`` frames each state is held (inclusive, 30 Hz).
        reach_frames: frames a hand takes to reach in before an action (and to leave after).
        drift_mm, drift_yaw: largest smooth drift of a sub-part over one state (mm, radians).
        p_wrong: probability that a block is first put in a wrong place (a valid but different
            connection), then removed; ``p_keep_wrong``: the wrong placement is kept instead.
        p_remove: a correct placement is taken off again and redone.
        p_swap: the model is mis-copied with two same-shaped bricks swapped (colours differ).
        p_partial: the building stops before the model is finished.
        p_teardown: the model is taken apart again at the end (back towards the empty state).
        p_pass: per state, a hand passes over the blocks (occlusion away from actions).
        p_blur: motion blur on the frames of a hand movement.
        lighting: relative amplitude of slow changes of the light intensity.
        hand_scale: ``(lo, hi)`` hand size (1 = adult, 0.75 = child).
        effects: the sensor effects of every frame (blur is set per frame from ``p_blur``).
    """

    hold_frames: tuple[int, int] = (14, 20)
    reach_frames: int = 5
    drift_mm: float = 10.0
    drift_yaw: float = 0.1
    p_wrong: float = 0.0
    p_keep_wrong: float = 0.0
    p_remove: float = 0.0
    p_swap: float = 0.0
    p_partial: float = 0.0
    p_teardown: float = 0.0
    p_pass: float = 0.0
    p_blur: float = 0.0
    lighting: float = 0.0
    hand_scale: tuple[float, float] = (0.95, 1.05)
    effects: SensorEffects = SensorEffects(pixel_sigma=2.0, depth_noise=True)

    def __post_init__(self) -> None:
        lo, hi = (
            check_int(f"hold_frames[{i}]", v, minimum=1) for i, v in enumerate(self.hold_frames)
        )
        reach = check_int("reach_frames", self.reach_frames, minimum=1)
        if hi < lo or lo < 2 * reach + 2:
            raise ValueError(
                f"hold_frames: expected lo <= hi and lo >= 2 * reach_frames + 2 = {2 * reach + 2} "
                f"(hand-free frames in every state), got {self.hold_frames}"
            )
        for name in (
            "p_wrong",
            "p_keep_wrong",
            "p_remove",
            "p_swap",
            "p_partial",
            "p_teardown",
            "p_pass",
            "p_blur",
        ):
            value = getattr(self, name)
            if not 0 <= value <= 1:
                raise ValueError(f"{name}: expected a probability in [0, 1], got {value}")


#: Controlled videos (paper 003 sec. 5.1.1): the build order, hands only around actions.
CONTROLLED = VideoConfig()
#: Child's-play videos (sec. 5.1.2): mistakes, removals, frequent occlusion, harsher sensing.
CHILD = VideoConfig(
    hold_frames=(14, 26),
    reach_frames=6,
    drift_mm=30.0,
    drift_yaw=0.4,
    p_wrong=0.3,
    p_keep_wrong=0.3,
    p_remove=0.15,
    p_swap=0.3,
    p_partial=0.3,
    p_teardown=0.25,
    p_pass=0.6,
    p_blur=0.5,
    lighting=0.25,
    hand_scale=(0.7, 0.85),
    effects=SensorEffects(pixel_sigma=3.0, depth_noise=True, hole_fraction=0.01, edge_jump_mm=15),
)


def _apply(state: AssemblyState, step: Step) -> AssemblyState:
    kind, a, b, label = step
    return connect(state, a, b, label) if kind == "connect" else disconnect(state, a, b)


def _bottom_up_order(goal: AssemblyState, rng: np.random.Generator) -> list[int]:
    """The blocks of ``goal`` level by level from the bottom, in random order within a level."""
    z = {b: p.z_mm for part in layout(goal) for b, p in part.items()}
    blocks = list(goal.blocks)
    keys = rng.permutation(len(blocks))
    return [b for _, _, b in sorted(zip([z[b] for b in blocks], keys, blocks, strict=True))]


def _swap_colours(goal: AssemblyState, rng: np.random.Generator) -> AssemblyState:
    """``goal`` with one block swapped for another brick of the same shape (mis-copied)."""
    library = goal.library
    used = list(goal.blocks)
    a = used[rng.integers(len(used))]
    same = [b for b in range(len(library)) if library[b].studs == library[a].studs and b != a]
    b = same[rng.integers(len(same))]
    swap = {a: b, b: a}
    parts = [{swap.get(k, k): p for k, p in part.items()} for part in layout(goal)]
    return AssemblyState.from_layout(parts, library)


def _wrong_step(state: AssemblyState, a: int, b: int, right: EdgeLabel, rng) -> Step | None:
    """A connection of b to a other than ``right`` that a single disconnect(a, b) undoes."""
    library = state.library
    if right.level > 0:
        labels = list(engaging_labels(library[a], library[b]))
    else:
        labels = [lab.inverse() for lab in engaging_labels(library[b], library[a])]
    for k in rng.permutation(len(labels))[:20]:
        label = labels[k]
        if label == right:
            continue
        try:
            disconnect(connect(state, a, b, label), a, b)
        except ValueError:
            continue
        return ("connect", a, b, label)
    return None


def _build_script(target: TargetModel, config: VideoConfig, rng) -> list[Step]:
    """The actions of one video: the target's build order with the config's mistakes."""
    goal = _swap_colours(target.state, rng) if rng.random() < config.p_swap else target.state
    plan = build_actions(goal, _bottom_up_order(goal, rng))
    if len(plan) > 1 and rng.random() < config.p_partial:
        plan = plan[: rng.integers(1, len(plan))]
    state, steps = AssemblyState(goal.library), []

    def do(step: Step) -> None:
        nonlocal state
        state = _apply(state, step)
        steps.append(step)

    for a, b, _ in plan:
        try:
            label = placement_label(state, goal, a, b)
        except ValueError:  # a kept mistake changed the sub-part: this step cannot be copied
            continue
        if rng.random() < config.p_wrong:
            wrong = _wrong_step(state, a, b, label, rng)
            if wrong is not None:
                do(wrong)
                if rng.random() < config.p_keep_wrong:
                    continue
                do(("disconnect", a, b, None))
        try:
            do(("connect", a, b, label))
        except ValueError:
            continue
        if rng.random() < config.p_remove:
            try:
                do(("disconnect", a, b, None))
            except ValueError:
                continue
            do(("connect", a, b, label))
    if rng.random() < config.p_teardown:
        while not state.is_empty():
            for k in rng.permutation(len(state.edges)):
                a, b, _ = state.edges[k]
                try:
                    do(("disconnect", a, b, None))
                    break
                except ValueError:
                    continue
            else:
                break  # no single pull separates the rest (a closed loop of joints)
    return steps


def _script(target: TargetModel, config: VideoConfig, rng) -> tuple[list[Step], list]:
    """``(steps, states)``: the actions of one video and the states from the empty one on."""
    steps = _build_script(target, config, rng)
    states = [AssemblyState(target.state.library)]
    for step in steps:
        states.append(_apply(states[-1], step))
    return steps, states


def _preset(kind: str, config: VideoConfig | None) -> VideoConfig:
    check_choice("kind", kind, KINDS)
    config = (CONTROLLED if kind == "controlled" else CHILD) if config is None else config
    if not isinstance(config, VideoConfig):
        raise ValueError(f"config: expected a VideoConfig, got {type(config).__name__}")
    return config


def state_sequence(
    target: Any, kind: str = "controlled", seed: int = 0, *, config: VideoConfig | None = None
) -> tuple[AssemblyState, ...]:
    """The ground-truth state sequence of ``build_video(target, kind, seed, config=config)``,
    without rendering a frame (fast: the script of actions only).

    For videos whose state sequence is annotated but whose frames are not used, as the 145
    child's-play sequences that train paper 003's transitions next to 72 videos with keyframes
    (sec. 6.1.2).
    """
    target = _check_target(target)
    config = _preset(kind, config)
    seed = check_int("seed", seed, minimum=0)
    return tuple(_script(target, config, np.random.default_rng(seed))[1])


def video_plan(index: int, seed: int = 0) -> tuple[TargetModel, int]:
    """``(target, video seed)`` of video ``index`` of :func:`write_block_videos` with ``seed``:
    ``TARGET_MODELS[index % 6]`` and a seed drawn from ``(seed, index)``."""
    index = check_int("index", index, minimum=0)
    seed = check_int("seed", seed, minimum=0)
    video_seed = int(np.random.SeedSequence([seed, index]).generate_state(1)[0])
    return TARGET_MODELS[index % len(TARGET_MODELS)], video_seed


def _check_target(target: Any) -> TargetModel:
    if isinstance(target, TargetModel):
        return target
    names = [t.name for t in TARGET_MODELS]
    if isinstance(target, str):
        return TARGET_MODELS[names.index(check_choice("target", target, names))]
    index = check_int("target", target, minimum=0)
    if index >= len(TARGET_MODELS):
        raise ValueError(f"target: expected an index < {len(TARGET_MODELS)}, got {index}")
    return TARGET_MODELS[index]
