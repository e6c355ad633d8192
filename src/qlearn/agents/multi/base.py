"""What the multi-agent tabular learners share.

A game learner is a :class:`~qlearn.agents.tabular.base.TabularLearner` of the joint action: the
engine (``qlearn.train.tabular.engine``) runs a game lowered to its joint-action MDP, so the
learner's ``policy`` returns the distribution of the joint action ``a = ravel(a_1, ..., a_n)``
(the product of the agents' own distributions: they act independently) and its ``update`` gets
the joint action and the reward vector (one entry per agent). Each agent's mixed strategy is
``agent_policy(tables, i)``; ``run.policy(agent=i)`` reports it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp
import numpy as np

from qlearn.agents.tabular.base import TabularLearner, config_to_dict, f32
from qlearn.core import schedules
from qlearn.errors import check_range, unknown_name


@dataclass(frozen=True)
class GameConfig:
    """Hyperparameters shared by the game learners (defaults: Littman 1994's soccer runs)."""

    alpha: Any = field(default="exponential:1.0,0.01,0.9999954", metadata={
        "help": "Step size: a number in (0, 1], a schedule such as 'exponential:1.0,0.01,0.9999954' "
                "(Littman's decay) or 'poly:ω' for α = 1/n(s,a)^ω."})
    gamma: float = field(default=0.9, metadata={"help": "Discount factor in [0, 1)."})
    epsilon: Any = field(default=0.2, metadata={
        "help": "Probability that an agent acts uniformly at random (Littman's explor): a number or a schedule."})
    q_init: float = field(default=0.0, metadata={"help": "Initial value of every Q entry."})
    opponent: str = field(default="self", metadata={
        "help": "Who the other agents are: 'self' (they learn by the same rule) or 'random' (uniform)."})

    def __post_init__(self) -> None:
        alpha = schedules.parse("alpha", self.alpha)
        schedules.check_schedule("alpha", alpha, 0.0, 1.0, low_open=True, allow_poly=True)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "gamma", check_range("gamma", self.gamma, 0.0, 1.0, high_open=True))
        eps = schedules.parse("epsilon", self.epsilon)
        schedules.check_schedule("epsilon", eps, 0.0, 1.0)
        object.__setattr__(self, "epsilon", eps)
        object.__setattr__(self, "q_init", check_range("q_init", self.q_init, None, None))
        if self.opponent not in ("self", "random"):
            raise unknown_name("opponent", self.opponent, ("self", "random"))

    def to_dict(self) -> dict[str, Any]:
        return config_to_dict(self)


class GameLearner(TabularLearner):
    """Joint-action plumbing: per-agent ε-mixing, the product distribution, unravelling."""

    config_cls = GameConfig
    values_in_hyper = True

    def __init__(self, config: GameConfig, problem) -> None:
        super().__init__(config, problem)
        self.actions = tuple(problem.agent_actions)
        self.n = len(self.actions)

    @property
    def static_key(self) -> tuple:
        c = self.config
        return (type(self), type(c.alpha), type(c.epsilon), c.opponent, self.counts, self.actions)

    def hyper(self) -> dict[str, Any]:
        c, total = self.config, self._total()
        return {"alpha": c.alpha.params(total), "gamma": f32(c.gamma), "epsilon": c.epsilon.params(total),
                "q_init": f32(c.q_init)}

    def learns(self, i: int) -> bool:
        """Agent 0 always learns; the others unless they are uniform random opponents."""
        return i == 0 or self.config.opponent == "self"

    def explore(self, probs, i: int, hyper, clock):
        """Agent i's acting distribution: ``probs`` mixed with uniform by ε (uniform for a random
        opponent)."""
        uniform = jnp.full((self.actions[i],), 1.0 / self.actions[i], jnp.float32)
        if not self.learns(i):
            return uniform
        eps = self.config.epsilon.at(hyper["epsilon"], clock.time)
        return (1.0 - eps) * probs + eps * uniform

    def joint(self, per_agent: list) -> Any:
        """The distribution of the joint action from the agents' own (independent) ones."""
        out = per_agent[0]
        for p in per_agent[1:]:
            out = (out[:, None] * p[None, :]).reshape(-1)
        return out

    def unravel(self, joint_action) -> list:
        """Each agent's action of a joint action (C order: the last agent varies fastest)."""
        out, rest = [], joint_action
        for size in reversed(self.actions):
            out.append(rest % size)
            rest = rest // size
        return out[::-1]

    def agent_policy(self, tables: dict[str, np.ndarray], i: int) -> np.ndarray:
        """Agent i's greedy (no exploration) mixed strategy, ``(seeds, S, A_i)``; uniform for a
        random opponent."""
        if not self.learns(i):
            seeds = next(iter(tables.values())).shape[0]
            return np.full((seeds, self.S, self.actions[i]), 1.0 / self.actions[i])
        return self.learned_policy(tables, i)

    def learned_policy(self, tables: dict[str, np.ndarray], i: int) -> np.ndarray:
        raise NotImplementedError

    def update_both_tables(self, state, step, hyper, clock) -> dict:
        """Nash-Q's and CE-Q's TD step of both agents' tables ``q0``, ``q1`` over joint actions,
        toward r_j + γ V_j(s') with the stored equilibrium values ``v0``, ``v1``."""
        tables, n_after = self.count_visit(state.tables, step)
        a, o = self.unravel(step.action)
        s, alpha = step.row, self.step_size(hyper, n_after, clock)
        tables = dict(tables)
        for i in range(2):
            q = tables[f"q{i}"]
            target = step.reward[i] + step.discount * tables[f"v{i}"][step.next_row]
            tables[f"q{i}"] = q.at[s, a, o].add(alpha * (target - q[s, a, o]))
        return tables

    def q_values(self, tables: dict[str, np.ndarray]) -> np.ndarray:
        return np.asarray(tables["q"], np.float64)
