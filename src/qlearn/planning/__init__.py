"""Exact planning: optimal values (value iteration, backward induction), policy evaluation, and
learned policies compared against the optimum (``compare``)."""

from qlearn.planning.compare import exact_values, first_step, optimal_length, optimal_return, stationary_q
from qlearn.planning.evaluation import evaluate_policy, policy_values
from qlearn.planning.value_iteration import Solution, backward_induction, solve, value_iteration

__all__ = [
    "Solution",
    "backward_induction",
    "evaluate_policy",
    "exact_values",
    "first_step",
    "optimal_length",
    "optimal_return",
    "policy_values",
    "solve",
    "stationary_q",
    "value_iteration",
]
