"""``optimal-execution``: the exact optimum over whole shares against Almgren & Chriss's closed
form: TWAP at zero risk aversion, their trajectory within a share as risk aversion grows."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.applications import OptimalExecution, baseline_values
from qlearn.errors import QLearnError


def test_one_periods_reward_by_hand():
    env = OptimalExecution(shares=6, periods=3, horizon=6.0, eta=0.2, gamma_perm=0.05, sigma=0.5, risk=0.3)
    mdp = env.to_mdp()
    s = env.shares  # period 0, 6 held; sell 2 (4 left)
    expected = 0.2 * 4 / 2.0 + 0.05 * 2 * 4 + 0.3 * 0.25 * 2.0 * 16
    assert mdp.transitions[s, 2] @ mdp.rewards[s, 2] == pytest.approx(-expected)
    last = 2 * (env.shares + 1) + 3  # the last period: only "sell the 3 left"
    assert mdp.action_mask[last].sum() == 1 and mdp.action_mask[last, 3]


def test_without_risk_aversion_the_optimum_is_twap():
    env = OptimalExecution(risk=0.0)
    solution = ql.solve(env)
    np.testing.assert_array_equal(env.holdings_of(solution.policy), np.arange(20, -1, -2))
    values = baseline_values(env, env.gamma)
    assert values["twap"] == pytest.approx(solution.value) == pytest.approx(values["almgren-chriss"])


@pytest.mark.parametrize("risk", [0.1, 0.5, 2.0])
def test_with_risk_aversion_the_optimum_follows_almgren_chriss_within_a_share(risk):
    env = OptimalExecution(risk=risk)
    solution = ql.solve(env)
    held = env.holdings_of(solution.policy)
    assert np.max(np.abs(held - env.almgren_chriss_holdings())) <= 1.0
    values = baseline_values(env, env.gamma)
    assert values["almgren-chriss"] <= solution.value + 1e-9
    assert values["almgren-chriss"] >= solution.value - 0.01 * abs(solution.value)  # rounding costs under 1 %
    assert values["twap"] < solution.value - 5


def test_kappa_solves_the_discrete_almgren_chriss_equation():
    env = OptimalExecution(risk=0.5)
    eta_tilde = env.eta - 0.5 * env.gamma_perm * env.tau
    k = env.kappa()
    assert 2 * (np.cosh(k * env.tau) - 1) / env.tau ** 2 == pytest.approx(env.risk * env.sigma ** 2 / eta_tilde)


@pytest.mark.parametrize("kwargs, words", [
    (dict(shares=0), "shares"),
    (dict(horizon=0), r"horizon must be a number in \(0\.0"),
    (dict(eta=-0.1), "eta"),
    (dict(eta=0.001, gamma_perm=0.1), "eta must exceed"),
    (dict(risk=-1), "risk"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        OptimalExecution(**kwargs)
