"""Sarsa (Rummery & Niranjan 1994; Sutton & Barto 2018, §6.4): on-policy TD control.

Q(s, a) ← Q(s, a) + α [r + γ Q(s', a') − Q(s, a)] where a' is the action the agent then takes
in s' (chosen with the exploration rule before this update, as in the book's pseudocode).
"""

from __future__ import annotations

from dataclasses import dataclass

from qlearn.agents.tabular.base import Batch, TabularConfig, gather_rows, gather_sa, scatter_add
from qlearn.core.td import sarsa_target


@dataclass(frozen=True)
class SarsaConfig(TabularConfig):
    """Sarsa's hyperparameters: the shared tabular ones."""


def acting_values(tables, rows):
    return gather_rows(tables["q"], rows)


def update(tables, b: Batch, alpha):
    q = tables["q"]
    target = sarsa_target(b.reward, b.discount, gather_rows(q, b.next_row), b.next_action)
    td_error = target - gather_sa(q, b.row, b.action)
    return {**tables, "q": scatter_add(q, b.row, b.action, b.active * alpha * td_error)}
