"""``american-put``: when to exercise an American put, as optimal stopping on a Cox–Ross–Rubinstein
binomial tree (Cox, Ross & Rubinstein 1979; Hull, *Options, Futures and Other Derivatives*, ch. 13).

The stock starts at ``s0`` and moves ``steps`` times before ``maturity`` (years): up by
u = e^(σ√Δt) with the risk-neutral probability p = (e^(rΔt) − d)/(u − d), else down by d = 1/u
(σ ``vol``, r ``rate``, Δt = maturity/steps). A state is a node (t, j): time step t, j up moves
so far, price s0·u^j·d^(t−j); one more state, ``done``, ends the episode. Actions: 0 hold, 1
exercise. Exercising pays max(strike − price, 0) and ends; holding pays 0 and moves on; at
maturity holding lets the option expire worthless. The discount is γ = e^(−rΔt) per step, so
V*(start) is the option's price under the risk-neutral measure — the American put price of the
CRR tree, and Q*(node, ·) compares exercising with the continuation value there.

Baselines: ``exercise-at-maturity`` (hold to maturity, then exercise if in the money: the
European put, whose CRR price tends to Black–Scholes') and ``exercise-when-in-money`` (exercise
at the first node where the put pays anything). The defaults are Longstaff & Schwartz 2001's
Table 1 case (s0 36, strike 40, r 0.06, σ 0.2, one year: American 4.478 by finite differences,
European 3.844).
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.applications.base import ApplicationEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError, check_range

HOLD, EXERCISE = 0, 1


class AmericanPut(ApplicationEnv):
    """An American put on a CRR tree (the module docstring has the model)."""

    action_names = ("hold", "exercise")

    def __init__(self, s0: float = 36.0, strike: float = 40.0, rate: float = 0.06, vol: float = 0.2,
                 maturity: float = 1.0, steps: int = 50):
        self.s0 = float(check_range("s0", s0, 0.0, low_open=True))
        self.strike = float(check_range("strike", strike, 0.0, low_open=True))
        self.rate = float(check_range("rate", rate, 0.0, 1.0))
        self.vol = float(check_range("vol", vol, 0.0, 5.0, low_open=True))
        self.maturity = float(check_range("maturity", maturity, 0.0, 100.0, low_open=True))
        self.steps = N = int(check_range("steps", steps, 1, 400, integer=True))
        dt = self.maturity / N
        self.up = float(np.exp(self.vol * np.sqrt(dt)))
        self.down = 1.0 / self.up
        self.p_up = float((np.exp(self.rate * dt) - self.down) / (self.up - self.down))
        if not 0.0 < self.p_up < 1.0:
            raise QLearnError(f"the tree needs 0 < p < 1 (e^(rate·dt) between d and u); rate={rate!r}, vol={vol!r} and "
                              f"steps={steps!r} give p = {self.p_up:.4g}: use more steps or a higher vol.")
        self.t = np.concatenate([np.full(t + 1, t) for t in range(N + 1)])  # node -> time step
        self.j = np.concatenate([np.arange(t + 1) for t in range(N + 1)])  # node -> up moves
        self.price = self.s0 * self.up ** self.j * self.down ** (self.t - self.j)
        self.payoff = np.maximum(self.strike - self.price, 0.0)
        nodes = len(self.t)
        done = nodes  # the absorbing end state
        S = nodes + 1
        P, R = np.zeros((S, 2, S)), np.zeros((S, 2, S))
        index = {(int(t), int(j)): i for i, (t, j) in enumerate(zip(self.t, self.j))}
        for i in range(nodes):
            t, j = int(self.t[i]), int(self.j[i])
            P[i, EXERCISE, done] = 1.0
            R[i, EXERCISE, done] = self.payoff[i]
            if t < N:
                P[i, HOLD, index[t + 1, j + 1]] = self.p_up
                P[i, HOLD, index[t + 1, j]] = 1.0 - self.p_up
            else:
                P[i, HOLD, done] = 1.0  # expires
        terminal = np.zeros(S, bool)
        terminal[done] = True
        self.state_names = tuple(f"t{t} j{j}" for t, j in zip(self.t, self.j)) + ("done",)
        mdp = TabularMDP(P, R, terminal=terminal, initial=np.eye(S)[0], name="american-put")
        kwargs = dict(s0=self.s0, strike=self.strike, rate=self.rate, vol=self.vol, maturity=self.maturity, steps=N)
        super().__init__(mdp, "american-put", kwargs, float(np.exp(-self.rate * dt)))

    def baselines(self) -> dict[str, np.ndarray]:
        S = self.num_states
        at_maturity = np.zeros(S, np.int64)
        at_maturity[:-1] = np.where((self.t == self.steps) & (self.payoff > 0), EXERCISE, HOLD)
        in_money = np.zeros(S, np.int64)
        in_money[:-1] = np.where(self.payoff > 0, EXERCISE, HOLD)
        return {"exercise-at-maturity": at_maturity, "exercise-when-in-money": in_money}

    def exercise_boundary(self, policy: np.ndarray) -> np.ndarray:
        """The highest price at which ``policy`` exercises, per time step (NaN where it never does):
        the early-exercise boundary of an optimal policy."""
        out = np.full(self.steps + 1, np.nan)
        for t in range(self.steps + 1):
            nodes = (self.t == t) & (np.asarray(policy)[:-1] == EXERCISE)
            if nodes.any():
                out[t] = self.price[nodes].max()
        return out
