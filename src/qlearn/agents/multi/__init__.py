"""The multi-agent tabular learners, registered by name in the games family."""

from __future__ import annotations

from qlearn.agents.multi.base import GameConfig, GameLearner
from qlearn.agents.multi.ce_q import CorrelatedQ
from qlearn.agents.multi.fof import FoeQ, FriendQ
from qlearn.agents.multi.iql import IndependentQ
from qlearn.agents.multi.minimax_q import MinimaxQ
from qlearn.agents.multi.nash_q import NashQ
from qlearn.agents.registry import Family, register_algo, register_family

GAMES = register_family(Family(
    name="games",
    trainer="qlearn.train.games.trainer:GameTrainer",
    description="multi-agent tabular learners on finite Markov games, many seeds in one jitted program",
    budgets=("steps", "episodes"),
    default_budget=100_000,
    default_seeds=16,
    default_env="littman-soccer",
    finite_env=False,  # its env is a Markov game, resolved by resolve_game (not a finite MDP)
    prepare="qlearn.backend:prepare_for_tabular",
    resolve="qlearn.train.games.trainer:resolve_game",
    check="qlearn.train.games.trainer:check_game",
    sweep_batching="tabular",
))


def register_game_learner(name: str, learner: type[GameLearner], description: str) -> None:
    register_algo(name, learner.config_cls, description, GAMES, learner)


register_game_learner("minimax-q", MinimaxQ,
                      "Minimax-Q (Littman 1994): two-player zero-sum games, an exact matrix-game solve per update.")
register_game_learner("iql", IndependentQ,
                      "Independent Q-learning: each agent learns on its own actions and reward, ignoring the others.")
register_game_learner("friend-q", FriendQ,
                      "Friend-Q (Littman 2001): two agents, each values a state by the best joint action of its own Q.")
register_game_learner("foe-q", FoeQ,
                      "Foe-Q (Littman 2001): two agents, each values a state by the minimax value of its own Q.")
register_game_learner("ce-q", CorrelatedQ,
                      "Correlated-Q (Greenwald & Hall 2003): two agents, a correlated equilibrium per update (four objectives).")
register_game_learner("nash-q", NashQ,
                      "Nash-Q (Hu & Wellman 2003): two agents, a Nash equilibrium of (Q_0, Q_1) in each update.")

__all__ = ["GAMES", "CorrelatedQ", "FoeQ", "FriendQ", "GameConfig", "GameLearner", "IndependentQ", "MinimaxQ", "NashQ", "register_game_learner"]
