"""Learned policies against the optimum: exact values per seed, reference return and length, first steps."""

import numpy as np
import pytest

from qlearn.envs import make
from qlearn.planning import exact_values, first_step, optimal_length, optimal_return, solve, stationary_q


def test_reference_lines_are_the_optimal_policys_return_and_length():
    env = make("gridworld")
    solution = solve(env, gamma=0.9)
    mdp = env.to_mdp()
    assert optimal_return(mdp, solution) == pytest.approx(1.0)  # right, right, right: +1 at the goal
    assert optimal_length(mdp, solution) == pytest.approx(3.0)
    assert optimal_return(None, solution) is None and optimal_length(mdp, None) is None


def test_exact_values_count_the_optimal_seeds():
    mdp = make("gridworld").to_mdp()
    best = solve(mdp, gamma=0.9, horizon=mdp.time_limit).policy
    worst = np.zeros_like(best)  # always up: never reaches the goal
    exact = exact_values(mdp, np.stack([best, worst]), 0.9)
    assert exact["optimal_value"] == pytest.approx(0.81)
    assert exact["greedy_value"][0] == pytest.approx(0.81) and exact["greedy_value"][1] < 0.81
    assert exact["seeds_optimal"] == 1
    assert exact["greedy_value_mean"] == pytest.approx(np.mean(exact["greedy_value"]))
    assert exact_values(mdp, best, 0.9)["seeds_optimal"] == 1  # one policy without a seed axis


def test_finite_horizon_policies_compare_at_their_horizon():
    mdp = make("gridworld").to_mdp()
    solution = solve(mdp, gamma=1.0, horizon=3)
    policies = np.asarray(solution.policy)[None]  # (seeds, H, S), as UCB-Q's
    exact = exact_values(mdp, policies, 1.0)
    assert exact["solution"].horizon == 3 and exact["seeds_optimal"] == 1
    assert first_step(np.asarray(solution.policy)).shape == (mdp.num_states,)
    assert stationary_q(solution).shape == (mdp.num_states, mdp.num_actions)
    assert stationary_q(solve(mdp, gamma=0.9)).shape == (mdp.num_states, mdp.num_actions)
