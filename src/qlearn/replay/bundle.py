"""The replay bundle the deep drivers use: one buffer's pure functions, with its settings bound.

A deep agent names the buffer it learns from as a :class:`Replay` (``uniform.make``,
``prioritized.make``, ``rollout.make``); the drivers keep the buffer's state outside the actor
and the learner and compose them (``qlearn.train.deep.step``): the actor's items go to ``add``,
and in a training round ``sample`` gives a batch, its indices and importance weights, the
learner's TD errors go back to ``update_priorities``.

A round makes ``draws`` calls to ``sample``. Uniform replay makes one: the buffer does not change
within a round, so all its ``(gradient_steps, batch_size)`` indices are drawn at once and the
learner gets them as one stack of minibatches (and can run its target net once over all of
them). Prioritized replay makes one per gradient step, since each step's TD errors change the
priorities the next one samples from. ``priorities`` / ``with_priorities`` split off what a round
changes (the sum tree; nothing for uniform replay), so the round carries only that and reads the
storage in place: carrying the whole buffer through the round's ``lax.cond`` would copy the
storage every env step.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import jax


class Replay(NamedTuple):
    init: Callable[[], Any]  # () -> an empty buffer state
    add: Callable[[Any, Any, Any], Any]  # (state, items (leading axis = item), valid) -> state
    sample: Callable[[Any, jax.Array, jax.Array], tuple[Any, Any, jax.Array]]  # (state, key, step) -> (batch, indices, weights)
    update_priorities: Callable[[Any, Any, jax.Array], Any]  # (state, indices, td_errors) -> state
    priorities: Callable[[Any], Any]  # state -> the part a training round changes
    with_priorities: Callable[[Any, Any], Any]  # (state, that part) -> state
    draws: int  # sample calls per training round


def no_priorities(state: Any) -> tuple:
    return ()


def keep_priorities(state: Any, priorities: Any = None, td_errors: Any = None) -> Any:
    return state
