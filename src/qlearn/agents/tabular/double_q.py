"""Double Q-learning (van Hasselt 2010).

Two tables; each step a fair coin picks one to update: with probability ½
Q₁(s, a) ← Q₁(s, a) + α [r + γ Q₂(s', argmax_a Q₁(s', a)) − Q₁(s, a)], else the mirror image.
The agent acts on Q₁ + Q₂; ``run.q`` reports (Q₁ + Q₂)/2. Ties in the target's argmax are
broken at random. Each table keeps its own update count,
so a per-visit step size α = 1/n^ω counts that table's updates, as in the paper.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp

from qlearn.agents.tabular.base import Batch, TabularConfig, gather_rows, gather_sa, scatter_add
from qlearn.core.td import double_q_target


@dataclass(frozen=True)
class DoubleQConfig(TabularConfig):
    """Double Q-learning's hyperparameters: the shared tabular ones."""


def acting_values(tables, rows):
    return gather_rows(tables["q"], rows) + gather_rows(tables["q2"], rows)


def update(tables, b: Batch, alpha_a, alpha_b, u_tie=None):
    """``alpha_a`` is the step size if Q₁ is updated, ``alpha_b`` if Q₂ is; ``u_tie`` breaks
    ties in the target's argmax at random (as the book's protocol asks)."""
    q1, q2 = tables["q"], tables["q2"]
    first = b.coin < 0.5
    n1 = gather_rows(q1, b.next_row)
    n2 = gather_rows(q2, b.next_row)
    select = jnp.where(first, n1, n2)
    evaluate = jnp.where(first, n2, n1)
    target = double_q_target(b.reward, b.discount, select, evaluate, b.next_mask, u_tie)
    current = jnp.where(first, gather_sa(q1, b.row, b.action), gather_sa(q2, b.row, b.action))
    step = b.active * (target - current)
    w1 = jnp.where(first, alpha_a, 0.0)
    w2 = jnp.where(first, 0.0, alpha_b)
    return {**tables, "q": scatter_add(q1, b.row, b.action, w1 * step),
            "q2": scatter_add(q2, b.row, b.action, w2 * step)}
