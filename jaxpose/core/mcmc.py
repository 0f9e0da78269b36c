"""Metropolis-Hastings chains, block-wise updates and simulated annealing (paper 002, sections 5-6).

Paper 002 fits skeleton, coarse shape and pose by a random-walk / independence Metropolis search
(section 5, "Stochastic Optimization using MCMC"): a candidate x' drawn from q(x' | x_{t-1}) is
accepted with probability (eq. 6)

    a(x_{t-1} -> x') = min{1, p(x'|r) q(x_{t-1}|x') / (p(x_{t-1}|r) q(x'|x_{t-1}))},

and simulated annealing targets the tempered density p(x|r)^(1/T_i) with a decreasing schedule
T_i. Section 5 ("Proposal Map Computation") draws from proposal maps that do not depend on the
current state (independence proposals, e.g. the bottom-up mixture of Gaussians); section 6
alternates Gaussian random-walk moves of the pose and shape blocks.

The API follows blackjax (STYLE.md section 3): ``metropolis(log_density, proposal)`` returns
``(init, step)``; ``step(key, state, temperature)`` is one Metropolis transition (one sub-step
per block when ``blocks`` is given), and the temperature is an argument so that a schedule is just
an array scanned over by ``anneal``. Batch many chains with ``jax.vmap`` over keys and states.

Positions are flat float arrays ``(D,)`` or any pytree of float arrays; internally a position is
flattened with ``jax.flatten_util.ravel_pytree`` and block indices refer to that flat vector.
Proposals act on flat (block) vectors and are any objects with

    sample(key, x_from) -> x_to                  (same shape and dtype as x_from)
    log_prob(x_to, x_from) -> log q(x_to | x_from)  (a scalar)

and optionally ``symmetric = True`` (the q-ratio of eq. 6 is then skipped) and
``check_size(n)`` (raise ValueError if the proposal cannot move a block of ``n`` numbers).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from typing import Any, ClassVar, NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jax.flatten_util import ravel_pytree
from jaxtyping import Array, ArrayLike, Bool, Float, Key, PRNGKeyArray, PyTree

from jaxpose._checks import (
    check_array,
    check_int,
    check_key,
    check_positive,
    float_dtype,
    host_values,
)

__all__ = [
    "MetropolisState",
    "MetropolisInfo",
    "Metropolis",
    "AnnealResult",
    "RandomWalk",
    "Independence",
    "random_walk",
    "independence",
    "metropolis",
    "anneal",
]


class MetropolisState(NamedTuple):
    """State of one Metropolis chain.

    Fields:
        position: current x_t, a flat ``(D,)`` array or a pytree of float arrays.
        log_density: log p(x_t | r) of the *untempered* target (up to a constant), shape ``()``.
    """

    position: PyTree[Float[Array, "*shape"]]
    log_density: Float[Array, ""]


class MetropolisInfo(NamedTuple):
    """What one ``step`` did; shape ``()`` or ``(B,)`` with one entry per block sub-step.

    Fields:
        accepted: whether the candidate x' replaced the current position.
        acceptance_probability: a(x_{t-1} -> x') of paper 002 eq. 6 for the tempered target.
    """

    accepted: Bool[Array, "*blocks"]
    acceptance_probability: Float[Array, "*blocks"]


class Metropolis(NamedTuple):
    """``(init, step)`` pair returned by ``metropolis``.

    Fields:
        init: ``init(position) -> MetropolisState``.
        step: ``step(key, state, temperature=1.0) -> (MetropolisState, MetropolisInfo)``.
    """

    init: Callable[..., MetropolisState]
    step: Callable[..., tuple[MetropolisState, MetropolisInfo]]


class AnnealResult(NamedTuple):
    """Output of ``anneal`` for one chain (leading chain axes added by ``jax.vmap``).

    Fields:
        positions: thinned trace, the position after steps ``thin, 2 thin, ...``; every leaf has
            a leading axis of length ``n_kept = n_steps // thin``.
        log_densities: untempered log p of the traced positions, shape ``(n_kept,)``.
        acceptance_rate: fraction of accepted candidates, shape ``()`` or ``(B,)`` per block.
        best_position: the position with the highest untempered log p seen (the initial one
            included): the MAP estimate argmax_x p(x | r) of paper 002 section 5.
        best_log_density: its log p, shape ``()``.
        final_state: the state after the last step, to continue the chain.
    """

    positions: PyTree[Float[Array, "n_kept ..."]]
    log_densities: Float[Array, " n_kept"]
    acceptance_rate: Float[Array, "*blocks"]
    best_position: PyTree[Float[Array, "*shape"]]
    best_log_density: Float[Array, ""]
    final_state: MetropolisState


class RandomWalk(eqx.Module):
    """Gaussian random-walk proposal q(x' | x) = N(x'; x, diag(scale^2)) (paper 002 section 6).

    ``scale`` (same units as the position) is a scalar or one standard deviation per dimension.
    Symmetric, so eq. 6 reduces to the Metropolis ratio p(x') / p(x).
    """

    scale: Float[Array, ""] | Float[Array, " dim"]
    symmetric: ClassVar[bool] = True

    def check_size(self, n: int) -> None:
        """Raise ValueError unless ``scale`` is a scalar or has shape ``(n,)``."""
        if self.scale.ndim == 1 and self.scale.shape[0] != n:
            raise ValueError(
                f"scale: expected a scalar or shape ({n},) to match a block of {n} numbers, "
                f"got shape {tuple(self.scale.shape)}"
            )

    def sample(self, key: PRNGKeyArray, x: Float[Array, " n"]) -> Float[Array, " n"]:
        """x' = x + scale * eps with eps ~ N(0, I)."""
        return x + self.scale.astype(x.dtype) * _standard_normal(key, x.shape, x.dtype)

    def log_prob(self, x_to: Float[Array, " n"], x_from: Float[Array, " n"]) -> Float[Array, ""]:
        """log N(x_to; x_from, diag(scale^2))."""
        scale = jnp.broadcast_to(self.scale.astype(x_to.dtype), x_to.shape)
        z = (x_to - x_from) / scale
        return jnp.sum(-0.5 * z * z - jnp.log(scale) - 0.5 * jnp.log(2.0 * jnp.pi))


class Independence(eqx.Module):
    """State-independent proposal q(x' | x) = q(x') (paper 002 section 5, "Proposal Map").

    ``sample_fn(key) -> x'`` draws one flat block vector and ``log_prob_fn(x) -> log q(x)`` is its
    log density (a scalar). Both may be any callables, e.g. the bound ``sample`` / ``log_prob``
    methods of a Gaussian mixture predicted bottom-up.
    """

    sample_fn: Callable[[PRNGKeyArray], Array]
    log_prob_fn: Callable[[Array], Array]
    symmetric: ClassVar[bool] = False

    # Outputs are the user's callables'; ``metropolis``'s init checks their shapes (ValueError).
    def sample(self, key: PRNGKeyArray, x: Float[Array, " n"]) -> Array:
        """x' ~ q(.) of shape ``(n,)``, ignoring the current x."""
        del x
        return self.sample_fn(key)

    def log_prob(self, x_to: Float[Array, " n"], x_from: Float[Array, " n"]) -> Array:
        """log q(x_to) of shape ``()``, whatever x_from."""
        del x_from
        return jnp.asarray(self.log_prob_fn(x_to), x_to.dtype)


def random_walk(scale: ArrayLike) -> RandomWalk:
    """Gaussian random-walk proposal with standard deviation ``scale`` (scalar or ``(D,)``).

    Raises:
        ValueError: if ``scale`` is not a scalar or 1-D, or has a non-positive or non-finite entry.
    """
    scale = check_array("scale", scale, positive=True)
    if scale.ndim > 1:
        raise ValueError(f"scale: expected a scalar or shape (D,), got shape {tuple(scale.shape)}")
    return RandomWalk(scale)


def independence(sample_fn: Callable, log_prob_fn: Callable) -> Independence:
    """Independence proposal from ``sample_fn(key) -> x`` and ``log_prob_fn(x) -> log q(x)``.

    Raises:
        ValueError: if either argument is not callable.
    """
    for name, fn in (("sample_fn", sample_fn), ("log_prob_fn", log_prob_fn)):
        if not callable(fn):
            raise ValueError(f"{name}: expected a callable, got {type(fn).__name__}")
    return Independence(sample_fn, log_prob_fn)


def _check_proposal(name: str, proposal: Any) -> None:
    for method in ("sample", "log_prob"):
        if not callable(getattr(proposal, method, None)):
            raise ValueError(
                f"{name}: expected a proposal with sample(key, x) and log_prob(x_to, x_from) "
                f"(e.g. random_walk(scale) or independence(...)), got {type(proposal).__name__}"
            )


def _check_blocks(proposal: Any, blocks: Sequence[Sequence[int]] | None):
    """Validate the proposal(s) and blocks; returns (proposals, index arrays or (None,))."""
    if blocks is None:
        _check_proposal("proposal", proposal)
        return (proposal,), (None,)
    if isinstance(blocks, (str, bytes)) or not isinstance(blocks, Sequence) or not blocks:
        raise ValueError("blocks: expected a non-empty sequence of index groups")
    if not isinstance(proposal, Sequence) or len(proposal) != len(blocks):
        raise ValueError(
            f"proposal: expected one proposal per block ({len(blocks)}), "
            f"got {type(proposal).__name__}"
            + (f" of length {len(proposal)}" if isinstance(proposal, Sequence) else "")
        )
    indices, seen = [], set()
    for b, block in enumerate(blocks):
        idx = np.asarray(block)
        if idx.ndim != 1 or idx.size == 0 or idx.dtype.kind not in "iu":
            raise ValueError(f"blocks[{b}]: expected a non-empty 1-D group of integer indices")
        if np.any(idx < 0):
            raise ValueError(f"blocks[{b}]: indices must be >= 0, got {idx.tolist()}")
        overlap = seen.intersection(idx.tolist())
        if overlap or len(set(idx.tolist())) != idx.size:
            raise ValueError(
                f"blocks[{b}]: index groups must not overlap or repeat, "
                f"{sorted(overlap) or idx.tolist()} already used"
            )
        seen.update(idx.tolist())
        _check_proposal(f"proposal[{b}]", proposal[b])
        indices.append(idx)
    return tuple(proposal), tuple(indices)


def _flat_size(position: PyTree) -> int:
    return sum(int(np.prod(jnp.shape(leaf))) for leaf in jax.tree.leaves(position))


def _check_position(name: str, position: PyTree) -> PyTree:
    leaves, treedef = jax.tree.flatten(position)
    if not leaves:
        raise ValueError(f"{name}: expected an array or a pytree of arrays, got no leaves")
    leaves = [check_array(name, leaf) for leaf in leaves]
    # strong dtypes, so that e.g. jnp.full(3, 1.0) does not compile a second kernel
    return jax.tree.unflatten(treedef, [jnp.asarray(leaf, leaf.dtype) for leaf in leaves])


def _words(key: PRNGKeyArray, n: int) -> Array:
    """``n`` fresh uint32 words of ``key``'s generator, as counter-mode key data of a split.

    With threefry in its partitionable mode (JAX's default) ``jax.random.bits`` xors the two
    32-bit outputs of each hash into one word, whereas ``jax.random.split`` keeps both as key
    data: drawing through ``split`` halves the hashes per word (timings: the ``mcmc``
    benchmark). The words are taken component by component (``key_data(...).T``): the
    interleaved order makes XLA:CPU recompute the hash per consumer.
    """
    words_per_key = jax.random.key_data(key).shape[-1]
    data = jax.random.key_data(jax.random.split(key, -(-n // words_per_key)))
    return data.T.reshape(-1)[:n]


def _move_keys_and_uniforms(
    key: PRNGKeyArray, n: int
) -> tuple[Key[Array, " n"], Float[Array, " n"]]:
    """``n`` proposal keys and ``n`` acceptance uniforms in [0, 1) from one split of ``key``.

    Each sub-step takes one key's worth of fresh words (``_words``) as its proposal key and one
    more word as its uniform (24-bit grid), so a step costs one hash call besides the
    proposal's own draws instead of two (split, then uniform).
    """
    impl = jax.random.key_impl(key)
    words = jax.random.key_data(key).shape[-1]
    bits = _words(key, n * (words + 1)).reshape(words + 1, n).T
    keys = jax.random.wrap_key_data(bits[:, :words], impl=impl)
    uniforms = (bits[:, words] >> 8).astype(jnp.float32) * (1.0 / (1 << 24))
    return keys, uniforms


def _standard_normal(key: PRNGKeyArray, shape: tuple[int, ...], dtype) -> Array:
    """N(0, 1) draws of ``shape`` by the inverse CDF, as ``jax.random.normal``, from ``_words``.

    float32 only: a uniform u in (-1, 1) from the 23 mantissa bits of a word, then
    sqrt(2) erfinv(u), the transform of ``jax.random.normal``, on half as many hashes. Other
    dtypes use ``jax.random.normal``.
    """
    if jnp.dtype(dtype) != jnp.float32:
        return jax.random.normal(key, shape, dtype)
    words = _words(key, math.prod(shape)).reshape(shape)
    unit = lax.bitcast_convert_type((words >> 9) | jnp.uint32(0x3F800000), jnp.float32) - 1.0
    lo = np.nextafter(np.float32(-1.0), np.float32(0.0))
    return np.float32(np.sqrt(2.0)) * lax.erf_inv(jnp.maximum(lo, unit * (1.0 - lo) + lo))


def _substep(log_density, unravel, proposal, idx, key, uniform, flat, log_p, temperature):
    """One Metropolis-Hastings sub-step on the block ``idx`` of ``flat`` (paper 002 eq. 6).

    Log acceptance ratio for the tempered target p^(1/T):
    (log p(x') - log p(x)) / T + log q(x | x') - log q(x' | x); NaN counts as a rejection.
    The candidate is accepted when log(uniform) < that ratio.
    """
    x = flat if idx is None else flat[idx]
    x_new = proposal.sample(key, x)
    flat_new = x_new if idx is None else flat.at[idx].set(x_new)
    log_p_new = jnp.asarray(log_density(unravel(flat_new)), log_p.dtype)
    log_ratio = (log_p_new - log_p) / temperature
    if not getattr(proposal, "symmetric", False):
        log_ratio = log_ratio + proposal.log_prob(x, x_new) - proposal.log_prob(x_new, x)
    log_ratio = jnp.where(jnp.isnan(log_ratio), -jnp.inf, log_ratio)
    accepted = jnp.log(uniform).astype(log_p.dtype) < log_ratio
    return (
        jnp.where(accepted, flat_new, flat),
        jnp.where(accepted, log_p_new, log_p),
        accepted,
        jnp.exp(jnp.minimum(log_ratio, 0.0)),
    )


def metropolis(
    log_density: Callable[[PyTree], Array],
    proposal: Any,
    blocks: Sequence[Sequence[int]] | None = None,
) -> Metropolis:
    """Build a (block-wise) Metropolis-Hastings sampler for ``log_density`` (paper 002 eq. 6).

    Args:
        log_density: ``log_density(position) -> scalar``, the untempered log p(x | r) up to a
            constant (``-inf`` outside the support). Must be traceable by JAX.
        proposal: a proposal (``random_walk``, ``independence`` or any object with ``sample`` and
            ``log_prob``); with ``blocks``, a sequence of proposals, one per block.
        blocks: optional index groups into the flattened position, e.g. ``((0, 1, 2), (3, 4))``
            for skeleton then shape. Each ``step`` then runs one Metropolis sub-step per block, in
            order, each moving only its block with its own proposal (Gibbs-style alternation of
            paper 002 section 6). Indices not in any block stay fixed.

    Returns:
        ``Metropolis(init, step)`` with ``init(position) -> MetropolisState`` and
        ``step(key, state, temperature=1.0) -> (MetropolisState, MetropolisInfo)``; ``step``
        targets p(x)^(1/temperature). Both are jit-compiled; vmap them over chains.

    Raises:
        ValueError: malformed proposals, blocks that are empty, negative, overlapping or (at
            ``init`` / ``step``) out of range, non-positive temperatures, NaN positions.
    """
    if not callable(log_density):
        raise ValueError(f"log_density: expected a callable, got {type(log_density).__name__}")
    proposals, indices = _check_blocks(proposal, blocks)
    block_mode = blocks is not None
    max_index = max(int(idx.max()) for idx in indices) if block_mode else -1

    def check_range(position: PyTree) -> int:
        size = _flat_size(position)
        if max_index >= size:
            raise ValueError(
                f"blocks: index {max_index} is out of range for a position of {size} numbers"
            )
        return size

    @functools.cache  # one abstract trace of each proposal per block size
    def check_proposals(size: int) -> None:
        for b, (prop, idx) in enumerate(zip(proposals, indices, strict=True)):
            if hasattr(prop, "check_size"):
                prop.check_size(size if idx is None else idx.size)
            name = "proposal" if idx is None else f"proposal[{b}]"
            x = jax.ShapeDtypeStruct((size if idx is None else idx.size,), float_dtype())
            for method, fn, args, want in (
                ("sample(key, x)", prop.sample, (jax.random.key(0), x), x.shape),
                ("log_prob(x_to, x_from)", prop.log_prob, (x, x), ()),
            ):
                out = jax.eval_shape(fn, *args)
                if getattr(out, "shape", None) != want:
                    raise ValueError(
                        f"{name}: {method} must return shape {want}, "
                        f"got {getattr(out, 'shape', type(out).__name__)}"
                    )

    @jax.jit
    def init_kernel(position: PyTree) -> MetropolisState:
        log_p = log_density(position)
        if jnp.shape(log_p) != ():  # raised while tracing, before anything is compiled
            raise ValueError(f"log_density: expected a scalar output, got shape {jnp.shape(log_p)}")
        return MetropolisState(position, jnp.asarray(log_p, float_dtype()))

    @jax.jit
    def step_kernel(
        key: PRNGKeyArray, state: MetropolisState, temperature: Float[Array, ""]
    ) -> tuple[MetropolisState, MetropolisInfo]:
        flat, unravel = ravel_pytree(state.position)
        log_p = state.log_density
        temperature = temperature.astype(log_p.dtype)
        keys, uniforms = _move_keys_and_uniforms(key, len(proposals))
        accepted, probs = [], []
        for b, (prop, idx) in enumerate(zip(proposals, indices, strict=True)):
            flat, log_p, acc, prob = _substep(
                log_density, unravel, prop, idx, keys[b], uniforms[b], flat, log_p, temperature
            )
            accepted.append(acc)
            probs.append(prob)
        if block_mode:
            info = MetropolisInfo(jnp.stack(accepted), jnp.stack(probs))
        else:
            info = MetropolisInfo(accepted[0], probs[0])
        return MetropolisState(unravel(flat), log_p), info

    def init(position: PyTree) -> MetropolisState:
        """Start a chain at ``position`` (flat ``(D,)`` array or pytree; finite floats)."""
        position = _check_position("position", position)
        check_proposals(check_range(position))
        state = init_kernel(position)
        log_p = host_values(state.log_density)
        if log_p is not None and np.isnan(log_p):
            raise ValueError("position: log_density(position) is NaN")
        return state

    def step(
        key: PRNGKeyArray,
        state: MetropolisState,
        temperature: ArrayLike = 1.0,
    ) -> tuple[MetropolisState, MetropolisInfo]:
        """One transition at ``temperature`` > 0 (one sub-step per block), paper 002 eq. 6."""
        check_key("key", key)
        if not isinstance(state, MetropolisState):
            raise ValueError(f"state: expected a MetropolisState, got {type(state).__name__}")
        check_range(state.position)
        check_positive("temperature", temperature)
        return step_kernel(key, state, jnp.asarray(temperature, float_dtype()))

    return Metropolis(init, step)


class _Carry(NamedTuple):
    state: MetropolisState
    best_position: PyTree
    best_log_density: Array
    n_accepted: Array


@functools.partial(jax.jit, static_argnames=("step", "thin"))
def _anneal_kernel(step, thin, key, state, temperatures):
    n_steps = temperatures.shape[0]
    n_kept = n_steps // thin
    keys = jax.random.split(key, n_steps)
    info = jax.eval_shape(step, keys[0], state, temperatures[0])[1]
    carry = _Carry(
        state, state.position, state.log_density, jnp.zeros(info.accepted.shape, jnp.int32)
    )

    def one_step(carry: _Carry, key_temperature) -> tuple[_Carry, None]:
        key, temperature = key_temperature
        new_state, new_info = step(key, carry.state, temperature)
        better = new_state.log_density > carry.best_log_density
        best = jax.tree.map(
            lambda new, old: jnp.where(better, new, old), new_state.position, carry.best_position
        )
        return _Carry(
            new_state,
            best,
            jnp.where(better, new_state.log_density, carry.best_log_density),
            carry.n_accepted + new_info.accepted.astype(jnp.int32),
        ), None

    def advance(carry: _Carry, keys_temperatures) -> _Carry:
        return lax.scan(one_step, carry, keys_temperatures)[0]

    def advance_and_record(carry: _Carry, keys_temperatures):
        carry = advance(carry, keys_temperatures)
        return carry, (carry.state.position, carry.state.log_density)

    split = n_kept * thin
    head = jax.tree.map(
        lambda a: a[:split].reshape(n_kept, thin, *a.shape[1:]), (keys, temperatures)
    )
    carry, (positions, log_densities) = lax.scan(advance_and_record, carry, head)
    if split < n_steps:
        carry = advance(carry, (keys[split:], temperatures[split:]))
    return AnnealResult(
        positions=positions,
        log_densities=log_densities,
        acceptance_rate=carry.n_accepted.astype(temperatures.dtype) / n_steps,
        best_position=carry.best_position,
        best_log_density=carry.best_log_density,
        final_state=carry.state,
    )


def anneal(
    key: PRNGKeyArray,
    step: Callable[..., tuple[MetropolisState, MetropolisInfo]],
    init_state: MetropolisState,
    temperatures: ArrayLike,  # (n_steps,), checked by check_array (ValueError)
    *,
    thin: int | np.integer = 1,
) -> AnnealResult:
    """Run one chain through a temperature schedule with ``lax.scan`` (paper 002 section 5).

    Step i targets p(x | r)^(1 / temperatures[i]) (simulated annealing with a user schedule;
    all ones is plain MCMC on p). The best untempered state seen is the MAP estimate.

    Args:
        key: PRNG key; the run is a deterministic function of it.
        step: the ``step`` of ``metropolis`` (any ``step(key, state, temperature)`` with the
            same outputs works). Reuse the same function object to reuse the compiled scan.
        init_state: ``MetropolisState`` to start from (e.g. ``init(position)``).
        temperatures: ``(n_steps,)`` positive temperatures.
        thin: keep every ``thin``-th position in the trace (``1 <= thin <= n_steps``).

    Returns:
        ``AnnealResult``. For many chains, ``jax.vmap`` over ``key`` and ``init_state``.

    Raises:
        ValueError: non-positive or non-finite temperatures, ``thin`` out of range, NaN positions.
    """
    key = check_key("key", key)
    if not callable(step):
        raise ValueError(f"step: expected a callable, got {type(step).__name__}")
    if not isinstance(init_state, MetropolisState):
        raise ValueError(f"init_state: expected a MetropolisState, got {type(init_state).__name__}")
    init_state = MetropolisState(
        _check_position("init_state.position", init_state.position),
        jnp.asarray(init_state.log_density, float_dtype()),
    )
    temperatures = check_array("temperatures", temperatures, (None,), positive=True)
    thin = check_int("thin", thin, minimum=1)
    if thin > temperatures.shape[0]:
        raise ValueError(
            f"thin: expected at most the number of steps ({temperatures.shape[0]}), got {thin}"
        )
    return _anneal_kernel(step, thin, key, init_state, temperatures)
