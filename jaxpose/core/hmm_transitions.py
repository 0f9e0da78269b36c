"""Transition models for :mod:`jaxpose.core.hmm`: sparse in-neighbour lists and estimation.

:class:`SparseTransitions` stores a large sparse transition matrix as the list of possible
predecessors of every state, so that a max-sum step costs O(S B) instead of O(S^2).
:func:`estimate_transitions` builds initial and transition log-probabilities from labelled
state sequences, as paper 003 sec. 5.3.1 does ("the empirical distribution of the training
set"), with add-one or the paper's empty-state smoothing (sec. 5.3.2). Everything is in log
space; ``-inf`` marks an impossible move.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, ArrayLike, Float, Int

from jaxpose._checks import check_array, check_choice, check_int, host_values
from jaxpose.core._hmm_checks import check_lengths, check_log

__all__ = ["SMOOTHINGS", "SparseTransitions", "TransitionEstimate", "estimate_transitions"]

SMOOTHINGS = ("none", "add_one", "empty_state")


class SparseTransitions(NamedTuple):
    """A transition matrix stored as in-neighbour lists, for large sparse state spaces.

    A step costs O(S B) instead of O(S^2). Each row lists, in increasing source order, the
    possible predecessors of one destination state; unused slots have ``log_prob = -inf`` (and
    any valid index as predecessor).

    Attributes:
        predecessors: ``(S, B) int32``; ``predecessors[j, b]`` is a possible source of state j.
        log_prob: ``(S, B)``; ``log_prob[j, b]`` = log p(s_t = j | s_{t-1} = predecessors[j, b]).
    """

    predecessors: Int[Array, "S B"]
    log_prob: Float[Array, "S B"]

    @classmethod
    def from_dense(
        cls, log_transition: ArrayLike, max_in_degree: int | np.integer | None = None
    ) -> SparseTransitions:
        """Build the in-neighbour lists of a dense ``(S, S)`` log transition matrix.

        Args:
            log_transition: ``(S, S)``, row = from, column = to; ``-inf`` = impossible move.
            max_in_degree: B, the number of slots per state; default the largest number of
                finite entries in a column (at least 1). Must not be smaller than that.

        B depends on the values, so this runs on concrete arrays (not inside ``jax.jit``).

        Raises:
            ValueError: on a bad matrix or a too small ``max_in_degree``.
        """
        log_a = np.asarray(check_log("log_transition", log_transition, ("S", "S"), {}))
        possible = np.isfinite(log_a.T)  # (to, from)
        needed = max(int(possible.sum(axis=1).max()), 1)
        if max_in_degree is None:
            max_in_degree = needed
        elif check_int("max_in_degree", max_in_degree, minimum=1) < needed:
            raise ValueError(
                f"max_in_degree: expected >= {needed} (the largest in-degree), got {max_in_degree}"
            )
        # stable sort puts each destination's possible sources first, in increasing order
        order = np.argsort(~possible, axis=1, kind="stable")[:, :max_in_degree]
        log_prob = np.take_along_axis(log_a.T, order, axis=1)
        return cls(jnp.asarray(order, dtype=jnp.int32), jnp.asarray(log_prob))

    def to_dense(self) -> Float[Array, "S S"]:
        """The dense ``(S, S)`` log transition matrix (row = from), ``-inf`` where absent."""
        return _to_dense(self.predecessors, self.log_prob)


@jax.jit
def _to_dense(
    predecessors: Int[Array, "S B"], log_prob: Float[Array, "S B"]
) -> Float[Array, "S S"]:
    num_states = predecessors.shape[0]
    dest = jnp.broadcast_to(jnp.arange(num_states)[:, None], predecessors.shape)
    dense = jnp.full((num_states, num_states), -jnp.inf, log_prob.dtype)
    return dense.at[predecessors, dest].max(log_prob)


class TransitionEstimate(NamedTuple):
    """Result of :func:`estimate_transitions` (paper 003 sec. 5.3.1-5.3.2).

    Attributes:
        log_initial: ``(S,)`` log of the normalised initial counts.
        log_transition: ``(S, S)`` log of the row-normalised transition counts (row = from);
            ``-inf`` where the (smoothed) count is zero. A row with no counts at all (a state
            never left in the data) becomes absorbing: log 1 = 0 on its diagonal, ``-inf``
            elsewhere, so the matrix stays stochastic without inventing moves.
        initial_counts: ``(S,)`` smoothed counts of s_1.
        transition_counts: ``(S, S)`` smoothed counts of (s_t, s_{t+1}) pairs.
    """

    log_initial: Float[Array, " S"]
    log_transition: Float[Array, "S S"]
    initial_counts: Float[Array, " S"]
    transition_counts: Float[Array, "S S"]


@partial(jax.jit, static_argnames=("num_states", "smoothing"))
def _estimate(
    states: Int[Array, "N T"],
    lengths: Int[Array, " N"],
    empty_state: Int[Array, ""],
    num_states: int,
    smoothing: str,
) -> TransitionEstimate:
    valid = jnp.arange(states.shape[1]) < lengths[:, None]
    states = jnp.where(valid, states, 0)  # padding may hold anything
    pair_valid = valid[:, 1:].astype(float)
    dtype = pair_valid.dtype
    counts = jnp.zeros((num_states, num_states), dtype)
    counts = counts.at[states[:, :-1], states[:, 1:]].add(pair_valid)
    initial = jnp.zeros(num_states, dtype).at[states[:, 0]].add(1.0)
    if smoothing == "add_one":
        counts, initial = counts + 1.0, initial + 1.0
    elif smoothing == "empty_state":  # every move into and every move out of the empty state
        counts = counts.at[:, empty_state].add(1.0).at[empty_state, :].add(1.0)
    totals = counts.sum(axis=1, keepdims=True)
    absorbing = jnp.eye(num_states, dtype=dtype)
    probs = jnp.where(totals > 0, counts / jnp.where(totals > 0, totals, 1.0), absorbing)
    return TransitionEstimate(jnp.log(initial / initial.sum()), jnp.log(probs), initial, counts)


def estimate_transitions(
    sequences: Sequence | ArrayLike,
    num_states: int | np.integer,
    *,
    lengths: ArrayLike | None = None,
    smoothing: str = "none",
    empty_state: int | np.integer = 0,
) -> TransitionEstimate:
    """Empirical initial and transition log-probabilities from labelled state sequences.

    Paper 003 sec. 5.3.1 estimates the transition distribution "using the empirical
    distribution of the training set"; sec. 5.3.2 smooths it for the child's-play data.

    Args:
        sequences: a list of 1-D integer state sequences (each of length >= 1), or a padded
            ``(N, T)`` integer array together with ``lengths``.
        num_states: S; labels must lie in [0, S).
        lengths: ``(N,)`` valid lengths in [1, T] for a padded array (default all T); entries
            past a length are ignored (any value).
        smoothing: ``"none"`` (raw counts), ``"add_one"`` (one extra count on every (from, to)
            pair and every initial state) or ``"empty_state"`` (the paper's variant: one extra
            count on every transition leading into ``empty_state`` and one on every transition
            leading out of it, so the empty -> empty move gets two; initial counts raw).
        empty_state: index of the empty assembly state, used by ``"empty_state"``.

    Returns:
        A :class:`TransitionEstimate` (float32 by default; see it for rows without counts).

    Raises:
        ValueError: naming the argument, on ragged/non-integer input, labels out of range,
            lengths outside [1, T], unknown smoothing or a bad ``num_states``/``empty_state``.
    """
    num_states = check_int("num_states", num_states, minimum=1)
    check_choice("smoothing", smoothing, SMOOTHINGS)
    empty_state = check_int("empty_state", empty_state, minimum=0)
    if empty_state >= num_states:
        raise ValueError(f"empty_state: expected an index in [0, {num_states}), got {empty_state}")
    if isinstance(sequences, list | tuple):
        if lengths is not None:
            raise ValueError("lengths: only used with a padded array, not a list of sequences")
        if len(sequences) == 0:
            raise ValueError("sequences: expected at least one sequence")
        rows = [
            np.asarray(check_array(f"sequences[{i}]", s, (None,), dtype="int"))
            for i, s in enumerate(sequences)
        ]
        lengths = np.array([len(r) for r in rows])
        states = np.zeros((len(rows), lengths.max()), dtype=np.int32)
        for row, seq in zip(states, rows, strict=True):
            row[: len(seq)] = seq
    else:
        states = check_array("sequences", sequences, (None, None), dtype="int")
    dims = {"N": states.shape[0], "T": states.shape[1]}
    lengths = check_lengths("lengths", lengths, ("N",), dims)
    states = jnp.asarray(states, dtype=jnp.int32)

    labels, valid_lengths = host_values(states), host_values(lengths)
    if labels is not None and valid_lengths is not None:
        valid = np.arange(labels.shape[1]) < valid_lengths[:, None]
        if np.any(valid & ((labels < 0) | (labels >= num_states))):
            raise ValueError(f"sequences: expected state labels in [0, {num_states})")
    return _estimate(
        states, lengths, jnp.asarray(empty_state), num_states=num_states, smoothing=smoothing
    )
