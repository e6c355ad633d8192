"""The host driver: the same deep-agent functions, jitted, stepped from Python against Gymnasium.

All seeds share one ``gymnasium.vector.SyncVectorEnv`` of ``seeds × num_envs`` copies, created
with ``autoreset_mode=SAME_STEP`` explicitly: when a sub-env's episode ends, ``step`` returns
the first observation of the next episode and puts the true final observation in
``info["final_obs"]``. We store the transition with that final observation as ``next_obs``
(so every step is a real transition, as in the jitted driver), and keep ``terminated`` (no
bootstrap) apart from ``truncated`` (a time limit: bootstrap from the final observation).

One jitted call per vector step first lets the agent observe the transition just made (its
actor's items into the replay buffer, a training round when it is time: ``deep.step.observe``,
as in the jitted driver), then picks the next actions, for every seed at once (``vmap``).

Resume. A Gymnasium env cannot be saved in general (no pickle in qlearn's checkpoints), so the
driver logs every action it sends. A checkpoint keeps that log with the current observations;
restoring makes fresh envs, resets them with the run's seed and replays the log, which puts
deterministic envs (the same seed and actions give the same episodes, true of Gymnasium's own)
back exactly where they were: the resumed run is then bit-identical to an uninterrupted one.
If the replayed observations differ from the saved ones, the env is not deterministic; the run
goes on from the replayed state with a warning. Replaying costs one env step per logged step
and no learning (CartPole: about a second per 50k steps here).
"""

from __future__ import annotations

import copy
import warnings
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.deep.protocol import DeepAgent, Transition
from qlearn.envs.spec import EnvSpec
from qlearn.errors import QLearnError
from qlearn.train.deep import step as deep_step
from qlearn.train.compile import cached, jit, jit_once, options_key


def _gym():
    import gymnasium

    return gymnasium


def make_single(gym_id: str, kwargs: dict | None = None):
    gym = _gym()
    try:
        return gym.make(gym_id, **(kwargs or {}))
    except gym.error.Error as e:
        raise QLearnError(f"cannot make Gymnasium env '{gym_id}': {e}") from None


def make_vector(handle: Any, n: int):
    """A SyncVectorEnv of ``n`` copies with SAME_STEP autoreset."""
    gym = _gym()
    mode = gym.vector.AutoresetMode.SAME_STEP
    if handle.gym_env is None:
        gym_id = handle.name[len("gymnasium:"):]
        fns = [lambda: make_single(gym_id)] * n
    else:
        base = handle.gym_env
        fns = [lambda: base] + [lambda: copy.deepcopy(base)] * (n - 1)
    return gym.vector.SyncVectorEnv(fns, autoreset_mode=mode)


class HostCarry(NamedTuple):
    agent: Any  # agent states, leading seed axis
    obs: np.ndarray  # (seeds, num_envs, ...)
    episode_return: np.ndarray  # (seeds, num_envs)
    episode_length: np.ndarray


def _step_key(run_key, chunk_index, t):
    return jax.random.fold_in(jax.random.fold_in(run_key, chunk_index), t)


class HostPrograms(NamedTuple):
    """The host loop's jitted functions, over a leading seed axis (see :func:`host_programs`)."""

    init: Any  # (init keys) -> agent states
    act: Any  # (states, obs, values, run keys, chunk index, t, step) -> (actions, states)
    observe_act: Any  # (states, transition, next obs, sums, values, run keys, chunk index, t, step) -> ...
    finite: Any  # (states) -> (seeds,) bool
    exploration: Any  # (values, run keys, step) -> {name: (seeds,)}
    metric_names: list


_PROGRAMS: dict = {}


def host_programs(agent: DeepAgent, build: Any, key: Any) -> HostPrograms:
    """The host loop's programs for a run: ``build(values)`` makes the agent inside them from each
    seed's run-time hyperparameters (``deep.setup.agent_builder``), ``agent`` initialises the
    states; cached by ``key`` (the trainer's: the config but its run-time fields, the env spec,
    the run's length), so a second run that differs only in such values compiles nothing."""

    def act_one(state, obs, values, run_key, chunk_index, t, step):
        k_act = jax.random.split(_step_key(run_key, chunk_index, t))[0]
        return deep_step.act(build(values), state, obs, k_act, step)

    def observe_act_one(state, tr, next_obs, acc, values, run_key, chunk_index, t, step):
        agent_ = build(values)
        k_obs = jax.random.split(_step_key(run_key, chunk_index, t))[1]
        state, metrics = deep_step.observe(agent_, state, tr, k_obs, step)
        k_act = jax.random.split(_step_key(run_key, chunk_index, t + 1))[0]
        action, state = deep_step.act(agent_, state, next_obs, k_act, step + 1)
        trained = metrics.pop("trained")
        acc = {
            "sums": {k: acc["sums"][k] + v * trained for k, v in metrics.items()},
            "trained": acc["trained"] + trained,
            "finite": jnp.logical_and(acc["finite"], deep_step.all_finite(metrics)),
        }
        return state, action, acc

    def make() -> HostPrograms:
        return HostPrograms(
            init=jit_once(jax.vmap(lambda key: deep_step.init_state(agent, key))),
            act=jit(jax.vmap(act_one, in_axes=(0, 0, 0, 0, None, None, None))),
            observe_act=jit(jax.vmap(observe_act_one, in_axes=(0, 0, 0, 0, 0, 0, None, None, None)),
                            donate_argnums=(0,)),
            finite=jit(jax.vmap(lambda state: deep_step.all_finite(agent.learner.actor_params(state.learner)))),
            # (the run keys give vmap its seed axis when there are no run-time values)
            exploration=jit(jax.vmap(lambda values, run_key, step: build(values).actor.exploration(step),
                                     in_axes=(0, 0, None))),
            metric_names=list(deep_step.metric_shapes(agent)),
        )

    return cached(_PROGRAMS, None if key is None else (key, options_key()), make)


class HostDriver:
    def __init__(self, agent: DeepAgent, build: Any, handle: Any, seeds: int, num_envs: int, seed: int,
                 cache_key: Any = None, env_seeds: list[int] | None = None) -> None:
        self.handle, self.seeds, self.num_envs, self.seed = handle, seeds, num_envs, seed
        # the envs' reset seeds: seed, seed + 1, ... (Gymnasium's for one int), or one per env
        # (a sweep's group of trainers: each member's own list, end to end)
        self.env_seeds = None if env_seeds is None else [int(x) for x in env_seeds]
        self.spec: EnvSpec = handle.spec
        self.venv = make_vector(handle, seeds * num_envs)
        # actions as the env takes them: (seeds·num_envs, *action shape) of the action dtype
        self._action_shape = (seeds * num_envs,) + self.spec.action_shape
        self._log_dtype = np.dtype(self.spec.action_dtype)
        self._logged: list[np.ndarray] = []  # one (chunk steps, *action shape) array per chunk
        self._replayed = np.zeros((0,) + self._action_shape, self._log_dtype)  # the log a restore replayed
        programs = host_programs(agent, build, cache_key)
        self._init, self._act, self._observe_act = programs.init, programs.act, programs.observe_act
        self._finite, self._exploration, self._metric_names = programs.finite, programs.exploration, programs.metric_names

    def _shape(self, x: np.ndarray) -> np.ndarray:
        return x.reshape((self.seeds, self.num_envs) + x.shape[1:])

    def reset(self) -> np.ndarray:
        """Reset the envs with their seeds; the first observations, (seeds, num_envs, ...)."""
        obs, _ = self.venv.reset(seed=self.seed if self.env_seeds is None else self.env_seeds)
        return self._shape(np.asarray(obs, self.spec.obs_dtype))

    def init(self, init_keys) -> HostCarry:
        obs = self.reset()
        zeros = np.zeros((self.seeds, self.num_envs), np.float32)
        return HostCarry(self._init(init_keys), obs, zeros, zeros.astype(np.int64))

    def run(self, carry: HostCarry, run_keys, values: dict, chunk_index: int, start_step: int, length: int):
        S, E = self.seeds, self.num_envs
        dtype = self.spec.obs_dtype
        state, obs = carry.agent, carry.obs
        ep_ret, ep_len = carry.episode_return.copy(), carry.episode_length.copy()
        dones = np.zeros((S, length, E), bool)
        rets = np.zeros((S, length, E), np.float32)
        lens = np.zeros((S, length, E), np.int64)
        zeros = jnp.zeros((S,))
        acc = {"sums": {k: zeros for k in self._metric_names}, "trained": zeros, "finite": jnp.ones((S,), bool)}
        action, state = self._act(state, obs, values, run_keys, chunk_index, 0, start_step)
        action = np.asarray(action)
        sent = np.zeros((length,) + self._action_shape, self._log_dtype)
        self._logged.append(sent)
        for t in range(length):
            sent[t] = action.reshape(self._action_shape)
            next_obs, reward, terminated, truncated, final_obs = deep_step.step_gymnasium(self.venv, sent[t], dtype)
            done = np.logical_or(terminated, truncated)
            tr = Transition(obs, action, self._shape(reward), self._shape(terminated), self._shape(truncated),
                            self._shape(final_obs))
            obs = self._shape(next_obs)
            state, action_j, acc = self._observe_act(
                state, tr, obs, acc, values, run_keys, chunk_index, t, start_step + t
            )
            r = self._shape(reward)
            d = self._shape(done)
            ep_ret += r
            ep_len += 1
            dones[:, t], rets[:, t], lens[:, t] = d, ep_ret, ep_len
            ep_ret[d] = 0.0
            ep_len[d] = 0
            action = np.asarray(action_j)
        acc = jax.device_get(acc)
        count = acc["trained"]
        with np.errstate(invalid="ignore", divide="ignore"):
            learned = {k: np.where(count > 0, v / np.maximum(count, 1), np.nan) for k, v in acc["sums"].items()}
        finite = np.logical_and(acc["finite"], np.asarray(self._finite(state)))
        exploration = jax.device_get(self._exploration(values, run_keys, start_step + length))
        summary = {
            "learner": learned, "exploration": {k: np.asarray(v, np.float64) for k, v in exploration.items()},
            "gradient_rounds": count, "finite": finite, "done": dones, "episode_return": rets, "episode_length": lens,
        }
        return HostCarry(state, obs, ep_ret, ep_len), summary

    # -- resume --------------------------------------------------------------------------------
    def last_chunk_actions(self) -> np.ndarray:
        """The actions the last :meth:`run` sent, (its length, seeds·num_envs, *action shape)."""
        return self._logged[-1]

    def log_actions(self, actions: np.ndarray) -> None:
        """Book a chunk of actions sent on this driver's behalf (a sweep's group stepped its envs'
        twins), so that :meth:`action_log` and a checkpoint's replay include them."""
        self._logged.append(np.asarray(actions, self._log_dtype))

    def action_log(self) -> np.ndarray:
        """Every action sent so far, (vector steps, seeds·num_envs, *action shape) of the action dtype."""
        return np.concatenate([self._replayed, *self._logged]) if self._logged else self._replayed

    def replay(self, carry: HostCarry, actions: np.ndarray, saved_obs: np.ndarray) -> HostCarry:
        """Put freshly reset envs back where the logged ``actions`` left them (see the module
        docstring); ``carry`` comes from :meth:`init`, its agent already restored."""
        dtype = self.spec.obs_dtype
        obs = None
        # (older checkpoints logged discrete actions as uint8 / uint16: the same values)
        actions = np.asarray(actions).astype(self._log_dtype).reshape((-1,) + self._action_shape)
        for row in actions:
            obs, *_ = self.venv.step(row)
        self._replayed = actions
        self._logged = []
        if obs is None:
            return carry
        obs = self._shape(np.asarray(obs, dtype))
        if not np.array_equal(obs, saved_obs):
            warnings.warn(
                "the Gymnasium env did not return to its saved state when its seed and logged actions "
                "were replayed (it is not deterministic), so this resumed run is not bit-identical to "
                "an uninterrupted one.",
                stacklevel=3,
            )
        return carry._replace(obs=obs)
