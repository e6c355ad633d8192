"""Ape-X DQN on Ray (Horgan et al. 2018): the trainer, which is also the learner.

:class:`ApexTrainer` is the distributed family's trainer (the registry's protocol: ``run_chunk``,
``done``, ``step``, ``run``, ``result``, ``checkpoint``, ``restore``, ``load_run``). It connects
to Ray (``cluster.connect``), starts one replay actor and ``actors`` actor processes
(``apex.ReplayServer``, ``apex.ActorWorker``) and runs DQN's learner step
(``agent.learner.update``, jitted) in this process: it samples a round of ``gradient_steps``
minibatches from the replay actor (the next round is requested before this one trains),
updates, sends the TD errors back as priorities, and every ``publish_interval`` rounds puts its
learner state in Ray's object store, which the actors fetch with their next rollout.

Budget and pace: ``steps`` counts the env steps of all actors. The learner trains
``gradient_steps`` per ``train_freq`` env steps collected (after ``learning_starts``), as DQN;
actors wait when they are more than ``learner_lag`` env steps ahead of that (0: never, as in the
paper). When the budget is collected, one last chunk (no new env steps) trains the rounds the
collected steps still allow, if any.

Faults: an actor whose task fails (its process died, ``ray.kill``) is replaced by a fresh one
with the same index and ε (``actors_replaced`` counts them); the replay actor is restarted by
Ray (``max_restarts``) from its last snapshot; no answer from anything for ``task_timeout``
seconds is an error. ``checkpoint(dir)`` keeps the learner state, the replay buffer and the
counters, and ``restore(dir)`` resumes from them with fresh actors: Ape-X is asynchronous (what
the learner samples depends on which actor answered first), so runs are not bit-identical;
the learner step itself is, given its batches.
"""

from __future__ import annotations

import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.deep.common import config_dict
from qlearn.agents.deep.dqn import make_dqn
from qlearn.backend import prepare_for_deep
from qlearn.distributed import cluster
from qlearn.distributed.apex import ActorWorker, ReplayServer, values_of
from qlearn.distributed.config import ApexConfig, actor_epsilons, dqn_config
from qlearn.errors import QLearnError, QLearnWarning
from qlearn.io.checkpoint import flatten_tree, load_checkpoint, save_checkpoint, unflatten_tree
from qlearn.train import compile as _compile
from qlearn.train.compile import jit
from qlearn.train.contract import episode_metrics
from qlearn.train.trainer import TrainerBase
from qlearn.train.deep.trainer import DeepRun, resolve_env
from qlearn.train.deep.run import run_from_checkpoint
from qlearn.train.deep.setup import agent_builder

APEX_FORMAT = 1
QUEUED = 2  # run() tasks queued per actor: it starts the next rollout while the driver trains
DEFAULT_CHUNK_STEPS = 10_000


def make_apex_config(hyperparameters: dict[str, Any]) -> ApexConfig:
    from qlearn.agents.registry import make_config

    return make_config("apex-dqn", hyperparameters)


def check_env(algo: str, config: ApexConfig, env: Any) -> None:
    """For the CLI, before it writes anything: Ray is there, and DQN can act in ``env``."""
    cluster.require_ray()
    make_dqn(dqn_config(config), resolve_env(env).spec, 1)


@dataclass
class ApexRun(DeepRun):
    """A :class:`~qlearn.train.deep.run.DeepRun` of the DQN network an Ape-X run trained:
    ``algo`` and ``config`` are that network's DQN ones (so predict, q_values, evaluate and
    the plots are the deep family's), ``apex`` is what trained it (``algo`` "apex-dqn", its
    whole config, the actors' ε, actors replaced, learner rounds)."""

    apex: dict = field(default_factory=dict)

    kind = "distributed"

    def save(self, directory) -> None:
        super().save(directory)
        meta, arrays = load_checkpoint(directory)
        save_checkpoint(directory, {**meta, "kind": "distributed", "apex_format": APEX_FORMAT, "apex": self.apex}, arrays)


class ApexTrainer(TrainerBase):
    """Ape-X DQN over Ray; see the module docstring."""

    kind = "distributed"  # the family's name, recorded in checkpoints

    def __init__(self, env: Any, algo: str = "apex-dqn", *, steps: int | None = None, seeds: int | None = None, seed: int = 0,
                 callback: Callable[[Any, dict], Any] | None = None, chunk_steps: int | None = None,
                 **hyperparameters: Any) -> None:
        prepare_for_deep(1)
        if seeds is None:
            seeds = self.default_seeds()
        if seeds != 1:
            raise QLearnError(f"seeds must be 1 for apex-dqn (its actors are its parallelism; run it again for "
                              f"another seed), got {seeds!r}.")
        self._check_budget("apex-dqn (env steps of all actors together)", steps, seeds, seed, chunk_steps,
                           DEFAULT_CHUNK_STEPS, callback)
        self.algo = algo
        self.config = make_apex_config(hyperparameters)
        self.env = resolve_env(env)
        self.learner_config = dqn_config(self.config)
        self.agent = make_dqn(self.learner_config, self.env.spec, self.steps)
        self.epsilons = actor_epsilons(self.config)
        init_key, self.run_key = jax.random.split(jax.random.PRNGKey(self.seed))
        self.learner_state = self.agent.learner.init(init_key)
        # DQN's learner step built from the run-time values (inputs, not constants: apex.py)
        build = agent_builder(ApexConfig.learner_algo, self.learner_config, self.env.spec, self.steps)
        self._values = values_of(self.learner_config)
        self._update = jit(lambda values, *args: build(values).learner.update(*args))
        self.env_steps = 0  # collected by all actors
        self.rounds = 0  # learner rounds (gradient_steps minibatches each)
        self.replaced = 0
        self.chunk_index = 0
        self.metrics: list[dict] = []
        self.returns: list[float] = []
        self.lengths: list[int] = []
        self.wall_seconds = 0.0
        self._initial_replay: dict | None = None
        self._ray = None
        self._unanswered = False  # the cluster stopped answering: close() asks it nothing more

    # -- the cluster ---------------------------------------------------------------------------
    def _start(self) -> None:
        ray = cluster.require_ray()
        self._owns_ray = cluster.connect(self.config.address, self.config.task_timeout)
        self._ray = ray
        n = self.config.actors
        share = cluster.cpus_per_actor(self.config, n + 1)
        self._cpus = share
        self._config_json = config_dict(self.config)
        self._snapshot_dir = tempfile.mkdtemp(prefix="qlearn-apex-replay-")
        initial = None if self._initial_replay is None else ray.put(self._initial_replay)
        self.replay = ray.remote(ReplayServer).options(num_cpus=share, max_restarts=-1, max_task_retries=-1).remote(
            self._config_json, self.env.spec.to_json(), self.steps, self.seed, self._snapshot_dir, initial,
            dict(_compile.COMPILER_OPTIONS), jax.config.jax_compilation_cache_dir)
        self._initial_replay = None
        self._publish()
        self._incarnation = [0] * n
        self._actors: list[Any] = [None] * n
        self._pending: dict[Any, tuple[int, int]] = {}  # task -> (actor index, incarnation)
        self._idle: list[int] = []  # actors with fewer than QUEUED tasks, once per missing task
        for i in range(n):
            self._spawn(i)
        self._prefetch = None
        self._last_answer = time.monotonic()

    def _spawn(self, i: int) -> None:
        ray = self._ray
        gym_env = self.env.gym_env if self.env.name is None else None
        # a resumed run's actors are new processes: their streams differ from the first ones'
        incarnation = self._incarnation[i] + 1000 * self.chunk_index
        self._actors[i] = ray.remote(ActorWorker).options(num_cpus=self._cpus, max_restarts=0).remote(
            i, self.epsilons[i], self._config_json, self.env.name, self.env.spec.to_json(), self.steps, self.seed,
            incarnation, self.replay, gym_env, dict(_compile.COMPILER_OPTIONS), jax.config.jax_compilation_cache_dir)
        for _ in range(QUEUED):
            self._submit(i)

    def _submit(self, i: int) -> None:
        self._pending[self._actors[i].run.remote(self._params_ref)] = (i, self._incarnation[i])

    def _publish(self) -> None:
        self._params_ref = self._ray.put(jax.device_get(self.learner_state))

    def _replace(self, i: int) -> None:
        try:
            self._ray.kill(self._actors[i])
        except (self._ray.exceptions.RayError, ValueError):  # it is gone already
            pass
        self.replaced += 1
        self._incarnation[i] += 1
        self._spawn(i)

    def _get(self, ref: Any, what: str) -> Any:
        try:
            return self._ray.get(ref, timeout=self.config.task_timeout)
        except self._ray.exceptions.GetTimeoutError:
            self._unanswered = True
            raise QLearnError(f"the Ray cluster did not answer within {self.config.task_timeout:g} s ({what}); "
                              "check it with 'ray status'.") from None

    def close(self) -> None:
        """Stop the actors and the replay actor (and the local Ray this trainer started)."""
        if self._ray is None:
            return
        if not self._unanswered:  # kept, so this trainer can still checkpoint or go on (with a new cluster)
            try:
                self._initial_replay = self._get(self.replay.arrays.remote(), "fetching the replay buffer")
            except (QLearnError, self._ray.exceptions.RayError) as e:  # a dead cluster
                warnings.warn(f"the replay buffer could not be fetched before Ray stopped ({e}); a checkpoint "
                              "written from here on keeps the one the last checkpoint fetched.", QLearnWarning,
                              stacklevel=2)
            try:
                self._get(self.replay.discard_snapshots.remote(), "removing the replay snapshots")
            except (QLearnError, self._ray.exceptions.RayError) as e:
                warnings.warn(f"the replay actor's snapshot files were not removed ({e}).", QLearnWarning,
                              stacklevel=2)
        for handle in [*self._actors, self.replay]:
            try:
                self._ray.kill(handle)
            except (self._ray.exceptions.RayError, ValueError):  # gone already
                pass
        if self._owns_ray:
            self._ray.shutdown()
        self._ray = None

    # -- pace ----------------------------------------------------------------------------------
    def _rounds_allowed(self) -> int:
        c = self.config
        if self.env_steps == 0 or c.gradient_steps == 0:
            return 0
        return max((self.env_steps - c.learning_starts) // c.train_freq, 0) if self.env_steps > c.learning_starts else 0

    def _may_act(self) -> bool:
        c = self.config
        if self.env_steps >= self.steps:
            return False
        behind = self.env_steps - (c.learning_starts + self.rounds * c.train_freq)
        return c.learner_lag == 0 or behind < c.learner_lag

    # -- one chunk -----------------------------------------------------------------------------
    @property
    def step(self) -> int:
        return self.env_steps

    @property
    def done(self) -> bool:
        return self.stopped or (self.env_steps >= self.steps and self.rounds >= self._rounds_allowed())

    def _collect(self, timeout: float, chunk_returns: list) -> None:
        ray = self._ray
        if not self._pending:
            return
        ready, _ = ray.wait(list(self._pending), num_returns=1, timeout=timeout)
        if ready:
            ready, _ = ray.wait(list(self._pending), num_returns=len(self._pending), timeout=0)
        for ref in ready:
            i, incarnation = self._pending.pop(ref)
            try:
                stats = ray.get(ref)
            except (ray.exceptions.RayActorError, ray.exceptions.ActorDiedError, ray.exceptions.WorkerCrashedError):
                if incarnation == self._incarnation[i]:  # its other queued task fails too: one replacement
                    self._idle = [j for j in self._idle if j != i]
                    self._replace(i)
                continue
            self._last_answer = time.monotonic()
            self.env_steps += stats["env_steps"]
            self.returns += stats["returns"]
            self.lengths += stats["lengths"]
            chunk_returns += stats["returns"]
            self._idle.append(i)
        while self._idle and self._may_act():
            self._submit(self._idle.pop(0))
        if self._pending and time.monotonic() - self._last_answer > self.config.task_timeout:
            self._unanswered = True
            raise QLearnError(f"no actor has reported for {self.config.task_timeout:g} s; the Ray cluster is not "
                              "running them (check it with 'ray status').")

    def _train_round(self, learned: list) -> None:
        if self._prefetch is None:
            self._prefetch = self.replay.sample.remote(self.env_steps, self.rounds)
        batch, idx, weights = self._get(self._prefetch, "sampling the replay actor")
        self._prefetch = None
        if self.rounds + 1 < self._rounds_allowed():  # the next round's batches come while this one trains
            self._prefetch = self.replay.sample.remote(self.env_steps, self.rounds + 1)
        key = jax.random.fold_in(self.run_key, self.rounds)
        self.learner_state, td, metrics = self._update(self._values, self.learner_state, batch, jnp.asarray(weights), key,
                                                       jnp.int32(self.env_steps))
        self.replay.update_priorities.remote(idx, np.asarray(td))
        metrics = {k: float(v) for k, v in jax.device_get(metrics).items()}
        if not all(np.isfinite(v) for v in metrics.values()):
            raise QLearnError(f"training diverged at env step {self.env_steps}: the loss became NaN or infinite; "
                              "lower learning_rate or set max_grad_norm.")
        learned.append(metrics)
        self.rounds += 1
        if self.rounds % self.config.publish_interval == 0:
            self._publish()

    def run_chunk(self) -> dict:
        if self.done:
            raise QLearnError(f"training is finished ({self.step} of {self.steps} steps); nothing left to run.")
        if self._ray is None:
            self._start()
        start, steps0, rounds0 = time.perf_counter(), self.env_steps, self.rounds
        target = min(self.env_steps + self.chunk_steps, self.steps)
        learned: list[dict] = []
        chunk_returns: list[float] = []
        lengths0 = len(self.lengths)
        collecting = self.env_steps < self.steps  # else this is the last chunk: the rounds the steps still allow
        while (self.env_steps < target) if collecting else (self.rounds < self._rounds_allowed()):
            can_train = self.rounds < self._rounds_allowed()
            self._collect(0.0 if can_train else min(1.0, self.config.task_timeout), chunk_returns)
            if can_train:
                self._train_round(learned)
        if self.env_steps >= self.steps:
            self._publish()
        elapsed = time.perf_counter() - start
        self.wall_seconds += elapsed
        self.chunk_index += 1
        mean = (lambda xs: float(np.mean(xs)) if xs else None)  # noqa: E731
        metrics = {
            "chunk": self.chunk_index,
            "step": self.env_steps,
            **{k: mean([m[k] for m in learned]) for k in ("loss", "q_mean")},
            **episode_metrics(chunk_returns, self.lengths[lengths0:], [len(self.returns)]),
            "return_per_seed": [mean(chunk_returns)],
            "learner_rounds": self.rounds,
            "gradient_steps": self.rounds * self.config.gradient_steps,
            "sps": (self.env_steps - steps0) / elapsed if elapsed > 0 else None,
            "seconds": elapsed,
            "updates_per_second": (self.rounds - rounds0) * self.config.gradient_steps / elapsed if elapsed > 0 else None,
            "actors": self.config.actors,
            "actors_replaced": self.replaced,
            "wall_seconds": self.wall_seconds,
        }
        return self._book_metrics(metrics)

    # -- results -------------------------------------------------------------------------------
    def result(self) -> ApexRun:
        n = len(self.returns)
        params = jax.tree.map(lambda x: np.asarray(x)[None], jax.device_get(self.agent.learner.actor_params(self.learner_state)))
        return ApexRun(
            algo=ApexConfig.learner_algo, config=config_dict(self.learner_config), env=self.env.name, env_spec=self.env.spec, seeds=1,
            seed=self.seed, steps=self.env_steps, params=params,
            episode_returns=np.asarray(self.returns, np.float32).reshape(1, n),
            episode_lengths=np.asarray(self.lengths, np.int64).reshape(1, n), num_episodes=np.array([n]),
            metrics=list(self.metrics), wall_seconds=self.wall_seconds, _env_handle=self.env, apex=self._apex_info(),
        )

    def _apex_info(self) -> dict:
        return {"algo": self.algo, "config": config_dict(self.config), "actors": self.config.actors,
                "epsilons": self.epsilons, "actors_replaced": self.replaced, "learner_rounds": self.rounds}

    @classmethod
    def load_run(cls, directory, meta: dict, arrays: dict) -> ApexRun:
        if meta.get("content") == "trainer":
            return cls.restore(directory).result()
        run = run_from_checkpoint(meta, arrays)
        return ApexRun(**{k: getattr(run, k) for k in run.__dataclass_fields__ if k != "_cache"}, apex=meta["apex"])

    # -- checkpoints ---------------------------------------------------------------------------
    def checkpoint(self, directory) -> None:
        """The learner state, the replay buffer (fetched from the replay actor), the counters and
        the episodes: what ``restore`` resumes from. The actors' envs are not kept."""
        arrays = flatten_tree(jax.device_get(self.learner_state), "learner/")
        if self._ray is not None:
            arrays.update(self._get(self.replay.arrays.remote(), "fetching the replay buffer"))
        elif self._initial_replay is not None:
            arrays.update(self._initial_replay)
        arrays.update({"returns": np.asarray(self.returns, np.float32), "lengths": np.asarray(self.lengths, np.int64),
                       "run_key": np.asarray(self.run_key)})
        meta = {
            "kind": self.kind, "content": "trainer", "apex_format": APEX_FORMAT, "algo": self.algo,
            "config": config_dict(self.config), "env": self.env.name, "env_spec": self.env.spec.to_json(),
            "seeds": 1, "seed": self.seed, "steps": self.steps, "step": self.env_steps, "rounds": self.rounds,
            "replaced": self.replaced, "chunk_index": self.chunk_index, "chunk_steps": self.chunk_steps,
            "metrics": self.metrics, "wall_seconds": self.wall_seconds,
        }
        save_checkpoint(directory, meta, arrays)

    @classmethod
    def restore(cls, directory, env: Any = None, callback=None) -> ApexTrainer:
        meta, arrays = load_checkpoint(directory)
        if meta.get("kind") != "distributed" or meta.get("content") != "trainer":
            raise QLearnError(f"'{directory}' holds no apex-dqn training checkpoint.")
        if env is None and meta["env"] is None:
            raise QLearnError("this checkpoint was trained on a gymnasium.Env object; pass env= to restore it.")
        trainer = cls(env if env is not None else meta["env"], meta["algo"], steps=meta["steps"], seed=meta["seed"],
                      callback=callback, chunk_steps=meta["chunk_steps"], **meta["config"])
        trainer.learner_state = jax.tree.map(jnp.asarray, unflatten_tree(trainer.learner_state, arrays, "learner/"))
        trainer._initial_replay = {k: v for k, v in arrays.items() if k.startswith("replay/")}
        trainer.run_key = jnp.asarray(arrays["run_key"])
        trainer.returns, trainer.lengths = list(map(float, arrays["returns"])), list(map(int, arrays["lengths"]))
        trainer.env_steps, trainer.rounds = int(meta["step"]), int(meta["rounds"])
        trainer.replaced = int(meta["replaced"])
        trainer._restore_common(meta, arrays)
        return trainer
