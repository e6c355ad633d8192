"""Expected Sarsa (van Seijen, van Hasselt, Whiteson & Wiering 2009; Sutton & Barto §6.6).

Q(s, a) ← Q(s, a) + α [r + γ Σ_a' π(a'|s') Q(s', a') − Q(s, a)], with π the agent's own
exploration policy (ε-greedy, softmax or UCB) at the current time.
"""

from __future__ import annotations

from dataclasses import dataclass

from qlearn.agents.tabular.base import Batch, TabularConfig, gather_rows, gather_sa, scatter_add
from qlearn.core.td import expected_sarsa_target


@dataclass(frozen=True)
class ExpectedSarsaConfig(TabularConfig):
    """Expected Sarsa's hyperparameters: the shared tabular ones."""


def acting_values(tables, rows):
    return gather_rows(tables["q"], rows)


def update(tables, b: Batch, alpha):
    q = tables["q"]
    target = expected_sarsa_target(b.reward, b.discount, gather_rows(q, b.next_row), b.next_probs)
    td_error = target - gather_sa(q, b.row, b.action)
    return {**tables, "q": scatter_add(q, b.row, b.action, b.active * alpha * td_error)}
