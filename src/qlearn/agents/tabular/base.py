"""What every tabular learner shares: its Config fields and the batch an update sees.

A tabular learner is a Config (hyperparameters, validated) plus two pure functions the engine in
``qlearn.train.tabular`` calls inside its jitted scan, batched over seeds by hand:

- ``acting_values(tables, rows) -> (K, A)``: the action values the agent acts on in those rows;
- ``update(tables, batch, config) -> tables``: one TD update per seed.

``tables`` is a dict of one seed's arrays: ``"q"`` (and ``"q2"`` for Double Q) of shape
(rows, A) and ``"n"`` the visit counts, where row = s (or h·S + s for UCB-Q). Everything is
unbatched (one seed, one transition): the engine loops over seeds instead of vmapping, because
on the CPU XLA compiles scalar dynamic slices far better than batched gathers and scatters.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from qlearn.core import schedules
from qlearn.errors import QLearnError, check_range, unknown_name

EXPLORATIONS = ("epsilon-greedy", "softmax", "ucb")


class Batch(NamedTuple):
    """One transition of one seed, as the update sees it (scalars; masks and probs are (A,))."""

    row: jax.Array  # row of (s) in the flat tables
    action: jax.Array
    reward: jax.Array
    discount: jax.Array  # γ·(1 − terminated)
    next_row: jax.Array
    next_mask: jax.Array  # (A,) allowed actions in s'
    next_probs: jax.Array | None  # (A,) exploration policy at s' (Expected Sarsa)
    next_action: jax.Array | None  # a' actually taken next (Sarsa)
    coin: jax.Array | None  # uniform in [0, 1) (Double Q's table choice)
    active: jax.Array  # 1.0 while the seed is still within its budget


def _value_or_schedule(name: str, value: Any) -> Any:
    return schedules.parse(name, value)


@dataclass(frozen=True)
class TabularConfig:
    """Hyperparameters shared by the tabular learners (defaults: the introduction's)."""

    alpha: Any = field(default=0.1, metadata={"help": "Step size: a number in (0, 1] or 'poly:ω' for α = 1/n(s,a)^ω."})
    gamma: float = field(default=0.9, metadata={"help": "Discount factor in [0, 1]."})
    exploration: str = field(default="epsilon-greedy", metadata={"help": "Exploration rule: epsilon-greedy, softmax or ucb."})
    epsilon: Any = field(default=0.1, metadata={"help": "ε of ε-greedy in [0, 1]: a number or 'linear:start,end,fraction' / 'exponential:start,end,decay'."})
    temperature: Any = field(default=1.0, metadata={"help": "Softmax temperature τ > 0: a number or a schedule."})
    c: float = field(default=1.0, metadata={"help": "UCB exploration bonus scale c ≥ 0."})
    q_init: float = field(default=0.0, metadata={"help": "Initial value of every Q(s, a) (optimism encourages exploration)."})

    def __post_init__(self) -> None:
        alpha = _value_or_schedule("alpha", self.alpha)
        schedules.check_schedule("alpha", alpha, 0.0, 1.0, low_open=True, allow_poly=True)
        object.__setattr__(self, "alpha", alpha)
        object.__setattr__(self, "gamma", check_range("gamma", self.gamma, 0.0, 1.0))
        if self.exploration not in EXPLORATIONS:
            raise unknown_name("exploration rule", self.exploration, EXPLORATIONS)
        eps = _value_or_schedule("epsilon", self.epsilon)
        schedules.check_schedule("epsilon", eps, 0.0, 1.0)
        object.__setattr__(self, "epsilon", eps)
        temp = _value_or_schedule("temperature", self.temperature)
        schedules.check_schedule("temperature", temp, 0.0, float("inf"), low_open=True)
        object.__setattr__(self, "temperature", temp)
        object.__setattr__(self, "c", check_range("c", self.c, 0.0, None))
        object.__setattr__(self, "q_init", check_range("q_init", self.q_init, None, None))

    def to_dict(self) -> dict[str, Any]:
        """JSON-able hyperparameters (schedules as their CLI text)."""
        out = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (schedules.Constant,)):
                v = v.value_
            elif isinstance(v, (schedules.Linear, schedules.Exponential, schedules.Polynomial)):
                v = str(v)
            out[f.name] = v
        return out


def make_config(config_cls: type, hyperparameters: dict[str, Any]) -> TabularConfig:
    """Build a Config, turning unknown keyword arguments into a one-sentence error."""
    names = {f.name for f in fields(config_cls)}
    for key in hyperparameters:
        if key not in names:
            raise unknown_name(f"hyperparameter for this algorithm", key, names)
    try:
        return config_cls(**hyperparameters)
    except TypeError as e:  # pragma: no cover - dataclass signature mismatch
        raise QLearnError(str(e)) from None


def alpha_value(config: TabularConfig, n_after, time, total):
    """Step size for this update: per-visit polynomial, or a schedule of time."""
    if isinstance(config.alpha, schedules.Polynomial):
        return config.alpha.value_per_visit(n_after)
    return config.alpha.value(time, total)


def gather_rows(table, row):
    """Row ``row`` of a (rows, A) table: the action values of one state (a dynamic slice)."""
    return table[row]


def scatter_add(table, row, action, value):
    return table.at[row, action].add(value)


def gather_sa(table, row, action):
    return table[row, action]
