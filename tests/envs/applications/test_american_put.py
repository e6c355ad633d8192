"""``american-put``: value iteration on the tree is the CRR price, computed here by the textbook
backward induction, and close to the finite-difference price Longstaff & Schwartz list; the
European baseline is the CRR European price, close to Black–Scholes."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import norm

import qlearn as ql
from qlearn.envs.applications import AmericanPut, baseline_values
from qlearn.errors import QLearnError


def crr(s0, strike, rate, vol, maturity, steps, american=True):
    dt = maturity / steps
    u = np.exp(vol * np.sqrt(dt))
    d, disc = 1 / u, np.exp(-rate * dt)
    p = (np.exp(rate * dt) - d) / (u - d)
    j = np.arange(steps + 1)
    value = np.maximum(strike - s0 * u ** j * d ** (steps - j), 0.0)
    for t in range(steps - 1, -1, -1):
        j = np.arange(t + 1)
        value = disc * (p * value[1:] + (1 - p) * value[:-1])
        if american:
            value = np.maximum(strike - s0 * u ** j * d ** (t - j), value)
    return float(value[0])


def black_scholes_put(s0, strike, rate, vol, maturity):
    d1 = (np.log(s0 / strike) + (rate + vol ** 2 / 2) * maturity) / (vol * np.sqrt(maturity))
    d2 = d1 - vol * np.sqrt(maturity)
    return float(strike * np.exp(-rate * maturity) * norm.cdf(-d2) - s0 * norm.cdf(-d1))


@pytest.mark.parametrize("kwargs", [{}, dict(s0=44.0, vol=0.4, maturity=2.0, steps=40), dict(rate=0.0, steps=20)])
def test_the_optimum_is_the_crr_american_price_and_the_european_baseline_its_european_one(kwargs):
    env = AmericanPut(**kwargs)
    args = {**dict(s0=36.0, strike=40.0, rate=0.06, vol=0.2, maturity=1.0, steps=50), **kwargs}
    solution = ql.solve(env)  # γ = e^(-r dt), the env's own
    assert solution.value == pytest.approx(crr(**args), rel=1e-9)
    values = baseline_values(env, env.gamma)
    assert values["exercise-at-maturity"] == pytest.approx(crr(**args, american=False), rel=1e-9)
    if args["rate"] == 0.0:  # no interest: early exercise never pays, American = European
        assert solution.value == pytest.approx(values["exercise-at-maturity"], rel=1e-9)


def test_the_defaults_are_longstaff_schwartz_table_1s_first_row():
    env = ql.make("american-put")
    value = ql.solve(env).value
    assert value == pytest.approx(4.478, abs=0.01)  # L&S Table 1: finite difference 4.478
    european = baseline_values(env, env.gamma)["exercise-at-maturity"]
    assert european == pytest.approx(black_scholes_put(36, 40, 0.06, 0.2, 1), abs=0.01)  # 3.844
    assert baseline_values(env, env.gamma)["exercise-when-in-money"] == pytest.approx(4.0)  # at once: 40 - 36


def test_the_optimal_exercise_boundary_rises_toward_the_strike_at_maturity():
    env = AmericanPut(steps=60)
    boundary = env.exercise_boundary(ql.solve(env).policy)
    even = boundary[::2][~np.isnan(boundary[::2])]  # one parity of the lattice: the same price levels
    assert len(even) > 10 and np.all(np.diff(even) >= -1e-9) and even[-1] < env.strike


@pytest.mark.parametrize("kwargs, words", [
    (dict(strike=0), r"strike must be a number in \(0\.0, inf\], got 0"),
    (dict(vol=-0.2), "vol"),
    (dict(steps=0), "steps"),
    (dict(rate=0.5, vol=0.01, steps=2), "0 < p < 1"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        AmericanPut(**kwargs)
