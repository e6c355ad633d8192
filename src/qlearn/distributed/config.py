"""Ape-X DQN's Config: DQN's hyperparameters plus what the distributed run needs.

Ape-X (Horgan et al. 2018, "Distributed Prioritized Experience Replay") trains one DQN learner
from the experience of many actors, each exploring with its own fixed ε. Every DQN field keeps
its meaning (the network, the loss, n-step returns, prioritized replay, the target updates) with
one change of unit: ``train_freq``, ``learning_starts`` and ``target_update_interval`` count the
env steps of all actors together. DQN's ε schedule (``exploration_*``) is not used: actor i of N
explores with ε_i = actor_epsilon^(1 + epsilon_alpha·i/(N − 1)) for the whole run.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import ClassVar

from qlearn.agents.deep.common import help_text as _help
from qlearn.agents.deep.dqn import DQNConfig
from qlearn.errors import QLearnError, check_range


@dataclass(frozen=True)
class ApexConfig(DQNConfig):
    learner_algo: ClassVar[str] = "dqn"  # the registered algorithm whose actor and learner Ape-X runs

    prioritized: bool = field(default=True, metadata=_help("Prioritized replay; Ape-X needs it (priorities are what its actors compute)."))
    actors: int = field(default=4, metadata=_help("Actor processes, each with its own ε and num_envs envs."))
    address: str = field(default="", metadata=_help(
        "Ray cluster: '' starts a local Ray, 'auto' joins the local cluster, 'ray://HOST:10001' a remote one.",
        "ADDRESS"))
    actor_epsilon: float = field(default=0.4, metadata=_help("ε of actor 0; actor i explores with actor_epsilon^(1 + epsilon_alpha·i/(N-1))."))
    epsilon_alpha: float = field(default=7.0, metadata=_help("Exponent spread of the actors' ε (the paper's α)."))
    rollout_length: int = field(default=50, metadata=_help("Vector steps an actor runs between sending its items (with their priorities) and fetching new params."))
    publish_interval: int = field(default=4, metadata=_help("Training rounds between two publications of the learner's params to the actors."))
    learner_lag: int = field(default=20_000, metadata=_help(
        "Env steps the actors may run ahead of the learner's replay ratio (gradient_steps per train_freq env steps); 0: never wait (the paper)."))
    snapshot_interval: int = field(default=50_000, metadata=_help("Items added between snapshots of the replay actor, which a restarted replay actor reloads (0: none)."))
    actor_cpus: float = field(default=0.0, metadata=_help("CPUs Ray reserves per actor process; 0: one each if the cluster has them, else an equal share."))
    task_timeout: float = field(default=120.0, metadata=_help("Seconds without any answer from the cluster before the run stops with an error."))

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("actors", self.actors, 1, integer=True)
        if not isinstance(self.address, str):
            raise QLearnError(f"address must be a Ray address such as 'ray://head:10001' (or '' for a local Ray), got {self.address!r}.")
        check_range("actor_epsilon", self.actor_epsilon, 0, 1)
        check_range("epsilon_alpha", self.epsilon_alpha, 0)
        check_range("rollout_length", self.rollout_length, 1, integer=True)
        check_range("publish_interval", self.publish_interval, 1, integer=True)
        check_range("learner_lag", self.learner_lag, 0, integer=True)
        check_range("snapshot_interval", self.snapshot_interval, 0, integer=True)
        check_range("actor_cpus", self.actor_cpus, 0)
        check_range("task_timeout", self.task_timeout, 1)
        if 0 < self.learner_lag < self.train_freq:  # actors would wait for a round that never comes
            raise QLearnError(f"learner_lag must be 0 (no waiting) or at least train_freq ({self.train_freq}), "
                              f"got {self.learner_lag}.")
        if not self.prioritized:
            raise QLearnError("prioritized must be true for apex-dqn: its actors send priorities with their items (use dqn for uniform replay).")
        if self.rollout_length * self.num_envs > self.buffer_size:
            raise QLearnError(f"buffer_size must hold one rollout (rollout_length x num_envs = "
                              f"{self.rollout_length * self.num_envs}), got {self.buffer_size}.")


def actor_epsilons(config: ApexConfig) -> list[float]:
    """ε_i = ε^(1 + α·i/(N − 1)) for i = 0..N−1 (Horgan et al. 2018, section 4.1); one actor: ε."""
    n = config.actors
    return [config.actor_epsilon ** (1.0 + config.epsilon_alpha * i / max(n - 1, 1)) for i in range(n)]


def dqn_config(config: ApexConfig, epsilon: float | None = None) -> DQNConfig:
    """The DQN Config an Ape-X process builds its DQN agent from: one env stream (``num_envs``
    = 1, so ``step`` counts env steps of all actors, the unit of train_freq and
    target_update_interval) for the learner and the replay; for an actor (``epsilon`` given) its
    own ``num_envs`` and a constant ε."""
    dqn_fields = {f.name for f in dataclasses.fields(DQNConfig)}
    values = {k: v for k, v in dataclasses.asdict(config).items() if k in dqn_fields}
    if epsilon is None:
        values["num_envs"] = 1
    else:
        values.update(exploration_initial_eps=epsilon, exploration_final_eps=epsilon, random_warmup=False)
    return DQNConfig(**values)
