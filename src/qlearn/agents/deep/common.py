"""What every deep agent shares: the transition record, the agent bundle, config checks.

A deep agent is a bundle of pure functions (:class:`DeepAgent`) used by both drivers — the
jitted ``lax.scan`` driver for JAX envs and the Python host loop for Gymnasium envs
(``qlearn.train.deep`` / ``qlearn.train.host``). ``step`` is always the index of the current
*vector* step (each vector step moves ``num_envs`` envs once) and is passed unbatched, so
``lax.cond`` on it stays a real branch under ``vmap`` over seeds.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from qlearn.envs.spec import Box, Discrete, EnvSpec
from qlearn.errors import QLearnError, check_range


class Transition(NamedTuple):
    """One vector step of ``num_envs`` envs (leading axis = env)."""

    obs: jax.Array
    action: jax.Array
    reward: jax.Array
    terminated: jax.Array  # the episode ended in a terminal state: no bootstrap
    truncated: jax.Array  # the episode was cut by a time limit: bootstrap from next_obs
    next_obs: jax.Array  # the true next observation (before any autoreset)


class DeepAgent(NamedTuple):
    """The pure functions of one deep agent (all jittable; see the module docstring)."""

    init: Callable[[jax.Array], Any]  # key -> agent state (one seed)
    act: Callable[[Any, jax.Array, jax.Array, jax.Array], jax.Array]  # (state, obs, key, step) -> actions
    observe: Callable[[Any, Transition, jax.Array, jax.Array], tuple[Any, dict]]  # -> (state, metrics)
    q_values: Callable[[Any, jax.Array], jax.Array]  # (params, obs batch) -> (batch, actions)
    params: Callable[[Any], Any]  # agent state -> online network params
    epsilon: Callable[[jax.Array], jax.Array]  # step -> exploration rate


def discrete_actions(spec: EnvSpec, algo: str) -> int:
    """The number of actions of ``spec``'s Discrete action space; one sentence for any other."""
    space = spec.action_space
    if isinstance(space, Discrete):
        return space.n
    if isinstance(space, Box):
        hint = "use a continuous-action algorithm"
    else:
        hint = f"flatten it into one Discrete({math.prod(space.nvec)}) space first"
    raise QLearnError(f"{algo} needs a Discrete action space; {spec.describe()} has {space}: {hint}.")


def help_text(text: str) -> dict:
    """Field metadata: the sentence the CLI shows for a Config field."""
    return {"help": text}


def linear_schedule(start: float, end: float, duration: float) -> Callable[[jax.Array], jax.Array]:
    """start → end linearly over ``duration`` (in the unit of the argument), then constant."""

    def value(t):
        frac = jnp.clip(jnp.asarray(t, jnp.float32) / max(duration, 1e-9), 0.0, 1.0)
        return start + frac * (end - start)

    return value


def epsilon_greedy(q: jax.Array, key: jax.Array, epsilon: jax.Array) -> jax.Array:
    """Per row of ``q`` (batch, actions): a uniform random action with probability ε, else argmax."""
    k_explore, k_action = jax.random.split(key)
    greedy = jnp.argmax(q, axis=-1)
    random = jax.random.randint(k_action, greedy.shape, 0, q.shape[-1])
    explore = jax.random.uniform(k_explore, greedy.shape) < epsilon
    return jnp.where(explore, random, greedy).astype(jnp.int32)


def check_net_arch(net_arch: Any) -> tuple[int, ...]:
    try:
        arch = tuple(int(w) for w in net_arch)
    except (TypeError, ValueError):
        raise QLearnError(f"net_arch must be a list of positive layer widths, got {net_arch!r}.") from None
    if not arch or any(w <= 0 for w in arch) or any(float(w) != float(v) for w, v in zip(arch, net_arch)):
        raise QLearnError(f"net_arch must be a list of positive layer widths, got {net_arch!r}.")
    return arch


def check_choice(name: str, value: Any, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise QLearnError(f"{name} must be one of {', '.join(choices)}, got {value!r}.")


def check_bool(name: str, value: Any) -> None:
    if not isinstance(value, bool):
        raise QLearnError(f"{name} must be true or false, got {value!r}.")


def config_dict(config: Any) -> dict[str, Any]:
    """A JSON-able dict of every field of a Config dataclass."""
    out = {}
    for f in fields(config):
        v = getattr(config, f.name)
        out[f.name] = list(v) if isinstance(v, tuple) else v
    return out


__all__ = [
    "DeepAgent",
    "Transition",
    "check_bool",
    "check_choice",
    "check_net_arch",
    "check_range",
    "config_dict",
    "discrete_actions",
    "epsilon_greedy",
    "linear_schedule",
]
