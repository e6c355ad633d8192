"""Distributed Q-learning on Ray: Ape-X DQN (Horgan et al. 2018) as the ``distributed`` family.

Importing this package registers the family and ``apex-dqn`` and imports nothing heavy: Ray is
imported when a run starts (``pip install "qlearn[distributed]"``; without it the run says so in
one sentence). ``config.py`` (ApexConfig, the actors' ε), ``apex.py`` (the actor and replay
processes), ``cluster.py`` (connecting to Ray), ``trainer.py`` (the learner and the trainer)."""

from qlearn.agents.registry import Family, register_algo, register_family
from qlearn.distributed.config import ApexConfig, actor_epsilons

DISTRIBUTED = register_family(Family(
    name="distributed",
    trainer="qlearn.distributed.trainer:ApexTrainer",
    description="Ape-X: actor processes, a replay actor and a JAX learner on Ray (pip install \"qlearn[distributed]\")",
    budgets=("steps",),
    default_budget=100_000,
    default_seeds=1,
    default_env="CartPole-v1",
    finite_env=False,
    prepare="qlearn.backend:prepare_for_deep",
    resolve="qlearn.train.deep.trainer:resolve_env",
    check="qlearn.distributed.trainer:check_env",
))

register_algo(
    "apex-dqn",
    ApexConfig,
    "Ape-X DQN: many actors with their own ε, prioritized replay in its own process, one learner, on Ray "
    "(Horgan et al. 2018).",
    DISTRIBUTED,
    None,  # the trainer builds DQN's agent itself (qlearn.distributed.trainer)
)

__all__ = ["DISTRIBUTED", "ApexConfig", "actor_epsilons"]
