"""Deep Q-learning agents: DQN with its extensions as options, PQN, and for continuous actions
NAF, DDPG and TD3, in the deep family.

Every deep agent follows one protocol (``protocol.py``): an actor step and a learner step, with
the replay buffer outside both, so the same agent runs in the jitted driver and the host loop."""

from qlearn.agents.deep.ddpg import DDPGConfig, make_ddpg
from qlearn.agents.deep.dqn import DQNConfig, make_dqn
from qlearn.agents.deep.hdqn import HDQNConfig, make_hdqn
from qlearn.agents.deep.naf import NAFConfig, make_naf
from qlearn.agents.deep.pqn import PQNConfig, make_pqn
from qlearn.agents.deep.protocol import Actor, DeepAgent, Learner, Transition
from qlearn.agents.deep.td3 import TD3Config, make_td3
from qlearn.agents.registry import Family, register_algo, register_family

DEEP = register_family(Family(
    name="deep",
    trainer="qlearn.train.deep.trainer:DeepTrainer",
    description="deep agents on JAX envs (one jitted program) and Gymnasium envs (host loop)",
    budgets=("steps",),
    default_budget=100_000,
    default_seeds=1,
    default_env="CartPole-v1",
    finite_env=False,
    prepare="qlearn.backend:prepare_for_deep",
    resolve="qlearn.train.deep.trainer:resolve_env",
    check="qlearn.train.deep.setup:check_agent",
    sweep_batching="deep",
))

register_algo(
    "dqn",
    DQNConfig,
    "DQN with Double, Dueling, n-step, prioritized replay and C51 as options (Mnih et al. 2015).",
    DEEP,
    make_dqn,
)
register_algo(
    "h-dqn",
    HDQNConfig,
    "h-DQN (Kulkarni et al. 2016): a meta-controller net picks goals, a goal-conditioned DQN controller reaches them.",
    DEEP,
    make_hdqn,
    finite_twin="h-q",  # on a finite env (the paper's hdqn-chain) the tabular h-q runs
)
register_algo(
    "pqn",
    PQNConfig,
    "PQN: parallel envs, LayerNorm, Q(lambda), no replay and no target net (Gallici et al. 2024).",
    DEEP,
    make_pqn,
)

register_algo(
    "naf",
    NAFConfig,
    "NAF: Q = V - (u - mu)'P(u - mu)/2, continuous actions (Gu et al. 2016).",
    DEEP,
    make_naf,
)
register_algo(
    "ddpg",
    DDPGConfig,
    "DDPG: a deterministic actor and one critic, continuous actions (Lillicrap et al. 2016).",
    DEEP,
    make_ddpg,
)
register_algo(
    "td3",
    TD3Config,
    "TD3: clipped double Q, target smoothing, delayed actor, continuous actions (Fujimoto et al. 2018).",
    DEEP,
    make_td3,
)

__all__ = [
    "DEEP", "Actor", "DDPGConfig", "DQNConfig", "DeepAgent", "HDQNConfig", "Learner", "NAFConfig", "PQNConfig",
    "TD3Config", "make_hdqn",
    "Transition", "make_ddpg", "make_dqn", "make_naf", "make_pqn", "make_td3",
]
