"""Minimax-Q (Littman 1994) for two-player zero-sum Markov games.

Q(s, a, o) ← (1 − α) Q(s, a, o) + α [r + γ V(s')], then in s the matrix game Q(s, ·, ·) is solved
exactly: V(s) = max_π min_o Σ_a π(a) Q(s, a, o), with π(s) the maximin strategy (and the minimax
strategy of the other player). Both players' policies come from the same table: with
``opponent="self"`` agent 1 is a minimax-Q learner too (on the negated reward its table is
exactly −Qᵀ, so one table holds both — when both start at 0: ``q_init`` q makes agent 1's table
start at −q, optimistic for one player and pessimistic for the other, unlike two learners both
started at q, which is ``foe-q``; docs/algorithms/minimax-q.md); with ``opponent="random"`` it plays uniformly (Littman's
MR). Each agent acts with its strategy, mixed with uniform by ε. The matrix game is solved inside
the jitted update by the simplex method (``qlearn.core.zero_sum``).
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from qlearn.agents.multi.base import GameLearner
from qlearn.agents.tabular.base import LearnerState
from qlearn.core.zero_sum import solve_jax


class MinimaxQ(GameLearner):
    zero_sum_only = True

    def init_tables(self, hyper) -> dict:
        S, (A, B) = self.S, self.actions
        tables = {
            "q": jnp.full((S, A, B), hyper["q_init"], jnp.float32),
            "v": jnp.full((S,), hyper["q_init"], jnp.float32),
            "pi": jnp.full((S, A), 1.0 / A, jnp.float32),
            "pi_opponent": jnp.full((S, B), 1.0 / B, jnp.float32),
        }
        if self.counts:
            tables["n"] = jnp.zeros((S, A * B), jnp.int32)
        return tables

    def policy(self, state, row, mask, hyper, clock):
        t = state.tables
        return self.joint([self.explore(t["pi"][row], 0, hyper, clock),
                           self.explore(t["pi_opponent"][row], 1, hyper, clock)])

    def update(self, state, step, hyper, clock, draws):
        tables, n_after = self.count_visit(state.tables, step)
        a, o = self.unravel(step.action)
        s = step.row
        q, v = tables["q"], tables["v"]
        target = step.reward[0] + step.discount * v[step.next_row]
        alpha = self.step_size(hyper, n_after, clock)
        q = q.at[s, a, o].add(alpha * (target - q[s, a, o]))
        x, y, value = solve_jax(q[s])
        return LearnerState({**tables, "q": q, "v": v.at[s].set(value), "pi": tables["pi"].at[s].set(x),
                             "pi_opponent": tables["pi_opponent"].at[s].set(y)}, state.carry)

    def learned_policy(self, tables, i):
        return np.asarray(tables["pi" if i == 0 else "pi_opponent"], np.float64)
