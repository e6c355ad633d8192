"""Shapley value iteration, exact best responses and exploitability."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.core.zero_sum import solve_numpy
from qlearn.envs.games import MarkovGame
from qlearn.errors import QLearnError
from qlearn.planning.games import best_response, exploitability, policy_values, shapley


def _random_game(seed=0, S=4, A=2, B=3):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), (S, A, B))
    R = rng.uniform(-1, 1, (S, A, B))
    return MarkovGame(P, np.stack([R, -R]), initial=np.ones(S) / S)


def test_shapley_is_the_fixed_point_of_the_minimax_backup():
    g = _random_game()
    sol = shapley(g, 0.9)
    Q = g.mean_rewards[0] + 0.9 * g.continue_prob @ sol.v[0]
    np.testing.assert_allclose(sol.q[0], Q, atol=1e-9)
    np.testing.assert_allclose(sol.v[0], solve_numpy(Q)[2], atol=1e-9)


def test_a_matrix_game_solves_to_its_minimax_value():
    from qlearn.envs.games import matrix_game
    from qlearn.planning.equilibria import minimax

    M = np.random.default_rng(3).uniform(0.5, 2.0, (3, 4))  # a positive value: the episode ends after one play
    assert shapley(matrix_game(M), 0.9).value[0] == pytest.approx(minimax(M).value, abs=1e-9)
    sol = shapley(ql.make("biased-rps"), 0.9)
    np.testing.assert_allclose(sol.policies[0][0], [1 / 16, 10 / 16, 5 / 16], atol=1e-9)
    assert sol.value[0] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.heavy
def test_soccer_is_fair_and_its_minimax_policies_are_unexploitable():
    g = ql.make("littman-soccer")
    sol = shapley(g, 0.9)
    assert sol.value[0] == pytest.approx(0.0, abs=1e-9)  # the start is symmetric
    e = exploitability(g, sol.policies, 0.9)
    assert np.abs(e.gain).max() < 1e-8
    uniform = [np.full((g.num_states, 5), 0.2)] * 2
    e = exploitability(g, uniform, 0.9)
    assert e.gain[0, 0] == pytest.approx(0.5536837, abs=1e-6)  # random play is beaten quickly
    np.testing.assert_allclose(policy_values(g, uniform, 0.9), [0.0, 0.0], atol=1e-12)


def test_best_response_to_a_fixed_column_strategy_by_hand():
    g = ql.make("rock-paper-scissors")
    always_rock = np.array([[1.0, 0.0, 0.0]])
    # agent 0 answers rock with paper: +1; agent 1 answers rock-playing agent 0 with paper too
    assert best_response(g, [always_rock, always_rock], agent=0)[0] == pytest.approx(1.0)
    e = exploitability(g, [always_rock, always_rock], 0.9)
    np.testing.assert_allclose(e.worst_case, [[-1.0, -1.0]])


def test_general_sum_gain_is_the_deviation_incentive():
    g = ql.make("prisoners-dilemma")
    cooperate = np.array([[1.0, 0.0]])
    e = exploitability(g, [cooperate, cooperate], 0.9)
    np.testing.assert_allclose(e.reference, [[3.0, 3.0]])
    np.testing.assert_allclose(e.gain, [[2.0, 2.0]])  # defecting against a cooperator pays 5
    defect = np.array([[0.0, 1.0]])
    np.testing.assert_allclose(exploitability(g, [defect, defect], 0.9).gain, [[0.0, 0.0]])


def test_bad_input():
    with pytest.raises(QLearnError, match="not two-player zero-sum"):
        shapley(ql.make("chicken"))
    with pytest.raises(QLearnError, match="one policy per agent"):
        exploitability(ql.make("chicken"), [np.array([[0.5, 0.5]])])
    with pytest.raises(QLearnError, match="probability distributions"):
        exploitability(ql.make("chicken"), [np.array([[0.5, 0.6]])] * 2)
    with pytest.raises(QLearnError, match="Markov game"):
        shapley(ql.make("gridworld"))


def test_top_level_solve_and_exploitability_take_games_and_runs():
    g = ql.make("biased-rps")
    sol = ql.solve(g, gamma=0.9)
    np.testing.assert_allclose(sol.policies[1][0], [1 / 16, 10 / 16, 5 / 16], atol=1e-9)
    run = ql.train(g, algo="minimax-q", steps=5000, seeds=2, alpha=0.05)
    np.testing.assert_allclose(ql.exploitability(g, run, 0.9).gain, run.exploitability().gain)
    assert isinstance(g, ql.MarkovGame)
