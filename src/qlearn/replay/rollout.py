"""The rollout buffer of an on-policy learner (PQN): the last ``num_steps`` vector steps.

Each ``add`` writes one vector step of transitions (leading axis = env) into row
``position % num_steps``; a training round takes the whole (num_steps, num_envs, ...) rollout at
once, with weight 1 everywhere and no priorities. The driver trains when the rollout is full
(the agent's ``train_now``), so each round sees ``num_steps`` fresh steps.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from qlearn.replay.bundle import Replay, keep_priorities, no_priorities


class RolloutState(NamedTuple):
    storage: Any  # pytree, each leaf (num_steps, num_envs, ...)
    position: jax.Array  # vector steps added so far, int32


def init(example_items: Any, num_steps: int) -> RolloutState:
    """An empty rollout for vector steps shaped like ``example_items`` (leading axis = env)."""
    storage = jax.tree.map(lambda x: jnp.zeros((num_steps,) + jnp.shape(x), jnp.asarray(x).dtype), example_items)
    return RolloutState(storage, jnp.zeros((), jnp.int32))


def add(state: RolloutState, items: Any, valid: Any = True) -> RolloutState:
    """Write one vector step (``valid`` must be true: a rollout has no gaps)."""
    num_steps = jax.tree.leaves(state.storage)[0].shape[0]
    row = state.position % num_steps
    storage = jax.tree.map(lambda s, x: s.at[row].set(x.astype(s.dtype)), state.storage, items)
    return RolloutState(storage, state.position + 1)


def make(example_items: Any, num_steps: int) -> Replay:
    num_envs = jax.tree.leaves(example_items)[0].shape[0]
    return Replay(
        init=lambda: init(example_items, num_steps),
        add=add,
        sample=lambda state, key, step: (state.storage, (), jnp.ones((num_steps, num_envs))),
        update_priorities=keep_priorities,
        priorities=no_priorities,
        with_priorities=keep_priorities,
        draws=1,
    )
