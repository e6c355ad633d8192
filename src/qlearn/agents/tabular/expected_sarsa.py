"""Expected Sarsa (van Seijen, van Hasselt, Whiteson & Wiering 2009; Sutton & Barto §6.6).

Q(s, a) ← Q(s, a) + α [r + γ Σ_a' π(a'|s') Q(s', a') − Q(s, a)], with π the agent's own
exploration policy (ε-greedy, softmax or UCB) at the current time.
"""

from __future__ import annotations

from dataclasses import dataclass

from qlearn.agents.tabular.base import LearnerState, TabularConfig, TabularLearner
from qlearn.core.td import expected_sarsa_target


@dataclass(frozen=True)
class ExpectedSarsaConfig(TabularConfig):
    """Expected Sarsa's hyperparameters: the shared tabular ones."""


class ExpectedSarsa(TabularLearner):
    config_cls = ExpectedSarsaConfig
    values_in_hyper = True

    def update(self, state, step, hyper, clock, draws):
        next_probs = self.policy(state, step.next_row, step.next_mask, hyper, clock)
        tables, n_after = self.count_visit(state.tables, step)
        q = tables["q"]
        target = expected_sarsa_target(step.reward, step.discount, q[step.next_row], next_probs)
        q = self.td_update(q, step, self.step_size(hyper, n_after, clock), target)
        return LearnerState({**tables, "q": q}, state.carry)
