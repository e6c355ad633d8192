"""Exact planning: optimal values (value iteration, backward induction) and policy evaluation."""

from qlearn.planning.evaluation import evaluate_policy, policy_values
from qlearn.planning.value_iteration import Solution, backward_induction, solve, value_iteration

__all__ = ["Solution", "backward_induction", "evaluate_policy", "policy_values", "solve", "value_iteration"]
