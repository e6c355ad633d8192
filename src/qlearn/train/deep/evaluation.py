"""Greedy evaluation of a deep run: every seed's network acting with the agent's ``greedy_action``.

JAX envs run a jitted evaluator (episodes in parallel, seeds vmapped, ``max_steps_in_episode``
steps); Gymnasium envs step ``episodes`` parallel copies from Python through ``DeepRun.predict``.
Evaluation seeds default to the run's seed + 1,000,003, so they differ from training's.
"""

from __future__ import annotations

import copy
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.deep.protocol import DeepAgent
from qlearn.errors import QLearnError, check_range
from qlearn.train.compile import cached, jit, options_key, program_key
from qlearn.train.contract import EVAL_SEED_OFFSET
from qlearn.train.deep.setup import make_config, resolve_env
from qlearn.train.deep.host import make_vector

MAX_EVAL_STEPS = 100_000  # a Gymnasium episode longer than this is cut
_EVALUATORS: dict = {}


def make_greedy_evaluator(agent: DeepAgent, env: Any, env_params: Any, max_steps: int):
    """``evaluate(params_per_seed, key, episodes) -> (seeds, episodes)`` greedy returns (jitted)."""

    def episode(params, key):
        k_reset, k_steps = jax.random.split(key)
        obs, state = env.reset(k_reset, env_params)

        def body(c, k):
            obs, state, ret, alive = c
            action = agent.greedy_action(params, obs[None])[0]
            obs, state, reward, terminated, truncated, _ = env.step(k, state, action, env_params)
            ret = ret + jnp.where(alive, reward, 0.0)
            alive = jnp.logical_and(alive, jnp.logical_not(jnp.logical_or(terminated, truncated)))
            return (obs, state, ret, alive), None

        init = (obs, state, jnp.zeros(()), jnp.ones((), bool))
        (_, _, ret, _), _ = jax.lax.scan(body, init, jax.random.split(k_steps, max_steps))
        return ret

    def per_seed(params, key, episodes):
        return jax.vmap(episode, (None, 0))(params, jax.random.split(key, episodes))

    return jit(jax.vmap(per_seed, (0, 0, None)), static_argnums=(2,))


def evaluate_deep(run: Any, episodes: int = 20, seed: int | None = None) -> np.ndarray:
    """Greedy returns of every seed's network of ``run`` (a ``DeepRun``): numpy (seeds, episodes)."""
    episodes = check_range("episodes", episodes, 1, integer=True)
    eval_seed = run.seed + EVAL_SEED_OFFSET if seed is None else check_range("seed", seed, 0, integer=True)
    handle = run._env_handle
    if handle is None:
        if run.env is None:
            raise QLearnError("this run was trained on a gymnasium.Env object; load it with env= to evaluate it.")
        handle = run._env_handle = resolve_env(run.env)
    if handle.kind == "jax":
        # an env object without a name is not cached: the evaluator holds the env
        key = None if handle.name is None else (program_key(run.algo, make_config(run.algo, run.config)), handle.name,
                                                options_key())
        max_steps = int(getattr(handle.jax_params, "max_steps_in_episode", 1000))
        evaluator = cached(_EVALUATORS, key, lambda: make_greedy_evaluator(
            run._agent(), handle.jax_env, handle.jax_params, max_steps))
        keys = jax.random.split(jax.random.PRNGKey(eval_seed), run.seeds)
        return np.asarray(evaluator(run.params, keys, episodes))
    return evaluate_gymnasium(run, handle, episodes, eval_seed)


def evaluate_gymnasium(run: Any, handle: Any, episodes: int, eval_seed: int) -> np.ndarray:
    """Greedy returns (seeds, episodes) on ``episodes`` parallel copies of the Gymnasium env."""
    dtype = run.env_spec.obs_dtype
    shape = (episodes,) + run.env_spec.action_shape
    out = np.zeros((run.seeds, episodes), np.float64)
    for s in range(run.seeds):
        venv = make_vector(handle if handle.gym_env is None else _copied(handle), episodes)
        obs, _ = venv.reset(seed=eval_seed)
        ret = np.zeros(episodes)
        alive = np.ones(episodes, bool)
        for _ in range(MAX_EVAL_STEPS):
            action = np.asarray(run.predict(np.asarray(obs, dtype), seed_index=s)).reshape(shape)
            obs, reward, terminated, truncated, _ = venv.step(action)
            ret += np.where(alive, reward, 0.0)
            alive &= ~np.logical_or(terminated, truncated)
            if not alive.any():
                break
        venv.close()
        out[s] = ret
    return out


def _copied(handle: Any) -> Any:
    return handle.__class__(**{**handle.__dict__, "gym_env": copy.deepcopy(handle.gym_env)})
