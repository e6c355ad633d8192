"""The marl family's host loop: IQL, VDN and QMIX on PettingZoo parallel envs (seen through
``qlearn.envs.pettingzoo_adapter.PettingZooEnv``).

``qlearn.train("pettingzoo:MODULE", algo="qmix", ...)`` imports ``MODULE`` and builds one env per
seed with its ``parallel_env()`` (e.g. ``"pettingzoo:mpe2.simple_spread_v4"``, which needs the
``mpe2`` package); ``"pettingzoo:GAME"`` for a registered game (``"pettingzoo:two-step"``)
trains on that game's own PettingZoo export, the same task as the jitted driver's; a
``ParallelEnv`` object works too (copied per seed; one made by ``qlearn.make("pettingzoo:...")`` is
rebuilt by its name). Every step, one jitted call acts for all seeds (each agent ε-greedy on its
own Q), the envs step in Python, and one jitted call stores the transitions and trains (the
same ``train_step`` as the jitted driver). Those calls are compiled once per process for
what their code depends on (the algorithm and its options, the task's sizes, the run length:
``_PROGRAMS``); the run-time hyperparameters (``MarlConfig.run_time``: learning rate, γ, the ε
schedule) are their inputs, one per seed, so a second run that changes only those compiles
nothing, as on the jitted driver.

What the loop assumes and does:
- every agent has the same ``Discrete`` action space; observations are flattened (a
  ``Discrete`` observation becomes a one-hot); an agent that is done while others play on
  observes zeros and its action is ignored;
- the global state for QMIX's mixer is ``env.state()`` where the env has one, else the agents'
  observations side by side;
- the team reward is the mean of the agents' rewards (for a common-payoff game, the payoff);
- an episode ends when every agent is terminated or truncated; it bootstraps unless every
  live agent was terminated.
Recurrent agents (``agent="rnn"``): the device side also holds the agents' GRU memory and the
episode in progress, and finished episodes go into a ring of episodes (``marl.episodes``' layout);
T is the env's bound on its episodes (a game export's, or ``max_cycles`` as MPE's has), else
``episode_limit``, at which the loop cuts the env's episodes (they bootstrap).
Resume: a PettingZoo env cannot be saved in general (no pickle in qlearn's checkpoints), so, as
the Gymnasium host loop does, the driver logs every joint action it sends; a checkpoint keeps the
log and the current observations, and restoring makes fresh envs, resets them with the run's
seeds and replays the log (one env step per logged step, no learning). A deterministic env (the
same seed and actions give the same episodes) is then back exactly where it was, with the
episode in progress and its return so far, and the resumed run is bit-identical to an
uninterrupted one; if the replayed observations differ from the saved ones, the run goes on from
the replayed state with a warning.
"""

from __future__ import annotations

import warnings
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.marl.learner import Batch
from qlearn.errors import QLearnError
from qlearn.io.checkpoint import unflatten_tree
from qlearn.replay import uniform
from qlearn.envs.pettingzoo_adapter import PettingZooEnv
from qlearn.train.compile import cached

_PROGRAMS: dict = {}  # program key -> HostPrograms

def host_episode_limit(config: Any, env: PettingZooEnv) -> int:
    """T for recurrent agents on the host loop: the env's bound, else ``episode_limit`` (at which
    the loop then cuts the env's episodes; they bootstrap)."""
    bound = env.episode_bound()
    if bound is not None and config.episode_limit:
        raise QLearnError(f"episode_limit is for envs whose episodes have no known bound; '{env.name}' ends "
                          f"within {bound} steps, so leave episode_limit at 0.")
    if bound is None and not config.episode_limit:
        raise QLearnError(f"agent='rnn' replays whole episodes, and '{env.name}' states no bound on their length "
                          "(no max_cycles); set episode_limit to the longest episode to replay "
                          "(e.g. episode_limit=50).")
    return int(bound or config.episode_limit)


class AgentCarry(NamedTuple):
    learner: Any
    buffer: Any


class RecurrentAgentCarry(NamedTuple):
    """The device side of recurrent agents on the host loop (``marl.episodes``' layout)."""

    learner: Any
    buffer: Any  # a ring of episodes
    memory: Any  # AgentMemory: the GRUs' hidden states and last actions
    episode: Any  # the episode in progress (EpisodeBatch, unbatched)
    length: Any  # its steps so far


class HostCarry(NamedTuple):
    agent: AgentCarry  # (seeds, ...) on the device
    obs: np.ndarray  # (seeds, n, obs_dim)
    gstate: np.ndarray  # (seeds, state_dim)
    episode_return: np.ndarray
    episode_length: np.ndarray


class HostPrograms(NamedTuple):
    init: Any  # (init keys, values) -> AgentCarry, per seed
    act: Any  # (learner states, observations, keys, values, step) -> joint actions
    learn: Any  # (AgentCarry, Batch, keys, values, step) -> (AgentCarry, metrics, trained)


def host_programs(learner, build, episode_len: int | None = None) -> HostPrograms:
    """The host loop's jitted calls, over seeds; ``build(values)`` makes the learner inside them
    from one seed's run-time hyperparameters (``learner``: the same learner with the run's own
    values, for what does not depend on them: the sizes and the buffer). Recurrent agents replay
    episodes of ``episode_len`` steps."""
    from qlearn.train.marl.step import example_item, train_step

    if learner.recurrent:
        return recurrent_host_programs(learner, build, episode_len)

    item = example_item(learner.problem)
    capacity = learner.config.buffer_size
    init = jax.jit(jax.vmap(lambda k, values: AgentCarry(build(values).init(k), uniform.init(item, capacity))))
    act = jax.jit(jax.vmap(lambda ls, o, k, values, step: build(values).act(ls.params, o, k, step),
                           in_axes=(0, 0, 0, 0, None)))

    def store_and_train(agent: AgentCarry, item: Batch, key, values, step):
        buffer = uniform.add(agent.buffer, jax.tree.map(lambda x: x[None], item))
        ls, metrics, trained = train_step(build(values), agent.learner, buffer, key, step)
        return AgentCarry(ls, buffer), metrics, trained

    learn = jax.jit(jax.vmap(store_and_train, in_axes=(0, 0, 0, 0, None)))
    return HostPrograms(init, act, learn)


def recurrent_host_programs(learner, build, T: int) -> HostPrograms:
    """As :func:`host_programs` for ``agent="rnn"``: ``act`` also returns the agents' memory after
    the step, and ``learn`` takes the step's done flags (it records the step into the episode in
    progress, stores a finished episode, trains, and starts the next episode's memory)."""
    from qlearn.train.marl.episodes import empty_episode, record_step
    from qlearn.train.marl.step import train_step

    empty = empty_episode(learner.problem, T)

    def init_one(k, values):
        return RecurrentAgentCarry(build(values).init(k), uniform.init(empty, learner.config.buffer_size),
                                   learner.start_memory(), empty, jnp.zeros((), jnp.int32))

    def act_one(agent: RecurrentAgentCarry, o, k, values, step):
        memory, actions = build(values).act_recurrent(agent.learner.params, agent.memory, o, k, step)
        return agent._replace(memory=memory), actions

    def learn_one(agent: RecurrentAgentCarry, item: Batch, done, key, values, step):
        episode = record_step(agent.episode, agent.length, item.obs, item.state, item.actions, item.reward,
                              item.discount, item.next_obs, item.next_state)
        buffer = uniform.add(agent.buffer, jax.tree.map(lambda x: x[None], episode), valid=done)
        ls, metrics, trained = train_step(build(values), agent.learner, buffer, key, step)
        fresh = lambda now, new: jnp.where(done, new, now)  # noqa: E731  (a new episode starts)
        agent = RecurrentAgentCarry(ls, buffer, jax.tree.map(fresh, agent.memory, learner.start_memory()),
                                    jax.tree.map(fresh, episode, empty), fresh(agent.length + 1, 0))
        return agent, metrics, trained

    init = jax.jit(jax.vmap(init_one))
    act = jax.jit(jax.vmap(act_one, in_axes=(0, 0, 0, 0, None)))
    learn = jax.jit(jax.vmap(learn_one, in_axes=(0, 0, 0, 0, 0, None)))
    return HostPrograms(init, act, learn)


class MarlHostDriver:
    """``build``, ``values`` and ``key``: the learner built from run-time values, those values
    (one per seed) and the program cache's key (None: programs of this driver only)."""

    def __init__(self, learner, env: PettingZooEnv, seeds: int, seed: int, build=None, values: dict | None = None,
                 key: Any = None, episode_len: int | None = None):
        self.learner, self.env, self.seeds, self.seed = learner, env, seeds, seed
        self.episode_len = episode_len  # recurrent agents: episodes are cut here (at most the env's bound)
        self.envs = [env.factory() for _ in range(seeds)]
        self.values = {} if values is None else values
        self.programs = cached(_PROGRAMS, key, lambda: host_programs(learner, build or (lambda values: learner),
                                                                     episode_len))
        self._episodes = 0
        self._logged: list[np.ndarray] = []  # per chunk: (length, seeds, n) joint actions sent

    def _reset(self, i: int):
        obs, _ = self.envs[i].reset(seed=self.seed * 100_003 + i * 7919 + self._episodes)
        self._episodes += 1
        o = self.env.observations(obs)
        return o, self.env._state(self.envs[i], o)

    def init(self, init_keys) -> HostCarry:
        agent = self.programs.init(init_keys, self.values)
        obs, gs = zip(*(self._reset(i) for i in range(self.seeds)))
        z = np.zeros(self.seeds, np.float32)
        return HostCarry(agent, np.stack(obs), np.stack(gs), z, np.zeros(self.seeds, np.int64))

    def _step_envs(self, actions: np.ndarray, obs: np.ndarray, gs: np.ndarray, ret: np.ndarray, n: np.ndarray):
        """Step every seed's env with its joint action; ``ret`` and ``n`` (the episodes in
        progress) are updated in place. Returns the step's team rewards, discounts, true next
        observations and states, done flags, and the observations and states to act on next
        (a finished episode's env is reset)."""
        gamma = self.learner.config.gamma
        names = self.env.agents
        nobs, ngs = np.zeros_like(obs), np.zeros_like(gs)
        reward, discount = np.zeros(self.seeds, np.float32), np.zeros(self.seeds, np.float32)
        next_obs, next_gs = obs.copy(), gs.copy()
        dones = np.zeros(self.seeds, bool)
        for i, env in enumerate(self.envs):
            live = list(env.agents)
            o, r, term, trunc, _ = env.step({a: int(actions[i, names.index(a)]) for a in live})
            reward[i] = float(np.mean([r[a] for a in live])) if live else 0.0
            next_obs[i] = self.env.observations(o)
            next_gs[i] = self.env._state(env, next_obs[i])
            discount[i] = 0.0 if all(term.get(a, False) for a in live) else gamma
            dones[i] = not env.agents or all(term.get(a, False) or trunc.get(a, False) for a in live)
            ret[i] += reward[i]
            n[i] += 1
            if self.episode_len is not None and n[i] >= self.episode_len:
                dones[i] = True  # the replayed episodes' length: cut here (it bootstraps unless terminated)
            if dones[i]:
                nobs[i], ngs[i] = self._reset(i)
            else:
                nobs[i], ngs[i] = next_obs[i], next_gs[i]
        return reward, discount, next_obs, next_gs, dones, nobs, ngs

    def run(self, carry: HostCarry, run_keys, chunk_index: int, start_step: int, length: int):
        keys = np.asarray(jax.vmap(lambda k: jax.random.split(jax.random.fold_in(k, chunk_index), (length, 2)))(run_keys))
        agent, obs, gs = carry.agent, carry.obs.copy(), carry.gstate.copy()
        ret, n = carry.episode_return.copy(), carry.episode_length.copy()
        out = {k: np.zeros((self.seeds, length), dt) for k, dt in (("done", bool), ("episode_return", np.float32),
               ("episode_length", np.int64), ("loss", np.float32), ("q_tot_mean", np.float32), ("trained", bool),
                                                    ("reward_abs", np.float32))}
        log = np.zeros((length, self.seeds, len(self.env.agents)), np.int32)
        for t in range(length):
            step = start_step + t
            if self.episode_len is None:
                actions = self.programs.act(agent.learner, jnp.asarray(obs), jnp.asarray(keys[:, t, 0]),
                                            self.values, step)
            else:  # recurrent: the agents' memory moves on with the step
                agent, actions = self.programs.act(agent, jnp.asarray(obs), jnp.asarray(keys[:, t, 0]), self.values,
                                                   step)
            actions = np.asarray(actions)
            log[t] = actions
            reward, discount, next_obs, next_gs, dones, nobs, ngs = self._step_envs(actions, obs, gs, ret, n)
            out["done"][:, t], out["episode_return"][:, t], out["episode_length"][:, t] = dones, ret, n
            out["reward_abs"][:, t] = np.abs(reward)
            ret[dones], n[dones] = 0.0, 0
            item = Batch(jnp.asarray(obs), jnp.asarray(gs), jnp.asarray(actions), jnp.asarray(reward),
                         jnp.asarray(discount), jnp.asarray(next_obs), jnp.asarray(next_gs))
            done_now = (jnp.asarray(dones),) if self.episode_len is not None else ()
            agent, metrics, trained = self.programs.learn(agent, item, *done_now, jnp.asarray(keys[:, t, 1]),
                                                          self.values, step)
            out["loss"][:, t], out["q_tot_mean"][:, t] = np.asarray(metrics["loss"]), np.asarray(metrics["q_tot_mean"])
            out["trained"][:, t] = np.asarray(trained)
            obs, gs = nobs, ngs
        self._logged.append(log)
        count = np.maximum(out["trained"].sum(1), 1)
        finite = np.array([all(np.all(np.isfinite(np.asarray(x)[s])) for x in jax.tree.leaves(agent.learner.params))
                           for s in range(self.seeds)])
        summary = {"done": out["done"], "episode_return": out["episode_return"],
                   "episode_length": out["episode_length"],
                   "loss": (out["loss"] * out["trained"]).sum(1) / count,
                   "q_tot_mean": (out["q_tot_mean"] * out["trained"]).sum(1) / count, "finite": finite,
                   "reward_abs_max": out["reward_abs"].max(1)}
        return HostCarry(agent, obs, gs, ret, n), summary

    def action_log(self) -> np.ndarray:
        """Every joint action sent so far, (steps, seeds, n) int32."""
        return np.concatenate(self._logged) if self._logged else np.zeros((0, self.seeds, len(self.env.agents)),
                                                                          np.int32)

    def checkpoint_arrays(self, carry: HostCarry) -> dict:
        return {"host/actions": self.action_log(), "host/obs": carry.obs}

    def restore(self, carry: HostCarry, arrays: dict) -> HostCarry:
        """``carry`` comes from :meth:`init`; the agent is restored from ``arrays`` and the envs
        are put back by replaying the logged actions on fresh envs (see the module docstring).
        A checkpoint without a log (written before the log existed) restarts the episodes."""
        agent = jax.tree.map(jnp.asarray, unflatten_tree(carry.agent, arrays, "carry/"))
        if "host/actions" not in arrays:
            return carry._replace(agent=agent)
        actions = np.asarray(arrays["host/actions"], np.int32)
        self.envs = [self.env.factory() for _ in range(self.seeds)]
        self._episodes = 0
        obs, gs = (np.stack(x) for x in zip(*(self._reset(i) for i in range(self.seeds))))
        ret, n = np.zeros(self.seeds, np.float32), np.zeros(self.seeds, np.int64)
        for row in actions:
            *_, dones, obs, gs = self._step_envs(row, obs, gs, ret, n)
            ret[dones], n[dones] = 0.0, 0
        self._logged = [actions]
        if not np.array_equal(obs, np.asarray(arrays["host/obs"])):
            warnings.warn(
                "the PettingZoo env did not return to its saved state when its seeds and logged actions "
                "were replayed (it is not deterministic), so this resumed run is not bit-identical to "
                "an uninterrupted one.",
                stacklevel=3,
            )
        return HostCarry(agent, obs, gs, ret, n)


def evaluate_host(run, env, episodes: int, seed: int | None = None) -> np.ndarray:
    """Greedy team returns (seeds, episodes) of a host-loop run on fresh copies of ``env`` (its
    resolved PettingZoo env)."""
    from qlearn.errors import check_range

    episodes = check_range("episodes", episodes, 1, integer=True)
    greedy = run._cache.get("greedy_jit")
    if greedy is None:  # compiled once per run, not once per call
        greedy = run._cache["greedy_jit"] = jax.jit(run.learner.greedy_step)  # rnn: with the GRUs' memory
    out = np.zeros((run.seeds, episodes))
    base = 10_000 if seed is None else int(seed)
    for s in range(run.seeds):
        params = jax.tree.map(lambda x: x[s], run.params)
        e = env.factory()
        for k in range(episodes):
            obs, _ = e.reset(seed=base + k)
            total, steps, memory = 0.0, 0, run.learner.start_memory()
            while e.agents and steps < 100_000:
                o = env.observations(obs)
                memory, acts = greedy(params, memory, jnp.asarray(o))
                acts = np.asarray(acts)
                live = list(e.agents)
                obs, r, term, trunc, _ = e.step({a: int(acts[env.agents.index(a)]) for a in live})
                total += float(np.mean([r[a] for a in live]))
                steps += 1
                if all(term.get(a, False) or trunc.get(a, False) for a in live):
                    break
            out[s, k] = total
    return out
