"""Tabular Q-learning (Watkins 1989; Watkins & Dayan 1992).

Q(s, a) ← Q(s, a) + α [r + γ max_a' Q(s', a') − Q(s, a)], bootstrapping only while the episode
has not terminated (a time-limit truncation still bootstraps).
"""

from __future__ import annotations

from dataclasses import dataclass

from qlearn.agents.tabular.base import LearnerState, TabularConfig, TabularLearner
from qlearn.core.td import q_learning_target


@dataclass(frozen=True)
class QLearningConfig(TabularConfig):
    """Q-learning's hyperparameters: the shared tabular ones."""


class QLearning(TabularLearner):
    config_cls = QLearningConfig
    values_in_hyper = True

    def update(self, state, step, hyper, clock, draws):
        tables, n_after = self.count_visit(state.tables, step)
        q = tables["q"]
        target = q_learning_target(step.reward, step.discount, q[step.next_row], step.next_mask)
        q = self.td_update(q, step, self.step_size(hyper, n_after, clock), target)
        return LearnerState({**tables, "q": q}, state.carry)
