"""The tabular learners, registered by name."""

from __future__ import annotations

from qlearn.agents.registry import register_algo
from qlearn.agents.tabular.base import TabularConfig
from qlearn.agents.tabular.double_q import DoubleQConfig
from qlearn.agents.tabular.expected_sarsa import ExpectedSarsaConfig
from qlearn.agents.tabular.q_learning import QLearningConfig
from qlearn.agents.tabular.sarsa import SarsaConfig
from qlearn.agents.tabular.ucb_q import UCBQConfig

register_algo("q-learning", QLearningConfig, "Watkins' Q-learning: off-policy TD control toward max_a' Q(s', a').", "tabular")
register_algo("double-q", DoubleQConfig, "Double Q-learning (van Hasselt 2010): two tables against maximization bias.", "tabular")
register_algo("sarsa", SarsaConfig, "Sarsa: on-policy TD control toward Q(s', a') of the next action taken.", "tabular")
register_algo("expected-sarsa", ExpectedSarsaConfig, "Expected Sarsa: TD control toward the policy's expected Q(s', ·).", "tabular")
register_algo("ucb-q", UCBQConfig, "Q-learning with UCB-Hoeffding bonuses (Jin et al. 2018), episodic, horizon H.", "tabular")

__all__ = ["TabularConfig", "QLearningConfig", "DoubleQConfig", "SarsaConfig", "ExpectedSarsaConfig", "UCBQConfig"]
