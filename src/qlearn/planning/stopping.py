"""Optimal stopping by simulation: Longstaff & Schwartz's (2001) least-squares Monte Carlo price of
an American put, the reference for ``american-put-jax`` (whose finite twin ``american-put`` has the
exact CRR price).

Paths of geometric Brownian motion under the risk-neutral measure; going backward from maturity,
the continuation value at each exercise date is the least-squares regression of the paths'
discounted future cash flows on polynomials of the price (1, x, x², with x = S/strike; in the
money paths only, as the paper does), and a path exercises where the payoff beats it. The price
is the mean discounted cash flow at time 0 (the decision at time 0 compares the payoff with that
mean). Longstaff & Schwartz's Table 1 gives 4.472 for the default contract with 50 dates a year
and 100,000 paths (finite differences: 4.478).
"""

from __future__ import annotations

import numpy as np

from qlearn.errors import check_range


def longstaff_schwartz_put(s0: float = 36.0, strike: float = 40.0, rate: float = 0.06, vol: float = 0.2,
                           maturity: float = 1.0, steps: int = 50, paths: int = 100_000, seed: int = 0,
                           degree: int = 2) -> tuple[float, float]:
    """(price, standard error) of the American put by least-squares Monte Carlo (module docstring);
    half the paths are the antithetic images of the other half."""
    paths = int(check_range("paths", paths, 2, None, integer=True))
    steps = int(check_range("steps", steps, 1, None, integer=True))
    rng = np.random.default_rng(seed)
    dt = maturity / steps
    z = rng.standard_normal((paths // 2, steps))
    z = np.concatenate([z, -z])
    log = np.cumsum((rate - 0.5 * vol ** 2) * dt + vol * np.sqrt(dt) * z, axis=1)
    price = s0 * np.exp(log)  # (paths, steps): the prices at dates 1..steps
    disc = np.exp(-rate * dt)
    cash = np.maximum(strike - price[:, -1], 0.0)  # cash flow at the current date, per path
    for t in range(steps - 2, -1, -1):  # dates steps-1 .. 1 (index t is date t + 1)
        cash *= disc
        s = price[:, t]
        payoff = np.maximum(strike - s, 0.0)
        itm = payoff > 0
        if itm.sum() > degree + 1:
            x = s[itm] / strike
            basis = np.vander(x, degree + 1)
            coef, *_ = np.linalg.lstsq(basis, cash[itm], rcond=None)
            cont = basis @ coef
            exercise = payoff[itm] > cont
            idx = np.flatnonzero(itm)[exercise]
            cash[idx] = payoff[idx]
    cash *= disc
    value = max(float(cash.mean()), max(strike - s0, 0.0))
    return value, float(cash.std(ddof=1) / np.sqrt(paths))
