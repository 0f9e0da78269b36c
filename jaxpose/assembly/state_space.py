"""State spaces, the transition model and the target models of paper 003 (secs. 4.2, 5.1, 5.3).

The HMM of paper 003 (Fig. 2) runs over a finite set of assembly states: every state seen in
the training sequences, plus the empty state in which every assembly process begins (sec.
4.2.1). Its transition distribution is the empirical one of the training state sequences (sec.
5.3.1), smoothed for the child's-play data by one extra count on every transition into and out
of the empty state (sec. 5.3.2). The participants copy one of six target models (Fig. 5); the
test world builds :data:`TARGET_MODELS` with :func:`build_actions`.

Public API:
    EMPTY_INDEX, StateSpace, TransitionModel, transition_model, TargetModel, TARGET_MODELS,
    build_actions.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from jaxpose._checks import check_choice
from jaxpose.assembly.actions import connect, placement_label
from jaxpose.assembly.blocks import LIBRARY, BlockType, block_index, check_library
from jaxpose.assembly.lattice import BlockPlacement, EdgeLabel
from jaxpose.assembly.state import AssemblyState, layout
from jaxpose.core.hmm_transitions import SMOOTHINGS, estimate_transitions

__all__ = [
    "EMPTY_INDEX",
    "StateSpace",
    "TransitionModel",
    "transition_model",
    "TargetModel",
    "TARGET_MODELS",
    "build_actions",
]

EMPTY_INDEX = 0  #: index of the empty state in every StateSpace


class StateSpace:
    """An ordered set of assembly states with the empty state at index 0 (sec. 4.2.1).

    Args:
        states: any iterable of :class:`AssemblyState` (repeats are ignored; first appearance
            fixes the order, after the empty state).
        library: the block library; by default that of the states, else ``LIBRARY``. All
            states must share it.

    Raises:
        ValueError: a non-state entry or states over different libraries.
    """

    def __init__(
        self, states: Iterable[AssemblyState] = (), library: Iterable[BlockType] | None = None
    ):
        states = list(states)
        for i, state in enumerate(states):
            if not isinstance(state, AssemblyState):
                raise ValueError(
                    f"states[{i}]: expected an AssemblyState, got {type(state).__name__}"
                )
        if library is None:
            library = states[0].library if states else LIBRARY
        library = check_library(library)
        ordered = [AssemblyState(library)]
        index = {ordered[0]: EMPTY_INDEX}
        for i, state in enumerate(states):
            if state.library != library:
                raise ValueError(f"states[{i}]: expected a state over the space's block library")
            if state not in index:
                index[state] = len(ordered)
                ordered.append(state)
        self._states = tuple(ordered)
        self._index = index
        self.library = library

    @classmethod
    def from_sequences(
        cls,
        sequences: Iterable[Sequence[AssemblyState]],
        library: Iterable[BlockType] | None = None,
    ) -> StateSpace:
        """All states of the training ``sequences`` (lists of states), plus the empty state."""
        return cls((s for sequence in sequences for s in sequence), library)

    @property
    def states(self) -> tuple[AssemblyState, ...]:
        """The states in index order; ``states[0]`` is the empty state."""
        return self._states

    def index(self, state: AssemblyState) -> int:
        """The index of ``state``; ``ValueError`` if it is not in the space."""
        try:
            return self._index[state]
        except (KeyError, TypeError):
            raise ValueError(f"state: not in the state space ({state!r})") from None

    def encode(self, sequence: Sequence[AssemblyState], name: str = "sequence") -> np.ndarray:
        """``(T,) int32`` indices of a state sequence; ``ValueError`` naming ``name[t]``."""
        out = np.empty(len(sequence), dtype=np.int32)
        for t, state in enumerate(sequence):
            if state not in self._index:
                raise ValueError(f"{name}[{t}]: state not in the state space ({state!r})")
            out[t] = self._index[state]
        return out

    def __len__(self) -> int:
        return len(self._states)

    def __contains__(self, state: object) -> bool:
        return isinstance(state, AssemblyState) and state in self._index

    def __repr__(self) -> str:
        return f"StateSpace({len(self)} states)"


class TransitionModel(NamedTuple):
    """The HMM prior of paper 003 over a :class:`StateSpace` (Fig. 2, sec. 5.3).

    Attributes:
        log_initial: ``(S,)`` log p(s_1): 0 at the empty state (index 0), ``-inf`` elsewhere;
            every assembly starts empty (sec. 4.2.1).
        log_transition: ``(S, S)`` log p(s_t = j | s_{t-1} = i) at ``[i, j]`` from the
            (smoothed) counts of ``jaxpose.core.hmm.estimate_transitions``.
        transition_counts: ``(S, S)`` the smoothed counts behind ``log_transition``.
    """

    log_initial: Float[Array, " S"]
    log_transition: Float[Array, "S S"]
    transition_counts: Float[Array, "S S"]


def transition_model(
    space: StateSpace,
    sequences: Sequence[Sequence[AssemblyState]],
    *,
    smoothing: str = "empty_state",
) -> TransitionModel:
    """Estimate the transition model from training state sequences (secs. 5.3.1-5.3.2).

    Args:
        space: the state space (every state of ``sequences`` must be in it).
        sequences: training state sequences, each non-empty and starting at the empty state.
        smoothing: ``"empty_state"`` (the paper's add-one variant: one extra count on every
            transition into the empty state and one on every transition out of it, so the
            empty -> empty move gets two), ``"add_one"`` (one extra count on every pair) or
            ``"none"`` (raw empirical frequencies; a state never left becomes absorbing).

    Returns:
        A :class:`TransitionModel`.

    Raises:
        ValueError: naming ``sequences[i]`` (or ``[i][t]``): a state outside the space, an
            empty sequence or one not starting at the empty state; or an unknown smoothing.
    """
    if not isinstance(space, StateSpace):
        raise ValueError(f"space: expected a StateSpace, got {type(space).__name__}")
    check_choice("smoothing", smoothing, SMOOTHINGS)
    if isinstance(sequences, str | bytes) or not isinstance(sequences, Sequence) or not sequences:
        raise ValueError("sequences: expected a non-empty list of state sequences")
    encoded = []
    for i, sequence in enumerate(sequences):
        if not isinstance(sequence, Sequence) or len(sequence) == 0:
            raise ValueError(f"sequences[{i}]: expected a non-empty sequence of states")
        codes = space.encode(sequence, f"sequences[{i}]")
        if codes[0] != EMPTY_INDEX:
            raise ValueError(
                f"sequences[{i}][0]: expected the empty state (every assembly "
                "starts empty, paper 003 sec. 4.2.1)"
            )
        encoded.append(codes)
    estimate = estimate_transitions(
        encoded, len(space), smoothing=smoothing, empty_state=EMPTY_INDEX
    )
    dtype = estimate.log_transition.dtype
    log_initial = jnp.full(len(space), -jnp.inf, dtype).at[EMPTY_INDEX].set(0.0)
    return TransitionModel(log_initial, estimate.log_transition, estimate.transition_counts)


# ----------------------------------------------------------------------------- target models

Action = tuple[int, int, EdgeLabel]


def build_actions(target: AssemblyState, order: Sequence[int] | None = None) -> list[Action]:
    """Connect actions ``(a, b, label)`` that build ``target`` from the empty state.

    Blocks are brought in one at a time in ``order`` (default: bottom level first, then by id);
    after each, every engaged pair of ``target`` whose blocks are both present but not yet in
    one sub-part is connected (so pillars built apart are joined when the block bridging them
    arrives). Applying the actions with :func:`connect` from ``AssemblyState(target.library)``
    gives ``target`` whatever the order.

    Raises:
        ValueError: if ``target`` is not an assembly state or ``order`` is not a permutation
            of ``target.blocks``.
    """
    if not isinstance(target, AssemblyState):
        raise ValueError(f"target: expected an AssemblyState, got {type(target).__name__}")
    placements = {b: p for part in layout(target) for b, p in part.items()}
    if order is None:
        order = sorted(target.blocks, key=lambda b: (placements[b].z_mm, b))
    elif sorted(order) != list(target.blocks):
        raise ValueError(
            f"order: expected a permutation of the target's blocks "
            f"{list(target.blocks)}, got {list(order)}"
        )
    state, actions, present = AssemblyState(target.library), [], set()
    for block in order:
        present.add(block)
        for a, b, _ in target.edges:
            if (
                a in present
                and b in present
                and (
                    state.component_of(a) is None or state.component_of(a) != state.component_of(b)
                )
            ):
                label = placement_label(state, target, a, b)
                state = connect(state, a, b, label)
                actions.append((a, b, label))
    return actions


class TargetModel(NamedTuple):
    """One of the six target assemblies (paper 003 Fig. 5, sec. 5.1.1).

    Attributes:
        name: a short descriptive name.
        state: the finished assembly.
        actions: the default building order, :func:`build_actions` ``(state)``.
    """

    name: str
    state: AssemblyState
    actions: tuple[Action, ...]


def _target(name: str, blocks: dict[str, tuple[int, int, int, int]]) -> TargetModel:
    """A target from ``{block name: (x studs, y studs, level, quarter turns)}``."""
    part = {block_index(b): BlockPlacement.on_lattice(*pose) for b, pose in blocks.items()}
    state = AssemblyState.from_layout([part], LIBRARY)
    return TargetModel(name, state, tuple(build_actions(state)))


#: Six target models of 4-8 blocks (cf. paper 003 Fig. 5), over ``LIBRARY``.
TARGET_MODELS: tuple[TargetModel, ...] = (
    # four 2x2 bricks stacked straight up
    _target(
        "tower",
        {
            "red_2x2": (0, 0, 0, 0),
            "green_2x2": (0, 0, 1, 0),
            "blue_2x2": (0, 0, 2, 0),
            "yellow_2x2": (0, 0, 3, 0),
        },
    ),
    # four 2x4 bricks stacked crosswise
    _target(
        "cross_stack",
        {
            "red_2x4": (0, 0, 0, 0),
            "blue_2x4": (0, 0, 1, 1),
            "green_2x4": (0, 0, 2, 0),
            "yellow_2x4": (0, 0, 3, 1),
        },
    ),
    # two pillars of two 2x2 bricks, two studs apart, spanned by a 2x4
    _target(
        "bridge",
        {
            "red_2x2": (-2, 0, 0, 0),
            "green_2x2": (-2, 0, 1, 0),
            "blue_2x2": (2, 0, 0, 0),
            "yellow_2x2": (2, 0, 1, 0),
            "red_2x4": (0, 0, 2, 0),
        },
    ),
    # a staircase rising one level every two studs
    _target(
        "steps",
        {
            "red_2x4": (0, 0, 0, 0),
            "green_2x4": (4, 0, 0, 0),
            "blue_2x4": (2, 0, 1, 0),
            "yellow_2x2": (5, 0, 1, 0),
            "red_2x2": (5, 0, 2, 0),
        },
    ),
    # two 2x4 side by side, one 2x4 across their seam, a 2x2 on top
    _target(
        "pyramid",
        {
            "red_2x4": (-2, 0, 0, 0),
            "blue_2x4": (2, 0, 0, 0),
            "green_2x4": (0, 0, 1, 0),
            "yellow_2x2": (0, 0, 2, 0),
        },
    ),
    # a running-bond wall of all eight bricks, three courses
    _target(
        "wall",
        {
            "red_2x4": (-2, 0, 0, 0),
            "blue_2x4": (2, 0, 0, 0),
            "yellow_2x2": (-3, 0, 1, 0),
            "green_2x4": (0, 0, 1, 0),
            "red_2x2": (3, 0, 1, 0),
            "yellow_2x4": (-2, 0, 2, 0),
            "green_2x2": (1, 0, 2, 0),
            "blue_2x2": (3, 0, 2, 0),
        },
    ),
)
