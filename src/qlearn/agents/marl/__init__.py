"""Deep cooperative multi-agent value learners — IQL (independent DQN), VDN and QMIX — in the
``marl`` family (trainer ``qlearn.train.marl.trainer.MarlTrainer``): many seeds in one jitted program on
the built-in JAX cooperative tasks (``qlearn.envs.coop``), and the host loop on PettingZoo
parallel envs (``"pettingzoo:MODULE"``)."""

from __future__ import annotations

from qlearn.agents.marl.learner import IQLConfig, MarlConfig, MarlLearner, QMIXConfig, VDNConfig, make_marl_learner
from qlearn.agents.registry import Family, register_algo, register_family

MARL = register_family(Family(
    name="marl",
    trainer="qlearn.train.marl.trainer:MarlTrainer",
    description="deep cooperative multi-agent value learners (IQL, VDN, QMIX), many seeds in one jitted program",
    budgets=("steps",),
    default_budget=10_000,
    default_seeds=8,
    default_env="two-step",
    finite_env=False,
    prepare="qlearn.train.marl.setup:prepare_for_marl",
    resolve="qlearn.train.marl.setup:resolve_marl_env",
    check="qlearn.train.marl.setup:check_marl_env",
))

register_algo("idqn", IQLConfig,
              "IQL with DQN learners: each agent regresses its own Q on the team reward (the QMIX paper's baseline).",
              MARL, make_marl_learner)
register_algo("vdn", VDNConfig, "VDN (Sunehag et al. 2018): Q_tot is the sum of the agents' Q-values.",
              MARL, make_marl_learner)
register_algo("qmix", QMIXConfig,
              "QMIX (Rashid et al. 2018): a monotonic hypernetwork mixer of the agents' Q-values and the state.",
              MARL, make_marl_learner)

__all__ = ["MARL", "IQLConfig", "MarlConfig", "MarlLearner", "QMIXConfig", "VDNConfig", "make_marl_learner"]
