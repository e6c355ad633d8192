"""Proportional prioritized replay (Schaul, Quan, Antonoglou & Silver 2016) on a sum tree.

P(i) = p_i^α / Σ_k p_k^α with p_i = |δ_i| + ε. New items get the largest priority seen so far,
so each is replayed at least once soon. Sampling is stratified: the total mass is cut into
``batch_size`` equal segments and one point is drawn in each, then found by descending the
tree (O(log N) per sample). Importance weights w_i = (N·P(i))^-β, normalised by the largest
weight in the batch, correct the bias; the caller anneals β from β₀ to 1.

The sum tree is one array of length 2·L (L = capacity rounded up to a power of two): node k
has children 2k and 2k+1, the root is node 1 and leaf i is node L + i. Unused leaves hold 0.
All functions are pure and jittable.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from qlearn.core.losses import importance_weights
from qlearn.replay import uniform
from qlearn.replay.bundle import Replay


class PrioritizedState(NamedTuple):
    storage: Any  # pytree, each leaf (capacity, ...)
    position: jax.Array
    size: jax.Array
    tree: jax.Array  # (2L,) float32 sum tree of p_i^α
    max_priority: jax.Array  # largest p_i seen (before the exponent α)


def _leaves(capacity: int) -> int:
    return 1 << max(0, (capacity - 1).bit_length())


def init(example_item: Any, capacity: int) -> PrioritizedState:
    base = uniform.init(example_item, capacity)
    tree = jnp.zeros((2 * _leaves(capacity),), jnp.float32)
    return PrioritizedState(base.storage, base.position, base.size, tree, jnp.ones((), jnp.float32))


def _as_uniform(state: PrioritizedState) -> uniform.UniformState:
    return uniform.UniformState(state.storage, state.position, state.size)


def total_priority(state: PrioritizedState) -> jax.Array:
    return state.tree[1]


def _set_leaves(tree: jax.Array, idx: jax.Array, values: jax.Array) -> jax.Array:
    """Set leaf values and recompute every ancestor from its two children."""
    num_leaves = tree.shape[0] // 2
    node = idx + num_leaves
    tree = tree.at[node].set(values)
    for _ in range(num_leaves.bit_length() - 1):
        node = node // 2
        tree = tree.at[node].set(tree[2 * node] + tree[2 * node + 1])
    return tree


def add(state: PrioritizedState, items: Any, alpha: float, valid: Any = True) -> PrioritizedState:
    """Insert a batch of items with the maximal priority seen so far (``valid`` as uniform.add)."""
    batch = jax.tree.leaves(items)[0].shape[0]
    idx = uniform.write_indices(_as_uniform(state), batch)
    base = uniform.add(_as_uniform(state), items, valid)
    num_leaves = state.tree.shape[0] // 2
    values = jnp.where(valid, state.max_priority**alpha, state.tree[idx + num_leaves]).astype(jnp.float32)
    tree = _set_leaves(state.tree, idx, values)
    return PrioritizedState(base.storage, base.position, base.size, tree, state.max_priority)


def can_sample(state: PrioritizedState, batch_size: int) -> jax.Array:
    return state.size >= batch_size


def find_leaves(tree: jax.Array, mass: jax.Array) -> jax.Array:
    """For each point in [0, total), the leaf whose cumulative-mass interval contains it."""
    num_leaves = tree.shape[0] // 2
    node = jnp.ones(mass.shape, jnp.int32)
    for _ in range(num_leaves.bit_length() - 1):
        left = 2 * node
        left_mass = tree[left]
        go_right = mass >= left_mass
        mass = jnp.where(go_right, mass - left_mass, mass)
        node = jnp.where(go_right, left + 1, left)
    return node - num_leaves


def sample(
    state: PrioritizedState, key: jax.Array, batch_size: int, beta: jax.Array
) -> tuple[Any, jax.Array, jax.Array]:
    """Stratified proportional sample: ``(items, indices, importance_weights)``."""
    total = total_priority(state)
    u = jax.random.uniform(key, (batch_size,))
    mass = (jnp.arange(batch_size) + u) / batch_size * total
    idx = find_leaves(state.tree, mass)
    idx = jnp.clip(idx, 0, jnp.maximum(state.size - 1, 0))  # float round-off past the last item
    num_leaves = state.tree.shape[0] // 2
    leaf = state.tree[idx + num_leaves]
    # A zero-mass leaf can only be hit by round-off; give it the smallest positive weight.
    probs = jnp.maximum(leaf, 1e-12) / jnp.maximum(total, 1e-12)
    weights = importance_weights(probs, state.size.astype(jnp.float32), beta)
    return jax.tree.map(lambda s: s[idx], state.storage), idx, weights


def update_priorities(
    state: PrioritizedState, indices: jax.Array, td_errors: jax.Array, alpha: float, eps: float = 1e-6
) -> PrioritizedState:
    """Set p_i = |δ_i| + ε for the sampled items (for a duplicate index one of its values wins)
    and track the max."""
    p = jnp.abs(td_errors).astype(jnp.float32) + eps
    tree = _set_leaves(state.tree, indices, p**alpha)
    return state._replace(tree=tree, max_priority=jnp.maximum(state.max_priority, jnp.max(p)))


def make(example_item: Any, capacity: int, batch_size: int, gradient_steps: int, alpha: float,
         beta: Callable[[jax.Array], jax.Array], eps: float) -> Replay:
    """The prioritized buffer as a :class:`~qlearn.replay.bundle.Replay`: one draw of
    ``batch_size`` per gradient step (``gradient_steps`` per round), β = ``beta(step)`` at the
    vector step of the round, new items at the largest priority so far."""

    def sample_batch(state, key, step):
        return sample(state, key, batch_size, beta(step))

    return Replay(
        init=lambda: init(example_item, capacity),
        add=lambda state, items, valid: add(state, items, alpha, valid),
        sample=sample_batch,
        update_priorities=lambda state, idx, td: update_priorities(state, idx, td, alpha, eps),
        priorities=lambda state: (state.tree, state.max_priority),
        with_priorities=lambda state, p: state._replace(tree=p[0], max_priority=p[1]),
        draws=gradient_steps,
    )
