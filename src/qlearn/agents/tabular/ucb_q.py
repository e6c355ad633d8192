"""Q-learning with UCB-Hoeffding bonuses (Jin, Allen-Zhu, Bubeck & Jordan 2018, Algorithm 1).

Episodic with horizon H and one table per step h: Q_h(s, a) starts at H (optimism); on the
t-th visit of (s, a) at step h,
    α_t = (H + 1) / (H + t),   b_t = c·sqrt(H³ ι / t),   ι = log(S·A·T / p),
    Q_h(s, a) ← (1 − α_t) Q_h(s, a) + α_t [r + γ V_{h+1}(s') + b_t],
    V_h(s) = min(H, max_a Q_h(s, a)),  V_H ≡ 0,
and the agent acts greedily on Q_h (random ties). The paper assumes rewards in [0, 1]; the
value cap is ``value_bound`` (default H). ``run.q`` has shape (seeds, H, S, A) for this
learner and its greedy policy is non-stationary, (seeds, H, S). Its tables have one row per
(h, s): row = h·S + s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import jax.numpy as jnp
import numpy as np

from qlearn.agents.tabular.base import LearnerState, TabularConfig, TabularLearner, f32
from qlearn.core.td import max_value
from qlearn.errors import QLearnError, check_range


@dataclass(frozen=True)
class UCBQConfig(TabularConfig):
    """UCB-Hoeffding Q-learning; ``alpha`` is unused (the paper's α_t = (H+1)/(H+t) is built in)."""

    epsilon: object = field(default=0.0, metadata={"help": "Extra ε-greedy exploration on top of the optimism (the paper uses 0)."})
    horizon: int | None = field(default=None, metadata={"help": "Episode horizon H (default: the env's time limit)."})
    c: float = field(default=1.0, metadata={"help": "Scale c of the Hoeffding bonus c·sqrt(H³ι/t)."})
    p: float = field(default=0.05, metadata={"help": "Failure probability p in ι = log(SAT/p), in (0, 1)."})
    value_bound: float | None = field(default=None, metadata={"help": "Cap on V_h (default H: rewards in [0, 1])."})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.horizon is not None:
            object.__setattr__(self, "horizon", check_range("horizon", self.horizon, 1, None, integer=True))
        object.__setattr__(self, "p", check_range("p", self.p, 0.0, 1.0, low_open=True, high_open=True))
        if self.value_bound is not None:
            object.__setattr__(self, "value_bound", check_range("value_bound", self.value_bound, 0.0, None, low_open=True))


class UCBQ(TabularLearner):
    config_cls = UCBQConfig
    values_in_hyper = True

    def __init__(self, config: UCBQConfig, problem) -> None:
        super().__init__(config, problem)
        self.H = resolve_horizon(config, problem.time_limit)
        self.counts = True  # t, the visits of (h, s, a), sets α_t and the bonus

    @property
    def rows(self) -> int:
        return self.H * self.S

    def time_limit(self, env_limit):
        return self.H if not env_limit else min(env_limit, self.H)

    def hyper(self):
        c, p = self.config, self.problem
        T = p.budget_steps if p.budget_steps else p.budget_episodes * self.H
        iota = math.log(self.S * self.A * max(T, 1) / c.p)
        value_bound = float(c.value_bound if c.value_bound is not None else self.H)
        return {**super().hyper(), "h3_iota": f32(float(self.H) ** 3 * iota), "value_bound": f32(value_bound)}

    def init_tables(self, hyper):
        shape = (self.rows, self.A)
        return {"q": jnp.full(shape, hyper["value_bound"], jnp.float32), "n": jnp.zeros(shape, jnp.int32)}

    def row(self, s, t):
        return jnp.minimum(t, self.H - 1) * self.S + s

    def update(self, state, step, hyper, clock, draws):
        tables, n_after = self.count_visit(state.tables, step)
        q = tables["q"]
        H = float(self.H)
        t = n_after.astype(jnp.float32)  # already counts this visit
        alpha = (H + 1.0) / (H + t)
        bonus = hyper["c"] * jnp.sqrt(hyper["h3_iota"] / t)
        v_next = jnp.minimum(hyper["value_bound"], max_value(q[step.next_row], step.next_mask))
        v_next = jnp.where((step.next_t >= self.H) | (step.discount == 0), 0.0, v_next)
        target = step.reward + hyper["gamma"] * v_next + bonus
        q = self.td_update(q, step, alpha, target)
        return LearnerState({**tables, "q": q}, state.carry)

    def q_values(self, tables):
        q = np.asarray(tables["q"], np.float64)
        return q.reshape(q.shape[0], self.H, self.S, self.A)


def resolve_horizon(config: UCBQConfig, time_limit: int | None) -> int:
    if config.horizon is not None:
        return int(config.horizon)
    if time_limit is None:
        raise QLearnError("ucb-q needs a horizon H (horizon=H, or --horizon H on the command line): the env has no time limit to use.")
    return int(time_limit)
