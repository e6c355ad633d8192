"""A uniform replay buffer: a ring of fixed capacity over any pytree of items.

Pure functions over :class:`UniformState`; every function jits and vmaps. ``add`` inserts a
batch of items (one per parallel env) at once; when the ring is full the oldest items are
overwritten (wrap-around). Sampling is uniform with replacement over the items stored so far.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from qlearn.errors import check_range
from qlearn.replay.bundle import Replay, keep_priorities, no_priorities


class UniformState(NamedTuple):
    storage: Any  # pytree, each leaf (capacity, ...)
    position: jax.Array  # next slot to write, int32
    size: jax.Array  # items stored, int32 (≤ capacity)


def init(example_item: Any, capacity: int) -> UniformState:
    """An empty buffer for items shaped like ``example_item`` (one unbatched item)."""
    capacity = check_range("buffer_size", capacity, 1, integer=True)
    storage = jax.tree.map(lambda x: jnp.zeros((capacity,) + jnp.shape(x), jnp.asarray(x).dtype), example_item)
    return UniformState(storage, jnp.zeros((), jnp.int32), jnp.zeros((), jnp.int32))


def capacity_of(state: UniformState) -> int:
    return jax.tree.leaves(state.storage)[0].shape[0]


def write_indices(state: UniformState, batch: int) -> jax.Array:
    """The slots the next ``add`` of ``batch`` items writes to (wrapping around)."""
    return (state.position + jnp.arange(batch, dtype=jnp.int32)) % capacity_of(state)


def add(state: UniformState, items: Any, valid: Any = True) -> UniformState:
    """Insert a batch of items (leading axis = batch); batch must not exceed the capacity.

    ``valid`` = False makes this a no-op without a ``lax.cond`` (which would copy the whole
    storage): the slots are rewritten with their old contents and the position stays.
    """
    batch = jax.tree.leaves(items)[0].shape[0]
    capacity = capacity_of(state)
    idx = write_indices(state, batch)
    valid = jnp.asarray(valid, bool)
    storage = jax.tree.map(
        lambda s, x: s.at[idx].set(jnp.where(valid, x.astype(s.dtype), s[idx])), state.storage, items
    )
    n = batch * valid.astype(jnp.int32)
    return UniformState(
        storage,
        ((state.position + n) % capacity).astype(jnp.int32),
        jnp.minimum(state.size + n, capacity).astype(jnp.int32),
    )


def can_sample(state: UniformState, batch_size: int) -> jax.Array:
    """True once the buffer holds at least ``batch_size`` items."""
    return state.size >= batch_size


def sample_indices(state: UniformState, key: jax.Array, shape: int | tuple[int, ...]) -> jax.Array:
    """Slot indices drawn uniformly with replacement from the filled part, of shape ``shape``.

    Drawing a whole training round's indices at once (shape (gradient_steps, batch_size)) costs
    one random-bits kernel instead of one per gradient step; the buffer does not change within
    a round, so the draws have the same distribution."""
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    return jax.random.randint(key, shape, 0, jnp.maximum(state.size, 1))


def gather(state: UniformState, idx: jax.Array) -> Any:
    """The items in slots ``idx`` (any index shape)."""
    return jax.tree.map(lambda s: s[idx], state.storage)


def sample(state: UniformState, key: jax.Array, batch_size: int) -> tuple[Any, jax.Array]:
    """``batch_size`` items drawn uniformly with replacement, and their slot indices."""
    idx = sample_indices(state, key, batch_size)
    return gather(state, idx), idx


def make(example_item: Any, capacity: int, round_shape: tuple[int, int]) -> Replay:
    """The uniform buffer as a :class:`~qlearn.replay.bundle.Replay`: one draw per training round
    of ``round_shape`` = (gradient steps, batch size) items, all with weight 1."""
    capacity = check_range("buffer_size", capacity, 1, integer=True)

    def sample_round(state, key, step):
        idx = sample_indices(state, key, round_shape)
        return gather(state, idx), idx, jnp.ones(round_shape)

    return Replay(
        init=lambda: init(example_item, capacity),
        add=add,
        sample=sample_round,
        update_priorities=keep_priorities,
        priorities=no_priorities,
        with_priorities=keep_priorities,
        draws=1,
    )
