"""The placement of a hypothesis' sub-parts (paper 003 sec. 5.3.2): Hungarian assignment,
collisions and occluder gains on demand, against scipy and enumeration."""

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from jaxpose.assembly import placement


@pytest.mark.parametrize("shape", [(4, 4), (3, 6), (6, 3), (1, 5), (7, 7)])
def test_assignment_equals_scipy(shape):
    rng = np.random.default_rng(sum(shape))
    for trial in range(10):
        cost = rng.normal(size=shape) if trial % 2 else rng.integers(0, 4, shape).astype(float)
        rows, cols = placement.assign(cost)
        ref_rows, ref_cols = linear_sum_assignment(cost)
        assert len(set(cols.tolist())) == len(cols)
        assert cost[rows, cols].sum() == pytest.approx(cost[ref_rows, ref_cols].sum())
        if trial % 2:  # unique optimum for continuous costs
            np.testing.assert_array_equal(rows, ref_rows)
            np.testing.assert_array_equal(cols, ref_cols)


def test_assignment_brute_force_small():
    cost = np.array([[4.0, 1.0, 3.0], [2.0, 0.0, 5.0], [3.0, 2.0, 2.0]])
    best = min(itertools.permutations(range(3)), key=lambda p: sum(cost[i, p[i]] for i in range(3)))
    np.testing.assert_array_equal(placement.assign(cost)[1], best)


def _run(search, register=lambda pairs: None):
    """Drive a ``best_placement`` generator: register what it asks for; its value and the
    requests."""
    asked = []
    try:
        while True:
            pairs = next(search)
            asked.extend(pairs)
            register(pairs)
    except StopIteration as finished:
        return finished.value, asked


def _enumerate(gain, energy, segments, clash):
    """The best summed gain over every choice of distinct places (or the table, ``-1``)
    without a colliding pair, by enumeration."""
    count, places = gain.shape
    capped = np.concatenate([gain[:, :segments], np.minimum(gain[:, segments:], 0)], 1)
    best = -np.inf
    for choice in itertools.product(range(-1, places), repeat=count):
        used = [c for c in choice if c >= 0]
        if len(used) != len(set(used)):
            continue
        on = [(i, c) for i, c in enumerate(choice) if c >= 0]
        if any(clash(a, b) for a, b in itertools.combinations(on, 2)):
            continue
        best = max(best, sum(capped[i, c] if c >= 0 else -energy[i] for i, c in enumerate(choice)))
    return best


def _value(column, gain, energy, segments):
    return sum((gain[i, c] if c < segments else min(gain[i, c], 0.0)) if c >= 0 else -energy[i]
               for i, c in enumerate(column))  # fmt: skip


CASES = [(1, 0, 0), (2, 1, 0), (3, 1, 1), (3, 2, 2), (2, 3, 1), (4, 2, 2)]


@pytest.mark.parametrize("count, segments, occluders", CASES)
def test_placement_is_the_best_of_every_choice_without_collisions(count, segments, occluders):
    """Random gains and random pixel sets per (sub-part, place): the branch and bound finds
    the enumeration's best collision-free choice, and its columns achieve it."""
    rng = np.random.default_rng(count * 100 + segments * 10 + occluders)
    places = segments + occluders
    constrained = 0
    for _ in range(6):
        gain = rng.normal(0.0, 5.0, (count, places))
        energy = rng.uniform(1.0, 10.0, count)
        # each placed template covers 20 of 60 pixels: random pairs share about a third,
        # some more than half (COLLISION_SHARE)
        pixels = {(i, c): np.unique(rng.choice(60, 20 + rng.integers(0, 20), replace=False))
                  for i in range(count) for c in range(places)}  # fmt: skip

        def clash(a, b, pixels=pixels):
            return placement.collide(pixels[a], pixels[b])

        search = placement.best_placement(
            lambda gain=gain: (gain, np.ones(gain.shape, bool)), energy, segments,
            lambda i, c, pixels=pixels: pixels[(i, c)],
        )  # fmt: skip
        (column, total), asked = _run(search)
        assert asked == []
        assert total == pytest.approx(_enumerate(gain, energy, segments, clash), abs=1e-9)
        assert _value(column, gain, energy, segments) == pytest.approx(total, abs=1e-9)
        on = [(i, int(c)) for i, c in enumerate(column) if c >= 0]
        assert not any(clash(a, b) for a, b in itertools.combinations(on, 2))
        assert len({c for _, c in on}) == len(on)
        constrained += total < _enumerate(gain, energy, segments, lambda a, b: False) - 1e-9
    assert constrained or count == 1 or places < 2  # the collisions changed some optimum


def test_occluder_gains_are_asked_for_only_where_the_bound_is_used():
    """With the occluder gains unknown (bounded by their cap, 0), the search asks for some of
    them and ends at the optimum of knowing them all."""
    rng = np.random.default_rng(7)
    segments, occluders = 1, 4
    asked_some = False
    for _ in range(10):
        count = 3
        gain = rng.normal(0.0, 5.0, (count, segments + occluders))
        energy = rng.uniform(1.0, 10.0, count)
        known = np.zeros(gain.shape, bool)
        known[:, :segments] = True
        search = placement.best_placement(
            lambda gain=gain, known=known: (np.where(known, gain, np.nan), known.copy()),
            energy, segments, lambda i, c: np.array([100 * i + c]),  # never collide
        )  # fmt: skip

        def register(pairs, known=known):
            for i, c in pairs:
                assert c >= segments and not known[i, c]
                known[i, c] = True

        (column, total), asked = _run(search, register)
        best = _enumerate(gain, energy, segments, lambda a, b: False)
        assert total == pytest.approx(best, abs=1e-9)
        assert len(asked) < count * occluders
        asked_some |= bool(asked)
    assert asked_some
