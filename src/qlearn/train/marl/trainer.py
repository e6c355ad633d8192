"""The ``marl`` family's trainer: IQL, VDN and QMIX, many seeds in one jitted program.

On a built-in JAX cooperative task (``qlearn.envs.coop``: any common-payoff MarkovGame, e.g.
``"two-step"``, ``"coop-corridor"``, ``"climbing"``) a chunk of training — ε-greedy acting,
env steps with autoreset, the replay ring, gradient steps, target copies — is one ``lax.scan``,
and ``jax.vmap`` over seeds puts every seed into that one compiled program. PettingZoo parallel
envs (``"pettingzoo:MODULE"``) run through the host loop (``marl.host``), with the same learner
functions jitted.

Randomness: seed ``i`` of ``seeds`` uses key ``i`` of ``split(PRNGKey(seed), seeds)``; chunk ``c``
draws from ``fold_in(run_key, c)``, so a run restored at a chunk boundary continues bit for bit
and different seeds are different runs. Checkpoints are ``kind: "marl"``: the whole carry
(params, targets, Adam state, replay ring, env state), the episodes so far, and the game's arrays.
"""

from __future__ import annotations

import math
import time
import warnings
from collections.abc import Callable
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.marl.learner import Batch, LearnerState, MarlLearner, Problem
from qlearn.envs.coop import CoopJaxEnv, CoopState
from qlearn.errors import QLearnError, QLearnWarning
from qlearn.io.checkpoint import flatten_tree, load_checkpoint, save_checkpoint, unflatten_tree
from qlearn.replay import uniform
from qlearn.train.compile import cached, jit, options_key, program_key, run_time_values, with_values
from qlearn.train.contract import episode_metrics
from qlearn.train.marl.run import (
    MarlRun, config_dict, env_from_meta, game_arrays, greedy_returns, run_from_checkpoint,
)
from qlearn.train.marl.setup import (
    MARL_FORMAT, check_marl_env, learner_for, make_config, prepare_for_marl, resolve_marl_env,
)
from qlearn.train.marl.step import example_item, train_step
from qlearn.train.trainer import TrainerBase

DEFAULT_CHUNK_STEPS = 2_000
_PROGRAMS: dict = {}


class Carry(NamedTuple):
    learner: LearnerState
    buffer: uniform.UniformState
    env_state: CoopState
    obs: jax.Array  # (n, obs_dim)
    gstate: jax.Array  # (state_dim,)
    episode_return: jax.Array
    episode_length: jax.Array


def make_jax_driver(learner: MarlLearner, env: CoopJaxEnv, seed_axis: str = "vmap", build=None,
                    episode_len: int | None = None):
    """``init(seed_keys) -> carry`` and ``run(carry, run_keys, values, chunk_index, start_step,
    length)`` over a leading seed axis: vmapped (the default), or with ``seed_axis="map"`` the
    seeds in turn (``lax.map``, as the deep driver does; benchmarks only). ``build(values)``
    makes the learner inside the program from one seed's run-time hyperparameters (``values``:
    learning rate, γ, the ε schedule; ``MarlConfig.run_time``), so that runs differing only in
    them share the program; ``learner`` (the concrete one) initialises the carry. Recurrent
    agents replay episodes of ``episode_len`` steps (``marl.episodes``)."""
    problem, c = learner.problem, learner.config
    build = build or (lambda values: learner)
    if learner.recurrent:
        from qlearn.train.marl.episodes import make_episode_driver

        init_one, scan_one = make_episode_driver(learner, env, episode_len, build)
        return _vmapped(init_one, scan_one, seed_axis)

    def init_one(key):
        k_learner, k_env = jax.random.split(key)
        env_state, obs, gs = env.reset(k_env)
        buffer = uniform.init(example_item(problem), c.buffer_size)
        z = jnp.zeros(())
        return Carry(learner.init(k_learner), buffer, env_state, obs, gs, z, jnp.zeros((), jnp.int32))

    def scan_one(carry: Carry, run_key, values, chunk_index, start_step, length):
        keys = jax.random.split(jax.random.fold_in(run_key, chunk_index), (length, 3))
        learner_ = build(values)

        def body(cr: Carry, xs):
            k, step = xs
            actions = learner_.act(cr.learner.params, cr.obs, k[0], step)
            env_state, obs, gs, reward, term, trunc, next_obs, next_gs = env.step(k[1], cr.env_state, actions)
            item = Batch(cr.obs, cr.gstate, actions, reward,
                         learner_.config.gamma * (1.0 - term.astype(jnp.float32)), next_obs, next_gs)
            buffer = uniform.add(cr.buffer, jax.tree.map(lambda x: x[None], item))
            ls, metrics, trained = train_step(learner_, cr.learner, buffer, k[2], step)
            done = jnp.logical_or(term, trunc)
            ret, n = cr.episode_return + reward, cr.episode_length + 1
            out = dict(done=done, episode_return=ret, episode_length=n, trained=trained, reward_abs=jnp.abs(reward),
                       **metrics)
            new = Carry(ls, buffer, env_state, obs, gs, jnp.where(done, 0.0, ret), jnp.where(done, 0, n))
            return new, out

        return jax.lax.scan(body, carry, (keys, start_step + jnp.arange(length)))

    return _vmapped(init_one, scan_one, seed_axis)


def _vmapped(init_one, scan_one, seed_axis: str):
    """The jitted ``init`` and ``run`` over seeds of one seed's init and chunk scan (whose
    per-step outputs become the chunk's summary)."""

    def chunk_one(carry, run_key, values, chunk_index, start_step, length):
        carry, outs = scan_one(carry, run_key, values, chunk_index, start_step, length)
        trained = outs.pop("trained")
        count = jnp.maximum(jnp.sum(trained), 1)
        summary = {
            "done": outs["done"], "episode_return": outs["episode_return"], "episode_length": outs["episode_length"],
            "loss": jnp.sum(jnp.where(trained, outs["loss"], 0.0)) / count,
            "q_tot_mean": jnp.sum(jnp.where(trained, outs["q_tot_mean"], 0.0)) / count,
            "gradient_steps": jnp.sum(trained),
            "reward_abs_max": jnp.max(outs["reward_abs"]),
            "finite": jnp.all(jnp.array([jnp.all(jnp.isfinite(x)) for x in jax.tree.leaves(carry.learner.params)])),
        }
        return carry, summary

    if seed_axis == "vmap":
        init = jax.vmap(init_one)
        run = jax.vmap(chunk_one, in_axes=(0, 0, 0, None, None, None))
    else:
        def init(keys):
            return jax.lax.map(init_one, keys)

        def run(carry, run_keys, values, chunk_index, start_step, length):
            return jax.lax.map(lambda ck: chunk_one(ck[0], ck[1], ck[2], chunk_index, start_step, length),
                               (carry, run_keys, values))
    return jit(init), jit(run, static_argnums=(5,))


def derive_keys(seed: int, seeds: int):
    seed_keys = jax.random.split(jax.random.PRNGKey(seed), seeds)
    both = jax.vmap(jax.random.split)(seed_keys)
    return both[:, 0], both[:, 1]


def game_digest(game) -> str:
    import hashlib

    h = hashlib.sha1()
    for a in (game.transitions, game.rewards, game.terminates, game.initial):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(str(game.time_limit).encode())
    if getattr(game, "observations", None) is not None:
        h.update(np.ascontiguousarray(game.observations).tobytes())
    return h.hexdigest()


def value_bound_warning(algo: str, hint: str, q_tot_mean, reward_abs_max: float, gamma, longest_episode: int,
                        step: int) -> str | None:
    """One sentence when some seed's mean Q_tot of the replayed actions (``q_tot_mean``, per seed)
    is more than ten times any discounted return the task has shown: with every reward so far
    within ``±reward_abs_max``, no return exceeds ``reward_abs_max / (1 − γ)`` (at γ = 1:
    ``reward_abs_max`` times the longest episode). A value that far out means the TD iteration has
    diverged (QMIX's mixer on MPE does: docs/algorithms/qmix.md); None otherwise. ``hint`` is what
    to try (the config's ``divergence_hint``). Before any
    nonzero reward there is no scale to judge by (None), and the limit is never below 10, so the
    values of freshly initialised networks on a task of tiny rewards do not count as diverged."""
    if not reward_abs_max > 0:
        return None
    q, gamma = np.asarray(q_tot_mean, np.float64), np.broadcast_to(np.asarray(gamma, np.float64), np.shape(q_tot_mean))
    horizon = np.where(gamma < 1, 1.0 / np.maximum(1.0 - gamma, 1e-12), max(int(longest_episode), 1))
    bound = reward_abs_max * horizon
    beyond = np.flatnonzero(~(np.abs(q) <= 10.0 * np.maximum(bound, 1.0)))  # NaN counts as beyond
    if beyond.size == 0:
        return None
    i = int(beyond[np.argmax(np.abs(q[beyond]))])
    return (f"{algo}'s mean Q_tot of the replayed actions is {q[i]:.3g} on seed {i} by env step {step}, beyond "
            f"ten times any discounted return of this task (every reward so far within ±{reward_abs_max:.3g}, so "
            f"|Q| ≤ {bound[i]:.3g} at gamma {gamma[i]:g}): its TD iteration has diverged; try {hint} "
            "(docs/algorithms/qmix.md).")


def _float(x: Any) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


class MarlTrainer(TrainerBase):
    """Chunked training of IQL / VDN / QMIX over ``seeds`` seeds (the family's trainer protocol:
    ``run_chunk``, ``done``, ``step``, ``run``, ``result``, ``checkpoint``, ``restore``,
    ``load_run``)."""

    kind = "marl"

    def __init__(self, env: Any, algo: str = "qmix", *, steps: int | None = None, seeds: int | None = None, seed: int = 0,
                 callback: Callable | None = None, chunk_steps: int | None = None, **hyperparameters: Any) -> None:
        if seeds is None:
            seeds = self.default_seeds()
        prepare_for_marl(seeds if isinstance(seeds, int) else 1)
        self._check_budget("marl algorithms (env steps per seed)", steps, seeds, seed, chunk_steps, DEFAULT_CHUNK_STEPS, callback)
        self.algo = algo
        self.config = make_config(algo, hyperparameters)
        self.env = resolve_marl_env(env)
        check_marl_env(algo, self.config, self.env)
        num_chunks = -(-self.steps // self.chunk_steps)
        self.chunk_len = -(-self.steps // num_chunks)  # equal chunks: one compiled program
        self.total_steps = self.chunk_len * num_chunks
        self.step = 0
        self.chunk_index = 0
        self.metrics: list[dict] = []
        self._start_episodes()
        self.wall_seconds = 0.0
        self._warned_divergence = False  # value_bound_warning: once per trainer
        init_keys, self.run_keys = derive_keys(self.seed, self.seeds)
        # the run-time hyperparameters are inputs of the programs, one value per seed, so a run
        # that changes only them compiles nothing (as the deep family: deep.setup)
        self.values = {k: jnp.asarray(v) for k, v in run_time_values(self.config, self.seeds).items()}
        config, total = self.config, self.total_steps

        def build(values):
            return learner_for(algo, with_values(config, values), self.problem, total)

        self.episode_len, self._greedy = None, None
        if getattr(self.env, "host", False):
            self.game = None
            self.problem = Problem(*self.env.sizes())
            self.learner = learner_for(algo, self.config, self.problem, self.total_steps)
            from qlearn.train.marl.host import MarlHostDriver, host_episode_limit

            if self.config.agent == "rnn":
                self.episode_len = host_episode_limit(self.config, self.env)
            key = (program_key(algo, self.config), "host", self.problem, self.total_steps, self.episode_len)
            self.host = MarlHostDriver(self.learner, self.env, self.seeds, self.seed, build, self.values, key,
                                       self.episode_len)
            self.carry = self.host.init(init_keys)
        else:
            self.host = None
            if getattr(self.env, "jax_marl", False):
                self.game, self.jax_env = None, self.env
                env_key = self.env.name
            else:
                self.game = self.env.to_game()
                self.jax_env = CoopJaxEnv(self.game, algo, time_limit=self.config.episode_limit or None)
                env_key = game_digest(self.game)
            # recurrent agents replay whole episodes of episode_len steps (marl.episodes)
            if self.config.agent == "rnn":
                from qlearn.train.marl.episodes import episode_limit

                self.episode_len = episode_limit(self.config, self.game if self.game is not None else self.env)
            self.problem = Problem(self.jax_env.n_agents, self.jax_env.num_actions, self.jax_env.obs_dim,
                                   self.jax_env.state_dim)
            self.learner = learner_for(algo, self.config, self.problem, self.total_steps)
            key = (program_key(algo, self.config), env_key, self.total_steps, options_key())
            self._init, self._run = cached(_PROGRAMS, key, lambda: make_jax_driver(
                self.learner, self.jax_env, build=build, episode_len=self.episode_len))
            self.carry = self._init(init_keys)

    @property
    def done(self) -> bool:
        return self.stopped or self.step >= self.total_steps

    def run_chunk(self) -> dict:
        if self.done:
            raise QLearnError(f"training is finished ({self.step} of {self.steps} steps); nothing left to run.")
        start = time.perf_counter()
        if self.host is None:
            carry, summary = self._run(self.carry, self.run_keys, self.values, self.chunk_index, self.step,
                                       self.chunk_len)
            summary = jax.device_get(summary)
        else:
            carry, summary = self.host.run(self.carry, self.run_keys, self.chunk_index, self.step, self.chunk_len)
        if not bool(np.all(summary["finite"])):
            raise QLearnError(f"training diverged between env steps {self.step} and {self.step + self.chunk_len}: "
                              "the network weights became NaN or infinite; lower learning_rate or set max_grad_norm.")
        self.carry = carry
        self.step += self.chunk_len
        self.chunk_index += 1
        chunk_returns, lengths, counts = self._book_episodes(summary)
        seconds = time.perf_counter() - start
        self.wall_seconds += seconds
        flat = np.concatenate(chunk_returns)
        metrics = {
            "chunk": self.chunk_index,
            "step": self.step,
            "loss": _float(np.mean(summary["loss"])),
            "q_tot_mean": _float(np.mean(summary["q_tot_mean"])),
            "epsilon": float(self.learner.epsilon(self.step)),
            **episode_metrics(flat, lengths, counts),
            "return_per_seed": [_float(r.mean()) if r.size else None for r in chunk_returns],
            "loss_per_seed": [_float(x) for x in np.asarray(summary["loss"])],
            "seconds": seconds,
            "sps": self.chunk_len * self.seeds / max(seconds, 1e-9),
            "wall_seconds": self.wall_seconds,
        }
        if self.game is not None:  # the value of each seed's greedy joint policy now (exact for mlp)
            values = self._greedy_returns(self._params())
            metrics["greedy_return"] = _float(values.mean())
            metrics["greedy_return_per_seed"] = [float(v) for v in values]
        metrics["reward_abs_max"] = _float(np.max(summary["reward_abs_max"]))
        if not self._warned_divergence:
            # the scale from the whole run so far (metrics and episodes survive a checkpoint)
            reward = max((m.get("reward_abs_max") or 0.0 for m in [*self.metrics, metrics]), default=0.0)
            longest = max((int(x.max()) for per in self._lengths for x in per if x.size), default=self.step)
            message = value_bound_warning(self.algo, self.config.divergence_hint, summary["q_tot_mean"], reward,
                                          np.asarray(self.values["gamma"]), longest, self.step)
            if message is not None:
                self._warned_divergence = True
                warnings.warn(message, QLearnWarning, stacklevel=2)
        return self._book_metrics(metrics)

    def _params(self):
        learner_state = self.carry.learner if self.host is None else self.carry.agent.learner
        return jax.device_get(learner_state.params)

    def _greedy_returns(self, params) -> np.ndarray:
        """Undiscounted: by policy evaluation for mlp agents, by playing the greedy policy for
        rnn agents (``marl.episodes.greedy_evaluator``, compiled once per trainer)."""
        if self.episode_len is None:
            return greedy_returns(self.learner, self.jax_env, self.game, params, 1.0)
        if self._greedy is None:
            from qlearn.train.marl.episodes import greedy_evaluator

            self._greedy = greedy_evaluator(self.learner, self.jax_env, self.game, 1.0, self.episode_len)
        return self._greedy(params)

    def result(self) -> MarlRun:
        R, L, counts = self.episode_arrays()
        return MarlRun(algo=self.algo, config=config_dict(self.config), env=self.env_name(), seeds=self.seeds,
                       seed=self.seed, steps=self.step, params=self._params(), episode_returns=R, episode_lengths=L,
                       num_episodes=counts, metrics=list(self.metrics), wall_seconds=self.wall_seconds,
                       game=self.game, problem=self.problem, trainer=self, _host_env=self.env if self.host else None)

    def env_name(self) -> str:
        return self.game.name if self.game is not None else self.env.name

    def _driver(self) -> str:
        return "host" if self.host is not None else "jax" if self.game is not None else "jaxmarl"

    # -- checkpoints ---------------------------------------------------------------------------
    def _meta(self) -> dict:
        return {"kind": "marl", "content": "trainer", "marl_format": MARL_FORMAT, "algo": self.algo,
                "config": config_dict(self.config), "env": self.env_name(), "env_spec": self._env_spec(),
                "driver": self._driver(), "seeds": self.seeds, "seed": self.seed,
                "steps": self.steps, "step": self.step, "chunk_index": self.chunk_index,
                "chunk_steps": self.chunk_steps, "metrics": self.metrics, "wall_seconds": self.wall_seconds,
                "time_limit": getattr(self.game, "time_limit", None)}

    def _env_spec(self):
        if self.host is not None:
            return {"name": self.env.spec_name}
        if self.game is None:
            return {"name": self.env.name}
        return getattr(self.game, "spec", None)

    def checkpoint(self, directory) -> None:
        R, L, counts = self.episode_arrays()
        carry = self.carry if self.host is None else self.carry.agent
        arrays = flatten_tree(carry, "carry/")
        arrays.update({"run_keys": np.asarray(self.run_keys), "returns": R, "lengths": L, "counts": counts})
        if self.game is not None:
            arrays.update(game_arrays(self.game))
        if self.host is not None:
            arrays.update(self.host.checkpoint_arrays(self.carry))
        save_checkpoint(directory, self._meta(), arrays)

    @classmethod
    def restore(cls, directory, env: Any = None, callback=None) -> MarlTrainer:
        meta, arrays = load_checkpoint(directory)
        if meta.get("kind") != "marl" or meta.get("content") != "trainer":
            raise QLearnError(f"'{directory}' holds no marl-training checkpoint.")
        prepare_for_marl(int(meta["seeds"]))
        if env is None:
            env = env_from_meta(meta, arrays)
        trainer = cls(env, meta["algo"], steps=meta["steps"], seeds=meta["seeds"], seed=meta["seed"],
                      callback=callback, chunk_steps=meta["chunk_steps"], **meta["config"])
        if trainer.host is None:
            trainer.carry = jax.tree.map(jnp.asarray, unflatten_tree(trainer.carry, arrays, "carry/"))
        else:
            trainer.carry = trainer.host.restore(trainer.carry, arrays)
        trainer.run_keys = jnp.asarray(arrays["run_keys"])
        trainer.step = int(meta["step"])
        trainer._restore_common(meta, arrays)
        return trainer

    @classmethod
    def load_run(cls, directory, meta: dict, arrays: dict) -> MarlRun:
        if meta.get("content") == "trainer":
            return cls.restore(directory).result()
        return run_from_checkpoint(meta, arrays)
