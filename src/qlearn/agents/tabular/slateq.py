"""SlateQ (Ie et al. 2019): Q-learning over slates through item-wise values.

A slate env (``recommendation``) shows a slate A of documents; the user clicks one document i,
or none, with a known probability P(i | s, A) (the env's choice model, ``env.slate_model()``).
When the reward and the next state depend on the slate only through what is clicked, the slate's
value decomposes exactly as Q(s, A) = Σ_{i ∈ A ∪ {none}} P(i | s, A)·Q̄(s, i) (the paper's
Proposition 1), and SlateQ learns the item-wise Q̄ instead of a value per slate:

    Q̄(s, i) ← Q̄(s, i) + α [r + γ max_{A'} Σ_j P(j | s', A')·Q̄(s', j) − Q̄(s, i)]

for the document i the user clicked (or "none"), read here from the next state (the env's
state records the last click). The max over slates is exact: the env's slates are few and
enumerated (the paper solves it by a linear program over fractional slates; with C(6, 2) = 15
slates enumeration is the same answer). The agent acts ε-greedily on the slates' decomposed
values, so ``run.q`` is Q(s, A) and every tabular tool (exact evaluation, plots) reads it as
Q-learning's. One Q̄ per (state, document) instead of one Q per (state, slate): the table has
docs + 1 columns against C(docs, slate) for Q-learning over whole slates.
"""

from __future__ import annotations

from dataclasses import dataclass

import jax.numpy as jnp
import numpy as np

from qlearn.agents.tabular.base import LearnerState, Problem, TabularConfig, TabularLearner
from qlearn.errors import QLearnError


@dataclass(frozen=True)
class SlateQConfig(TabularConfig):
    """SlateQ's hyperparameters: the shared tabular ones (the choice model comes from the env)."""


class SlateQ(TabularLearner):
    config_cls = SlateQConfig
    values_in_hyper = True

    def __init__(self, config: SlateQConfig, problem: Problem) -> None:
        super().__init__(config, problem)
        model = getattr(problem.env, "slate_model", None)
        if model is None:
            name = getattr(problem.env, "name", type(problem.env).__name__)
            raise QLearnError(f"slateq needs a slate env with a user choice model (e.g. 'recommendation'), got {name!r}.")
        choice, clicked = model()
        self.choice = np.asarray(choice, np.float32)  # (A, items): P(click i | slate), the last item: none
        self.clicked = np.asarray(clicked, np.int32)  # (S,): the item whose click led to each state
        self.items = self.choice.shape[1]
        if self.choice.shape[0] != self.A or self.clicked.shape != (self.S,):
            raise QLearnError(f"the env's slate model has shapes {self.choice.shape} and {self.clicked.shape}; "
                              f"slateq needs ({self.A}, items) and ({self.S},).")
        if config.exploration == "ucb":
            raise QLearnError("slateq explores by epsilon-greedy or softmax over slates, got exploration='ucb' "
                              "(its counts are per document, not per slate).")

    @property
    def static_key(self) -> tuple:
        # the choice model is a constant of the compiled program: runs on different models compile apart
        return (*super().static_key, self.choice.tobytes(), self.clicked.tobytes())

    def init_tables(self, hyper):
        tables = {"qbar": jnp.full((self.rows, self.items), hyper["q_init"], jnp.float32)}
        if self.counts:
            tables["n"] = jnp.zeros((self.rows, self.items), jnp.int32)
        return tables

    def acting_values(self, tables, row):
        return self._slate_values(tables["qbar"][row])

    def _slate_values(self, qbar_row):
        return jnp.asarray(self.choice) @ qbar_row  # (A,): Σ_i P(i | A)·Q̄(s, i)

    def update(self, state, step, hyper, clock, draws):
        tables = state.tables
        item = jnp.asarray(self.clicked)[step.next_row]
        if self.counts:
            n = tables["n"].at[step.row, item].add(1)
            tables, n_after = {**tables, "n": n}, n[step.row, item]
        else:
            n_after = jnp.int32(1)
        qbar = tables["qbar"]
        values = self._slate_values(qbar[step.next_row])
        best = jnp.max(jnp.where(step.next_mask, values, -jnp.inf))
        target = step.reward + step.discount * jnp.where(jnp.isfinite(best), best, 0.0)
        alpha = self.step_size(hyper, n_after, clock)
        qbar = qbar.at[step.row, item].add(alpha * (target - qbar[step.row, item]))
        return LearnerState({**tables, "qbar": qbar}, state.carry)

    def q_values(self, tables):
        qbar = np.asarray(tables["qbar"], np.float64)  # (seeds, S, items)
        return np.einsum("ksi,ai->ksa", qbar, self.choice.astype(np.float64))
