"""What every application env shares: a finite MDP from a field that speaks of costs, prices or
queues, with that field's discount and its classical policies.

An :class:`ApplicationEnv` is a :class:`~qlearn.envs.finite.FiniteEnv` (so ``ql.solve`` gives
its exact optimum and every tabular learner trains on it) with

- ``gamma``: the field's discount, used by ``ql.solve``, ``ql.train``, ``qlearn solve`` and
  ``qlearn train`` when none is given (``qlearn.planning.discount_of``);
- ``baselines() -> {name: policy}``: the field's classical policies, each an ``(S,)`` array of
  actions (or ``(S, A)`` probabilities) that ``ql.evaluate_policy`` takes; ``qlearn solve`` and
  ``qlearn train`` print their exact values beside the optimum (``baseline_values``); a classical
  policy that needs memory (round robin) is evaluated exactly on the env augmented by that
  memory, by ``memory_baseline_values(gamma) -> {name: value}``;
- ``state_names`` / ``action_names``: labels for the printed policies.

Rewards are costs negated where the field speaks of costs.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qlearn.envs.finite import FiniteEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import check_range


class ApplicationEnv(FiniteEnv):
    """A finite MDP with its field's discount and classical policies (the module docstring)."""

    state_names: tuple[str, ...] | None = None
    action_names: tuple[str, ...] | None = None

    def __init__(self, mdp: TabularMDP, name: str, kwargs: dict[str, Any], gamma: float):
        super().__init__(mdp, name=name, spec={"name": name, "kwargs": dict(kwargs)})
        self.gamma = float(check_range("gamma", gamma, 0.0, 1.0))

    def baselines(self) -> dict[str, np.ndarray]:
        """The field's classical policies by name (the module docstring)."""
        return {}


def baseline_values(env: Any, gamma: float) -> dict[str, float]:
    """The exact value from the start distribution of each of ``env.baselines()`` at ``gamma``
    ({} for an env without baselines)."""
    from qlearn.planning.evaluation import evaluate_policy

    baselines = getattr(env, "baselines", None)
    if not callable(baselines):
        return {}
    mdp = env.to_mdp()
    values = {name: float(evaluate_policy(mdp, policy, gamma)) for name, policy in baselines().items()}
    memory = getattr(env, "memory_baseline_values", None)
    return {**values, **(memory(gamma) if callable(memory) else {})}
