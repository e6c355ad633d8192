"""JAX environments by name: gymnax's classic control and MinAtar games, for the jitted driver,
and ``"chain-jax"``, a tiny chain with an exact Q* (``qlearn.envs.jax_chain``).

``make_jax_env("CartPole-v1")`` returns ``(env, params)`` in gymnax 1.0's protocol:
``reset(key, params) -> (obs, state)`` and ``step(key, state, action, params) -> (obs, state,
reward, terminated, truncated, info)``, with autoreset and the true final observation in
``info["final_observation"]``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qlearn.errors import QLearnError, unknown_name

JAX_ENV_NAMES = (
    "CartPole-v1",
    "Acrobot-v1",
    "MountainCar-v0",
    "Asterix-MinAtar",
    "Breakout-MinAtar",
    "Freeway-MinAtar",
    "SpaceInvaders-MinAtar",
    "chain-jax",
)


def is_jax_env_name(name: Any) -> bool:
    return isinstance(name, str) and name in JAX_ENV_NAMES


def make_jax_env(name: str, **env_kwargs: Any) -> tuple[Any, Any]:
    """The gymnax env and its default params for a supported name (discrete actions only)."""
    if name not in JAX_ENV_NAMES:
        raise unknown_name("JAX env", name, JAX_ENV_NAMES)
    if name == "chain-jax":
        from qlearn.envs.jax_chain import make_chain

        try:
            return make_chain(**env_kwargs)
        except TypeError as e:
            raise QLearnError(f"env '{name}' does not take these arguments: {e}.") from None
    import gymnax

    try:
        env, params = gymnax.make(name, **env_kwargs)
    except TypeError as e:
        raise QLearnError(f"env '{name}' does not take these arguments: {e}.") from None
    return env, params


def env_info(env: Any, params: Any):
    """Observation shape/dtype and number of actions of a gymnax env."""
    import jax

    from qlearn.agents.deep.common import EnvInfo

    # shapes only: no compilation
    obs, _ = jax.eval_shape(env.reset, jax.ShapeDtypeStruct((2,), np.uint32), params)
    dtype = "float32" if np.dtype(obs.dtype).kind == "f" else str(np.dtype(obs.dtype))
    return EnvInfo(tuple(obs.shape), dtype, int(env.action_space(params).n))
