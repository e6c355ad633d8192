"""``battery``: hand-computed arbitrage values, the optimum above the threshold rule, and a
dynamic program over (hour, charge) written out here against value iteration."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.applications import Battery, baseline_values
from qlearn.envs.applications.battery import DAY_AHEAD
from qlearn.errors import QLearnError


def test_two_hours_one_unit_by_hand():
    env = Battery(capacity=1, efficiency=0.9, prices=[1.0, 3.0])
    assert ql.solve(env).value == pytest.approx(-1.0 + 0.9 * 3.0)  # buy at 1, sell 0.9 of it at 3
    assert ql.solve(Battery(capacity=1, efficiency=0.3, prices=[1.0, 3.0])).value == pytest.approx(0.0)  # 0.9 < 1


def dp_value(prices, capacity, efficiency, days):
    """Backward induction over the episode's hours, charge 0..capacity, from an empty battery."""
    prices = np.tile(prices, days)
    v = np.zeros(capacity + 1)
    for price in prices[::-1]:
        c = np.arange(capacity + 1)
        up = np.where(c < capacity, -price + np.append(v[1:], -np.inf), -np.inf)
        down = np.where(c > 0, efficiency * price + np.insert(v[:-1], 0, -np.inf), -np.inf)
        v = np.maximum(np.maximum(up, v), down)
    return float(v[0])


@pytest.mark.parametrize("kwargs", [{}, dict(capacity=4, efficiency=0.8, days=2), dict(prices=[5.0, 1.0, 9.0, 2.0], days=3)])
def test_value_iteration_is_the_hourly_dynamic_program(kwargs):
    env = Battery(**kwargs)
    args = {**dict(prices=DAY_AHEAD, capacity=10, efficiency=0.9, days=1), **kwargs}
    assert env.gamma == 1.0
    assert ql.solve(env).value == pytest.approx(dp_value(np.asarray(args["prices"]), args["capacity"],
                                                         args["efficiency"], args["days"]), rel=1e-12)


def test_the_optimum_beats_the_threshold_rule_which_beats_idling():
    env = ql.make("battery")
    values = baseline_values(env, env.gamma)
    optimum = ql.solve(env).value
    assert values["idle"] == 0.0
    assert 0.0 < values["threshold"] < optimum
    assert optimum == pytest.approx(282.6, abs=1e-9)  # the default profile: 10 units through two peaks


def test_the_periodic_version_is_discounted_and_continues():
    env = Battery(days=None)
    assert env.gamma == 0.999 and not env.to_mdp().terminates.any()
    daily = ql.solve(Battery()).value  # one day's arbitrage from empty
    days = 1.0 / (1.0 - 0.999 ** 24)  # the discounted number of days ahead
    assert ql.solve(env).value == pytest.approx(daily * days, rel=0.05)


@pytest.mark.parametrize("kwargs, words", [
    (dict(prices=[]), "prices must be a non-empty list"),
    (dict(efficiency=0), r"efficiency must be a number in \(0\.0, 1\.0\]"),
    (dict(efficiency=1.2), "efficiency"),
    (dict(capacity=0), "capacity"),
    (dict(days=0), "days"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        Battery(**kwargs)
