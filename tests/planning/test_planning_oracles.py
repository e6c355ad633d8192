"""Exact solutions against the published numbers in /work/shared/REFERENCES.md."""

import numpy as np
import pytest

from qlearn.envs import make
from qlearn.planning import evaluate_policy, policy_values, solve


def greedy_rollout(env, policy, max_steps=100):
    """Follow a deterministic policy on a deterministic MDP: (steps, return)."""
    m = env.to_mdp()
    s = int(np.argmax(m.initial))
    ret = 0.0
    for t in range(1, max_steps + 1):
        a = int(policy[s])
        s2 = int(np.argmax(m.transitions[s, a]))
        assert m.transitions[s, a, s2] == 1.0
        ret += m.rewards[s, a, s2]
        if m.terminates[s, a, s2]:
            return t, ret
        s = s2
    raise AssertionError("policy did not terminate")


def test_introduction_gridworld():
    env = make("gridworld")
    sol = solve(env, 0.9)
    assert sol.value == pytest.approx(0.81)
    assert greedy_rollout(env, sol.policy) == (3, 1.0)
    assert list(sol.policy[:3]) == [3, 3, 3]
    undiscounted = solve(env, 1.0)  # every state is worth 1; ties broken toward the goal
    assert undiscounted.value == pytest.approx(1.0)
    assert greedy_rollout(env, undiscounted.policy) == (3, 1.0)


def test_sutton_barto_3_5_optimal_and_random():
    env = make("sutton-barto-3.5")
    sol = solve(env, 0.9)
    v = sol.v.reshape(5, 5)
    np.testing.assert_allclose(v[0], [21.9775, 24.4194, 21.9775, 19.4194, 17.4775], atol=1e-4)
    assert v[0, 1] == pytest.approx(10 / (1 - 0.9**5))
    np.testing.assert_allclose(sol.q[1], sol.q[1, 0])  # every action at A ties in q*
    assert list(sol.greedy_actions(1)) == [0, 1, 2, 3]
    v_rand = policy_values(env, np.full((25, 4), 0.25), 0.9)
    assert v_rand[1] == pytest.approx(8.7893, abs=1e-4)


def test_sutton_barto_4_1_random_policy():
    env = make("sutton-barto-4.1")
    v = policy_values(env, np.full((16, 4), 0.25), 1.0)
    expected = [[0, -14, -20, -22], [-14, -18, -20, -20], [-20, -20, -18, -14], [-22, -20, -14, 0]]
    np.testing.assert_allclose(v.reshape(4, 4), expected, atol=1e-9)


def test_frozenlake_slippery_success_probabilities():
    """14/17 and 1.0 without a step limit; 0.7442 / 0.9132 are the optimal *finite-horizon*
    values (backward induction over the 100 / 200-step limit). The stationary optimal policy
    evaluated over the limit gets less (0.7402 / 0.8857)."""
    fl4, fl8 = make("frozenlake-4x4"), make("frozenlake-8x8")
    assert solve(fl4, 1.0).value == pytest.approx(14 / 17, abs=1e-7)
    assert solve(fl8, 1.0).value == pytest.approx(1.0, abs=1e-7)
    assert solve(fl4, 1.0, horizon=100).value == pytest.approx(0.7442, abs=5e-5)
    assert solve(fl8, 1.0, horizon=200).value == pytest.approx(0.9132, abs=5e-5)
    stationary4 = evaluate_policy(fl4, solve(fl4, 1.0).policy, 1.0)  # horizon auto = time limit
    stationary8 = evaluate_policy(fl8, solve(fl8, 1.0).policy, 1.0)
    assert stationary4 == pytest.approx(0.7402, abs=1e-4) and stationary8 == pytest.approx(0.8857, abs=1e-4)
    assert evaluate_policy(fl4, solve(fl4, 1.0).policy, 1.0, horizon=None) == pytest.approx(14 / 17, abs=1e-7)
    fh = solve(fl4, 1.0, horizon=100)
    assert evaluate_policy(fl4, fh.policy, 1.0) == pytest.approx(fh.value)  # non-stationary (H, S) policy


def test_frozenlake_not_slippery_discounted():
    assert solve(make("frozenlake-4x4", slippery=False), 0.9).value == pytest.approx(0.9**5)
    assert solve(make("frozenlake-8x8", slippery=False), 0.9).value == pytest.approx(0.254187, abs=1e-6)
    assert solve(make("frozenlake-8x8", slippery=False), 0.9).value == pytest.approx(0.9**13)


def test_taxi_optimal_mean_return():
    env = make("taxi")
    sol = solve(env, 1.0)
    assert sol.value == pytest.approx(7.93, abs=1e-9)
    assert evaluate_policy(env, sol.policy, 1.0) == pytest.approx(7.93, abs=1e-9)  # within 200 steps too


def test_cliffwalking_optimal_value():
    env = make("cliffwalking")
    sol = solve(env, 1.0)
    assert sol.value == pytest.approx(-13.0)
    assert greedy_rollout(env, sol.policy) == (13, -13.0)


@pytest.mark.parametrize("king,steps", [(False, 15), (True, 7)])
def test_windy_gridworld_shortest_path(king, steps):
    env = make("windy-gridworld", king_moves=king)
    sol = solve(env, 1.0)
    assert sol.value == pytest.approx(-steps)
    assert greedy_rollout(env, sol.policy) == (steps, -float(steps))


def test_maximization_bias_optimum():
    sol = solve(make("maximization-bias"), 1.0)
    assert sol.policy[0] == 1 and sol.value == 0.0
    assert sol.q[0, 0] == pytest.approx(-0.1) and np.all(np.isneginf(sol.q[0, 2:]))


def test_riverswim_optimal_policy_swims_right():
    sol = solve(make("riverswim"), 0.95)
    assert list(sol.policy) == [1] * 6
    assert evaluate_policy(make("riverswim"), np.zeros(6, int), 0.95) == pytest.approx((100 + 95) / 2)  # start 0 or 1
