"""Tabular Q-learning (Watkins 1989; Watkins & Dayan 1992).

Q(s, a) ← Q(s, a) + α [r + γ max_a' Q(s', a') − Q(s, a)], bootstrapping only while the episode
has not terminated (a time-limit truncation still bootstraps).
"""

from __future__ import annotations

from dataclasses import dataclass

from qlearn.agents.tabular.base import Batch, TabularConfig, gather_rows, gather_sa, scatter_add
from qlearn.core.td import q_learning_target


@dataclass(frozen=True)
class QLearningConfig(TabularConfig):
    """Q-learning's hyperparameters: the shared tabular ones."""


def acting_values(tables, rows):
    return gather_rows(tables["q"], rows)


def update(tables, b: Batch, alpha):
    q = tables["q"]
    target = q_learning_target(b.reward, b.discount, gather_rows(q, b.next_row), b.next_mask)
    td_error = target - gather_sa(q, b.row, b.action)
    return {**tables, "q": scatter_add(q, b.row, b.action, b.active * alpha * td_error)}
