"""Where a hypothesis' sub-parts lie in a frame: the assignment of paper 003 sec. 5.3.2.

Eq. 2 renders one template of the whole state, so every sub-part has a pose in the image. The
registration (:mod:`jaxpose.assembly.registration`) registers each sub-part from every place
it may take; this module chooses the places of one hypothesis' sub-parts together, maximising
the summed gain ``sum_c G_c`` (the SSE each sub-part's template removes, eq. 2) over

* the segments classified as blocks (the gain of the registration from its centroid);
* the *occluders*, regions classified as hands (missing data), with the gain capped at 0: a
  sub-part hidden under a hand explains none of the visible pixels;
* the bare table, one place per sub-part, with the gain ``-sum T_c^2`` (its template drawn on
  the empty background),

each segment and occluder taken by at most one sub-part: the Hungarian algorithm of sec.
5.3.2 (:func:`assign`) on the matrix of :func:`placement_values`.

**Collisions (a constraint the paper leaves implicit).** The sub-parts are the connected
components of the state graph: none rests on another (that would connect them, sec. 3), so
their footprints on the table are disjoint and, seen from above, their templates do not cover
the same pixels. The gains are computed one sub-part at a time, so without this rule two
sub-parts registered from two segments may both slide onto the same blocks and both count
their pixels, a frame's pixels explained twice: on the child's-play set, a state of two
two-block stacks outscored the truth, one stack, in depth, and a colour-blind depth template of
one stack registered onto the other. Two placed sub-parts *collide* when more than
:data:`COLLISION_SHARE` of the smaller one's template pixels fall on image pixels that the
other one's cover. :func:`best_placement` finds the best assignment without collisions by
best-first branch and bound: the assignment of a node (a set of forbidden (sub-part, place)
pairs) bounds every assignment below it; when it has a colliding pair, the node's children
forbid either of the two placements.

**Occluder gains on demand.** The gain at an occluder is capped at 0, so 0 bounds it before it
is registered. An assignment that is best under those bounds and uses only registered gains
is best for the true gains too; otherwise :func:`best_placement` asks for the bounded pairs it
used (a generator: the caller registers them and resumes it). Exact, and it registers a
fraction of the (sub-part, occluder) pairs.

Public API: ``COLLISION_SHARE``, ``assign``, ``placement_values``, ``collide``,
``best_placement``.
"""

from __future__ import annotations

import heapq
import itertools
from collections.abc import Callable, Generator
from typing import Any

import numpy as np

from jaxpose._checks import check_array, host_values

__all__ = ["COLLISION_SHARE", "assign", "placement_values", "collide", "best_placement"]

COLLISION_SHARE = 0.5
"""Two placed sub-parts collide when more than this share of the smaller one's template pixels
land on pixels the other one's cover. Not 0: template pixels round to the image grid, and the
top faces of a tall stack lean out by their parallax over a lower neighbour; the truth's
placements on the child's-play keyframes overlap by at most 14% of the smaller sub-part."""

_FORBIDDEN = -1e18  # the value of a forbidden placement: below any gain (finite, for assign)


def assign(cost: Any) -> tuple[np.ndarray, np.ndarray]:
    """Minimum-cost assignment of rows to distinct columns (Hungarian algorithm).

    Shortest augmenting paths with dual potentials (Kuhn-Munkres in the O(n^2 m) form), one
    row at a time; each augmentation step is vectorised over the columns.

    Args:
        cost: ``(n, m)`` finite costs; ``min(n, m)`` pairs are assigned.

    Returns:
        ``(rows, cols)`` int arrays of length ``min(n, m)``, sorted by row (scipy's
        ``linear_sum_assignment`` convention), minimising ``cost[rows, cols].sum()``.
    """
    cost = host_values(check_array("cost", cost, (None, None)))
    if cost is None:
        raise ValueError("cost: expected concrete values (assign runs on the host)")
    cost = cost.astype(np.float64)
    if cost.shape[0] > cost.shape[1]:
        cols, rows = assign(cost.T)
        order = np.argsort(rows)
        return rows[order], cols[order]
    n, m = cost.shape
    u, v = np.zeros(n + 1), np.zeros(m + 1)
    owner = np.zeros(m + 1, int)  # owner[j]: 1-based row matched to column j (0: none)
    way = np.zeros(m + 1, int)
    for i in range(1, n + 1):
        owner[0], j0 = i, 0
        slack = np.full(m + 1, np.inf)
        used = np.zeros(m + 1, bool)
        while True:
            used[j0] = True
            reduced = cost[owner[j0] - 1] - u[owner[j0]] - v[1:]
            better = ~used[1:] & (reduced < slack[1:])
            slack[1:][better] = reduced[better]
            way[1:][better] = j0
            free = np.flatnonzero(~used[1:]) + 1
            j1 = free[np.argmin(slack[free])]
            delta = slack[j1]
            u[owner[used]] += delta
            v[used] -= delta
            slack[~used] -= delta
            j0 = j1
            if owner[j0] == 0:
                break
        while j0:
            j1 = way[j0]
            owner[j0] = owner[j1]
            j0 = j1
    cols = np.flatnonzero(owner[1:])
    rows = owner[1:][cols] - 1
    order = np.argsort(rows)
    return rows[order], cols[order]


def placement_values(gain: np.ndarray, energy: np.ndarray, num_segments: int) -> np.ndarray:
    """``(C, K + J + C)`` value of each sub-part at each place, measured from the bare table.

    Args:
        gain: ``(C, K + J)`` gains of the sub-parts registered from the ``K`` segment
            centroids, then the ``J`` occluder centroids.
        energy: ``(C,)`` template energies ``sum T^2``: minus the gain on the bare table.
        num_segments: ``K``.

    Returns:
        ``gain + energy`` on the segments and the (capped) occluders, then ``C`` table places
        worth 0 to every sub-part; an assignment's summed gain is its summed value minus
        ``energy.sum()``.
    """
    placed = np.concatenate([gain[:, :num_segments], np.minimum(gain[:, num_segments:], 0.0)], 1)
    return np.concatenate([placed + energy[:, None], np.zeros((len(energy), len(energy)))], 1)


def _assignment(values: np.ndarray, num_places: int) -> tuple[np.ndarray, float]:
    """``(column (C,), total)``: each sub-part's place (``-1``: the table) and the summed value
    of the best assignment of ``values`` (:func:`placement_values`)."""
    rows, cols = assign(-values)
    column = np.where(cols < num_places, cols, -1)
    return column[np.argsort(rows)], float(values[rows, cols].sum())


def collide(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether two placed sub-parts collide (:data:`COLLISION_SHARE`), from the sorted unique
    integer codes of the image pixels their templates cover."""
    shared = np.intersect1d(a, b, assume_unique=True).size
    return shared > COLLISION_SHARE * min(a.size, b.size)


def best_placement(
    gains: Callable[[], tuple[np.ndarray, np.ndarray]],
    energy: np.ndarray,
    num_segments: int,
    pixels: Callable[[int, int], np.ndarray],
) -> Generator[list[tuple[int, int]], None, tuple[np.ndarray, float]]:
    """The best collision-free placement of one hypothesis' sub-parts (module docstring).

    A generator: it yields the ``(sub-part, column)`` occluder pairs whose gains it needs, and
    expects them registered (``gains()`` then knows them) when resumed.

    Args:
        gains: returns ``(gain, known)``, ``(C, K + J)`` gains (module docstring) and whether
            each is registered; every segment gain must be.
        energy: ``(C,)`` template energies.
        num_segments: ``K``.
        pixels: ``pixels(c, column)``, the sorted unique codes of the image pixels covered by
            sub-part ``c``'s template at its registered pose from ``column``.

    Returns (as the generator's value):
        ``(column (C,), gain)``: each sub-part's column of ``gain`` (``-1``: the bare table)
        and the summed gain ``sum_c G_c``.
    """
    ticket = itertools.count()  # ties pop in insertion order
    heap: list[tuple[float, int, frozenset, np.ndarray]] = []
    seen: set[frozenset] = set()

    def solve(forbidden: frozenset) -> tuple[np.ndarray, float]:
        gain, known = gains()
        values = placement_values(np.where(known, gain, 0.0), energy, num_segments)
        for c, col in forbidden:
            values[c, col] = _FORBIDDEN
        return _assignment(values, gain.shape[1])

    def push(forbidden: frozenset) -> None:
        column, total = solve(forbidden)
        heapq.heappush(heap, (-total, next(ticket), forbidden, column))

    push(frozenset())
    while True:
        negative, _, forbidden, _ = heapq.heappop(heap)
        column, total = solve(forbidden)  # occluders registered since the push lower it
        if total < -negative:
            heapq.heappush(heap, (-total, next(ticket), forbidden, column))
            continue
        _, known = gains()
        unknown = [(c, int(col)) for c, col in enumerate(column) if col >= 0 and not known[c, col]]
        if unknown:
            yield unknown
            push(forbidden)
            continue
        placed = [c for c in range(len(column)) if column[c] >= 0]
        clash = next(
            ((a, b) for a, b in itertools.combinations(placed, 2)
             if collide(pixels(a, int(column[a])), pixels(b, int(column[b])))),
            None,
        )  # fmt: skip
        if clash is None:
            return column, total - float(np.sum(energy))
        for c in clash:
            child = forbidden | {(c, int(column[c]))}
            if child not in seen:
                seen.add(child)
                push(child)
