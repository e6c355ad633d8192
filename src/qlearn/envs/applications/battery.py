"""``battery``: energy arbitrage with a grid battery against a daily price profile (Sioshansi et
al. 2009's price-taker storage problem, in unit steps).

Each hour the operator charges one unit (bought at the hour's price), idles, or discharges one
unit (sold at the hour's price times the round-trip ``efficiency``); the state of charge runs
0..``capacity``. Prices follow the 24-hour profile ``prices`` (default: a typical day-ahead
shape, €/MWh, low at night, a morning and a higher evening peak, a solar dip at midday) and
repeat every day. The reward is the hour's revenue (negative when buying).

With ``days=k`` (default 1) an episode is k days from an empty battery and the state is
(hour of the episode, charge): a finite-horizon problem, γ 1. With ``days=None`` the state is
(hour of the day, charge), the task continues forever, and revenue is discounted by ``gamma``
(default 0.999 per hour).

Baselines: ``idle`` (never trade: 0) and ``threshold`` (charge below the day's median price,
discharge above it, as far as the charge allows).
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.applications.base import ApplicationEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError, check_range

CHARGE, IDLE, DISCHARGE = 0, 1, 2
# A typical day-ahead price shape (€/MWh) by hour 0..23: night trough, morning peak, solar dip, evening peak.
DAY_AHEAD = (42.0, 38.0, 35.0, 33.0, 34.0, 40.0, 55.0, 72.0, 78.0, 70.0, 60.0, 52.0,
             45.0, 40.0, 38.0, 42.0, 52.0, 68.0, 88.0, 95.0, 85.0, 70.0, 58.0, 48.0)


class Battery(ApplicationEnv):
    """Battery arbitrage (the module docstring has the model)."""

    action_names = ("charge", "idle", "discharge")

    def __init__(self, capacity: int = 10, efficiency: float = 0.9, prices=DAY_AHEAD, days: int | None = 1,
                 gamma: float = 0.999, start_charge: int = 0):
        C = int(check_range("capacity", capacity, 1, 1000, integer=True))
        eff = float(check_range("efficiency", efficiency, 0.0, 1.0, low_open=True))
        prices = np.asarray(prices, np.float64).reshape(-1) if np.ndim(prices) else np.asarray([prices], np.float64)
        if prices.size == 0 or not np.all(np.isfinite(prices)):
            raise QLearnError(f"prices must be a non-empty list of finite numbers (one per hour), got {prices.tolist()!r}.")
        H = prices.size  # hours per day (24 for a day-ahead profile)
        if days is not None:
            days = int(check_range("days", days, 1, 365, integer=True))
        start = int(check_range("start_charge", start_charge, 0, C, integer=True))
        self.capacity, self.efficiency, self.prices, self.days = C, float(eff), prices, days
        T = H * days if days is not None else H  # time steps in the state
        self.hours = np.repeat(np.arange(T), C + 1)
        self.charge = np.tile(np.arange(C + 1), T)
        S = T * (C + 1)
        P, R = np.zeros((S, 3, S)), np.zeros((S, 3, S))
        mask = np.ones((S, 3), bool)
        terminates = np.zeros((S, 3, S), bool)
        for i in range(S):
            t, c = int(self.hours[i]), int(self.charge[i])
            price = prices[t % H]
            nxt_t = t + 1 if days is not None else (t + 1) % H
            last = days is not None and t == T - 1
            for a, dc, revenue in ((CHARGE, 1, -price), (IDLE, 0, 0.0), (DISCHARGE, -1, eff * price)):
                if not 0 <= c + dc <= C:
                    mask[i, a] = False
                    continue
                j = (nxt_t % T) * (C + 1) + c + dc if not last else i  # the last hour ends the episode
                P[i, a, j] = 1.0
                R[i, a, j] = revenue
                terminates[i, a, j] = last
        self.state_names = tuple(f"h{t} c{c}" for t, c in zip(self.hours, self.charge))
        init = np.zeros(S)
        init[start] = 1.0
        mdp = TabularMDP(P, R, terminal=terminates, initial=init, action_mask=mask, name="battery")
        kwargs = dict(capacity=C, efficiency=float(eff), prices=prices.tolist(), days=days, gamma=float(gamma),
                      start_charge=start)
        super().__init__(mdp, "battery", kwargs, 1.0 if days is not None else gamma)

    def baselines(self) -> dict[str, np.ndarray]:
        median = float(np.median(self.prices))
        price = self.prices[self.hours % self.prices.size]
        threshold = np.where(price < median, CHARGE, np.where(price > median, DISCHARGE, IDLE))
        threshold = np.where((threshold == CHARGE) & (self.charge == self.capacity), IDLE, threshold)
        threshold = np.where((threshold == DISCHARGE) & (self.charge == 0), IDLE, threshold)
        return {"idle": np.full(self.num_states, IDLE, np.int64), "threshold": threshold.astype(np.int64)}
