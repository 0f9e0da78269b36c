"""Tests of jaxpose.assembly.state_space: state spaces, the transition model, target models."""

import numpy as np
import pytest

from jaxpose.assembly.actions import connect, disconnect
from jaxpose.assembly.blocks import LIBRARY
from jaxpose.assembly.lattice import EdgeLabel
from jaxpose.assembly.state import EMPTY, AssemblyState
from jaxpose.assembly.state_space import (
    TARGET_MODELS,
    StateSpace,
    build_actions,
    transition_model,
)

R2, G2, B2, Y2, R4, G4, B4, Y4 = range(8)

A = connect(EMPTY, R4, B4, EdgeLabel(0, 0, 0))
B = connect(A, B4, R2, EdgeLabel(1, 0, 0))
C = connect(EMPTY, G2, Y2, EdgeLabel(0, 1, 0))
# build, build, remove, remove / build, build / another sub-part
SEQUENCES = [[EMPTY, A, B, disconnect(B, B4, R2), EMPTY], [EMPTY, A, B], [EMPTY, C]]


def test_state_space_orders_and_indexes_states():
    space = StateSpace.from_sequences(SEQUENCES)
    assert space.states == (EMPTY, A, B, C) and len(space) == 4
    assert [space.index(s) for s in (EMPTY, A, B, C)] == [0, 1, 2, 3]
    np.testing.assert_array_equal(space.encode(SEQUENCES[0]), [0, 1, 2, 1, 0])
    assert C in space and connect(C, Y2, B4, EdgeLabel(0, 0, 1)) not in space
    # the same state reached in another order is one entry
    other_order = connect(
        connect(EMPTY, B4, R2, EdgeLabel(1, 0, 0)), B4, R4, EdgeLabel(0, 0, 0, -1)
    )
    assert StateSpace([B, other_order]).states == (EMPTY, B)
    assert StateSpace().states == (EMPTY,)
    with pytest.raises(ValueError, match="state: not in the state space"):
        space.index(connect(C, Y2, B4, EdgeLabel(0, 0, 1)))
    with pytest.raises(ValueError, match=r"sequence\[1\]: state not in the state space"):
        space.encode([EMPTY, connect(C, Y2, B4, EdgeLabel(0, 0, 1))])
    with pytest.raises(ValueError, match=r"states\[0\]: expected an AssemblyState"):
        StateSpace(["empty"])
    small = AssemblyState(LIBRARY[:4])
    with pytest.raises(ValueError, match=r"states\[1\]: expected a state over the space's"):
        StateSpace([small, A])


# hand counts of SEQUENCES over (EMPTY, A, B, C): E->A 2, E->C 1, A->B 2, A->E 1, B->A 1
HAND = {
    # one extra count on every move into EMPTY (column 0) and out of it (row 0)
    "empty_state": [[2, 3, 1, 2], [2, 0, 2, 0], [1, 1, 0, 0], [1, 0, 0, 0]],
    "add_one": [[1, 3, 1, 2], [2, 1, 3, 1], [1, 2, 1, 1], [1, 1, 1, 1]],
    # C is never left: absorbing
    "none": [[0, 2, 0, 1], [1, 0, 2, 0], [0, 1, 0, 0], [0, 0, 0, 1]],
}


@pytest.mark.parametrize("smoothing", list(HAND))
def test_transition_model_matches_hand_counts(smoothing):
    space = StateSpace.from_sequences(SEQUENCES)
    model = transition_model(space, SEQUENCES, smoothing=smoothing)
    counts = np.array(HAND[smoothing], dtype=float)
    expected = counts / counts.sum(axis=1, keepdims=True)
    probs = np.exp(np.asarray(model.log_transition))
    np.testing.assert_allclose(probs, expected, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(probs.sum(axis=1), 1.0, rtol=1e-6)
    np.testing.assert_array_equal(np.exp(np.asarray(model.log_initial)), [1, 0, 0, 0])
    if smoothing != "none":
        np.testing.assert_allclose(np.asarray(model.transition_counts), counts)


def test_transition_model_bad_input():
    space = StateSpace.from_sequences(SEQUENCES)
    with pytest.raises(ValueError, match=r"sequences\[1\]\[0\]: expected the empty state"):
        transition_model(space, [[EMPTY, A], [A, B]])
    with pytest.raises(ValueError, match=r"sequences\[0\]: expected a non-empty sequence"):
        transition_model(space, [[]])
    with pytest.raises(ValueError, match=r"sequences\[0\]\[1\]: state not in the state space"):
        transition_model(space, [[EMPTY, connect(C, Y2, B4, EdgeLabel(0, 0, 1))]])
    with pytest.raises(ValueError, match="smoothing: expected one of"):
        transition_model(space, SEQUENCES, smoothing="add_two")
    with pytest.raises(ValueError, match="sequences: expected a non-empty list"):
        transition_model(space, [])
    with pytest.raises(ValueError, match="space: expected a StateSpace"):
        transition_model(list(space.states), SEQUENCES)


def test_target_models():
    assert len(TARGET_MODELS) == 6
    assert len({t.name for t in TARGET_MODELS}) == 6
    assert len({t.state for t in TARGET_MODELS}) == 6
    for target in TARGET_MODELS:
        assert 4 <= len(target.state.blocks) <= 8
        assert len(target.state.blocks) == len(set(target.state.blocks))
        assert target.state.library == LIBRARY
        # one sub-part, rebuilt by its actions from EMPTY; every action adds engaged blocks
        sequence = [EMPTY]
        for a, b, label in target.actions:
            sequence.append(connect(sequence[-1], a, b, label))
            assert len(sequence[-1].edges) > len(sequence[-2].edges)
        assert sequence[-1] == target.state
        assert len(sequence[-1].edges) >= len(target.state.blocks) - 1
    # the building sequences make a state space and a transition model
    sequences = []
    for target in TARGET_MODELS:
        states = [EMPTY]
        for a, b, label in target.actions:
            states.append(connect(states[-1], a, b, label))
        sequences.append(states)
    space = StateSpace.from_sequences(sequences)
    model = transition_model(space, sequences, smoothing="none")
    steps = sum(len(s) - 1 for s in sequences)
    assert float(np.asarray(model.transition_counts).sum()) == steps


def test_build_actions_bad_order():
    target = TARGET_MODELS[0].state
    with pytest.raises(ValueError, match="order: expected a permutation"):
        build_actions(target, [0, 1, 2])
    with pytest.raises(ValueError, match="target: expected an AssemblyState"):
        build_actions("tower")
