"""``inventory``: the model against hand-computed costs, and the exact optimum against the
structure inventory theory proves (base-stock without a fixed cost, (s, S) with one)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import poisson

import qlearn as ql
from qlearn.envs.applications import Inventory, baseline_values
from qlearn.errors import QLearnError


def test_the_demand_is_poisson_with_the_mass_above_capacity_on_capacity():
    env = Inventory(capacity=6, demand_mean=3.0)
    np.testing.assert_allclose(env.demand[:6], poisson.pmf(np.arange(6), 3.0))
    assert env.demand[6] == pytest.approx(poisson.sf(5, 3.0))
    mdp = env.to_mdp()
    valid = mdp.action_mask
    np.testing.assert_allclose(mdp.transitions.sum(-1)[valid], 1.0)
    assert not valid[6, 1] and valid[6, 0] and valid[0, 6]  # x + a never above capacity


def test_one_periods_expected_cost_by_hand():
    """Lost sales, x = 2, order 3 (y = 5): cost K + 3c + h E[(5 - D)+] + p E[(D - 5)+]."""
    env = Inventory(capacity=10, demand_mean=4.0, holding=2.0, shortage=7.0, fixed_cost=5.0, unit_cost=1.5)
    mdp = env.to_mdp()
    d = np.append(poisson.pmf(np.arange(10), 4.0), poisson.sf(9, 4.0))
    k = np.arange(11)
    expected = 5.0 + 3 * 1.5 + 2.0 * d @ np.maximum(5 - k, 0) + 7.0 * d @ np.maximum(k - 5, 0)
    s = 2  # level 2
    assert -(mdp.transitions[s, 3] @ mdp.rewards[s, 3]) == pytest.approx(expected, rel=1e-12)
    assert mdp.transitions[s, 3, 0] == pytest.approx(d[5:].sum())  # the store empties when D >= 5


def test_backorders_carry_unmet_demand_as_negative_stock():
    env = Inventory(capacity=4, demand_mean=2.0, holding=1.0, shortage=3.0, backorders=True)
    mdp = env.to_mdp()
    assert list(env.levels) == [-4, -3, -2, -1, 0, 1, 2, 3, 4]
    s = 4 + 1  # level 1, order nothing: next level 1 - D, down to -3 (D <= 4)
    d = env.demand
    np.testing.assert_allclose(mdp.transitions[s, 0, [5, 4, 3, 2, 1]], d)
    # from level -1, ordering 2 gives y = 1: the backlog is served first
    assert mdp.action_mask[3, 5] and not mdp.action_mask[3, 6]


def test_without_a_fixed_cost_the_optimum_is_base_stock_at_the_newsvendor_level():
    env = ql.make("inventory")
    assert env.gamma == 0.99 and env.critical_fractile() == pytest.approx(0.9)
    assert env.newsvendor_level() == 8  # P(D <= 7) = 0.867 < 0.9 <= P(D <= 8) = 0.932
    solution = ql.solve(env)  # the env's own discount
    np.testing.assert_array_equal(solution.policy, np.maximum(8 - env.levels, 0))
    values = baseline_values(env, env.gamma)
    assert values["base-stock"] == pytest.approx(solution.value, rel=1e-9)


@pytest.mark.parametrize("backorders", [False, True])
def test_with_a_fixed_cost_the_optimum_is_an_s_S_policy_and_base_stock_falls_behind(backorders):
    env = Inventory(fixed_cost=10.0, backorders=backorders)
    solution = ql.solve(env)
    s, S, value = env.best_s_S()
    assert (s, S) == (4, 13)
    np.testing.assert_array_equal(solution.policy, env.s_S_policy(s, S))  # Scarf: (s, S) in every state
    assert value == pytest.approx(solution.value, rel=1e-9)
    values = baseline_values(env, env.gamma)
    assert values["(s,S)"] == pytest.approx(solution.value, rel=1e-9)
    assert values["base-stock"] < solution.value - 100  # ordering every period pays K every period


@pytest.mark.parametrize("kwargs, words", [
    (dict(capacity=0), "capacity"),
    (dict(demand_mean=0), r"demand_mean must be a number in \(0\.0"),
    (dict(holding=-1), "holding"),
    (dict(shortage=-2.0), "shortage"),
    (dict(gamma=1.5), "gamma"),
    (dict(start=21), "start"),
    (dict(backorders="yes"), "backorders must be True or False"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        Inventory(**kwargs)
