"""Q-learning with UCB-Hoeffding bonuses (Jin, Allen-Zhu, Bubeck & Jordan 2018, Algorithm 1).

Episodic with horizon H and one table per step h: Q_h(s, a) starts at H (optimism); on the
t-th visit of (s, a) at step h,
    α_t = (H + 1) / (H + t),   b_t = c·sqrt(H³ ι / t),   ι = log(S·A·T / p),
    Q_h(s, a) ← (1 − α_t) Q_h(s, a) + α_t [r + γ V_{h+1}(s') + b_t],
    V_h(s) = min(H, max_a Q_h(s, a)),  V_H ≡ 0,
and the agent acts greedily on Q_h (random ties). The paper assumes rewards in [0, 1]; the
value cap is ``value_bound`` (default H). ``run.q`` has shape (seeds, H, S, A) for this
learner and its greedy policy is non-stationary, (seeds, H, S).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import jax.numpy as jnp

from qlearn.agents.tabular.base import Batch, TabularConfig, gather_rows, gather_sa, scatter_add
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


def resolve_horizon(config: UCBQConfig, time_limit: int | None) -> int:
    if config.horizon is not None:
        return int(config.horizon)
    if time_limit is None:
        raise QLearnError("ucb-q needs a horizon H (horizon=H, or --horizon H on the command line): the env has no time limit to use.")
    return int(time_limit)


def acting_values(tables, rows):
    return gather_rows(tables["q"], rows)


def update(tables, b: Batch, *, horizon: int, c: float, iota: float, gamma: float, value_bound: float,
           next_is_last):
    """``b.row`` / ``b.next_row`` index (seed·H + h)·S + s; ``next_is_last``: h + 1 == H (V_H = 0)."""
    q, n = tables["q"], tables["n"]
    H = float(horizon)
    t = gather_sa(n, b.row, b.action).astype(jnp.float32)  # already counts this visit
    alpha = (H + 1.0) / (H + t)
    bonus = c * jnp.sqrt(H**3 * iota / t)
    v_next = jnp.minimum(value_bound, max_value(gather_rows(q, b.next_row), b.next_mask))
    v_next = jnp.where(next_is_last | (b.discount == 0), 0.0, v_next)
    target = b.reward + gamma * v_next + bonus
    current = gather_sa(q, b.row, b.action)
    return {**tables, "q": scatter_add(q, b.row, b.action, b.active * alpha * (target - current))}
