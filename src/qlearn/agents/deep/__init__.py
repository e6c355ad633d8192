"""Deep Q-learning agents: DQN with its extensions as options, and PQN."""

from qlearn.agents.deep.common import DeepAgent, EnvInfo, Transition
from qlearn.agents.deep.dqn import DQNConfig, make_dqn
from qlearn.agents.deep.pqn import PQNConfig, make_pqn
from qlearn.agents.registry import register_algo

register_algo(
    "dqn",
    DQNConfig,
    "DQN with Double, Dueling, n-step, prioritized replay and C51 as options (Mnih et al. 2015).",
    "deep",
)
register_algo(
    "pqn",
    PQNConfig,
    "PQN: parallel envs, LayerNorm, Q(lambda), no replay and no target net (Gallici et al. 2024).",
    "deep",
)

AGENT_BUILDERS = {"dqn": make_dqn, "pqn": make_pqn}

__all__ = ["AGENT_BUILDERS", "DQNConfig", "DeepAgent", "EnvInfo", "PQNConfig", "Transition", "make_dqn", "make_pqn"]
