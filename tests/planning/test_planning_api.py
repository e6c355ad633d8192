"""solve / evaluate_policy / policy_values: forms, horizons, masks and every error path."""

import numpy as np
import pytest

from qlearn.envs import FiniteEnv, TabularMDP, make
from qlearn.errors import QLearnError
from qlearn.planning import Solution, backward_induction, evaluate_policy, policy_values, solve, value_iteration


def chain(n=3, reward=1.0):
    """0 -> 1 -> ... -> n-1 (terminal) with one action, reward on each step."""
    P = np.zeros((n, 1, n))
    for s in range(n - 1):
        P[s, 0, s + 1] = 1
    term = np.zeros(n, bool)
    term[-1] = True
    return TabularMDP(P, np.full((n, 1), reward), terminal=term)


def loop_mdp(reward):
    """Two states: action 0 stays in 0 forever (reward), action 1 terminates (reward 0)."""
    P = np.zeros((2, 2, 2))
    P[0, 0, 0] = 1
    P[0, 1, 1] = 1
    R = np.zeros((2, 2))
    R[0, 0] = reward
    return TabularMDP(P, R, terminal=[False, True], name="loop")


def test_accepts_mdp_env_and_name():
    a = solve(chain(), 1.0)
    b = solve(FiniteEnv(chain()), 1.0)
    c = solve("gridworld", 0.9)
    assert isinstance(a, Solution) and a.value == b.value == 2.0 and c.value == pytest.approx(0.81)
    assert value_iteration(chain(), 0.5).value == pytest.approx(1.5)
    with pytest.raises(QLearnError, match="finite environment"):
        solve(42, 0.9)
    with pytest.raises(QLearnError, match="Unknown env"):
        solve("no-such-env", 0.9)


def test_parameter_validation():
    for bad in (-0.1, 1.1, "x", True):
        with pytest.raises(QLearnError, match="gamma"):
            solve(chain(), bad)
    with pytest.raises(QLearnError, match="horizon"):
        solve(chain(), 0.9, horizon=0)
    with pytest.raises(QLearnError, match="horizon"):
        solve(chain(), 0.9, horizon=2.5)
    with pytest.raises(QLearnError, match="tol"):
        solve(chain(), 0.9, tol=0)
    with pytest.raises(QLearnError, match="max_iterations"):
        solve(chain(), 0.9, max_iterations=0)


def test_undiscounted_divergence_raises():
    with pytest.raises(QLearnError, match="gamma=1 does not converge"):
        solve(loop_mdp(1.0), 1.0)
    with pytest.raises(QLearnError, match="gamma=1 does not converge"):
        solve(make("sutton-barto-3.5"), 1.0)
    assert solve(loop_mdp(1.0), 0.9).value == pytest.approx(10.0)
    assert solve(loop_mdp(-1.0), 1.0).value == 0.0  # a proper policy exists and is optimal


def test_max_iterations_exhausted():
    with pytest.raises(QLearnError, match="did not converge within max_iterations=5"):
        solve(make("frozenlake-4x4"), 0.99, max_iterations=5)


def test_finite_horizon_shapes_and_values():
    sol = solve(loop_mdp(1.0), 1.0, horizon=4)
    assert sol.q.shape == (4, 2, 2) and sol.v.shape == (4, 2) and sol.policy.shape == (4, 2)
    assert sol.value == 4.0 and list(sol.v[:, 0]) == [4, 3, 2, 1]
    assert sol.horizon == 4 and backward_induction(loop_mdp(1.0), 0.5, 2).value == pytest.approx(1.5)
    assert sol.greedy_actions(0).tolist() == [0]


def test_masked_actions_get_minus_inf_and_are_never_chosen():
    P = np.zeros((2, 2, 2))
    P[0, :, 1] = 1
    mdp = TabularMDP(P, [[5.0, 1.0], [0, 0]], terminal=[False, True], action_mask=[[False, True], [True, True]])
    sol = solve(mdp, 0.9)
    assert np.isneginf(sol.q[0, 0]) and sol.policy[0] == 1 and sol.value == 1.0
    assert np.all(sol.q[1] == 0)  # terminal state
    fh = solve(mdp, 0.9, horizon=3)
    assert np.isneginf(fh.q[:, 0, 0]).all() and (fh.policy[:, 0] == 1).all()
    with pytest.raises(QLearnError, match="does not allow"):
        evaluate_policy(mdp, [0, 0], 0.9)


def test_policy_forms_agree():
    env = make("frozenlake-4x4")
    det = solve(env, 0.95).policy
    onehot = np.eye(4)[det]
    v1 = policy_values(env, det, 0.95, horizon=None)
    v2 = policy_values(env, onehot, 0.95, horizon=None)
    v3 = policy_values(env, det.astype(float), 0.95, horizon=None)
    np.testing.assert_allclose(v1, v2)
    np.testing.assert_allclose(v1, v3)
    np.testing.assert_allclose(v1, solve(env, 0.95).v, atol=1e-8)
    # non-stationary: repeating the stationary policy H times equals the stationary finite-horizon value
    H = 30
    ns = np.tile(det, (H, 1))
    assert evaluate_policy(env, ns, 1.0, horizon=H) == pytest.approx(evaluate_policy(env, det, 1.0, horizon=H))
    assert evaluate_policy(env, np.tile(onehot, (H, 1, 1)), 1.0, horizon=H) == pytest.approx(
        evaluate_policy(env, det, 1.0, horizon=H)
    )
    steps = policy_values(env, det, 1.0, horizon=H, all_steps=True)
    assert steps.shape == (H, 16) and np.all(np.diff(steps[:, 0]) <= 1e-12)


def test_horizon_auto_uses_time_limit():
    limited = make("gridworld", time_limit=2)
    right = np.full(16, 3)
    assert evaluate_policy(limited, right, 1.0) == 0.0  # the goal is 3 steps away
    assert evaluate_policy(limited, right, 1.0, horizon=None) == 1.0
    assert evaluate_policy(limited, right, 1.0, horizon=3) == 1.0


def test_policy_validation_errors():
    env = make("gridworld")
    with pytest.raises(QLearnError, match="integers in"):
        evaluate_policy(env, np.full(16, 7), 0.9)
    with pytest.raises(QLearnError, match="shape"):
        evaluate_policy(env, np.zeros(5, int), 0.9)
    with pytest.raises(QLearnError, match="summing to 1"):
        evaluate_policy(env, np.full((16, 4), 0.3), 0.9)
    with pytest.raises(QLearnError, match="actions or action probabilities"):
        evaluate_policy(env, np.array(["a"] * 16), 0.9)
    with pytest.raises(QLearnError, match="needs a finite horizon"):
        evaluate_policy(env, np.zeros((3, 16), int), 0.9, horizon=None)
    with pytest.raises(QLearnError, match="has 3 steps but horizon is 5"):
        evaluate_policy(env, np.zeros((3, 16), int), 0.9, horizon=5)
    assert evaluate_policy(env, np.full((3, 16), 3), 1.0) == 1.0  # auto: the policy's length


def test_improper_policies_undiscounted():
    """Zero-reward loops are worth 0; loops that collect reward forever raise."""
    env = make("gridworld")
    stay = np.zeros(16, int)  # "up" from (0,0) bumps into the edge forever, reward 0
    assert evaluate_policy(env, stay, 1.0) == 0.0
    # down from (0,1) enters the -1 cell, then up/down between (0,1) and (1,1) forever: -inf
    pol = np.full(16, 3)
    pol[1], pol[5] = 1, 0
    v = policy_values(env, pol, 1.0)
    assert np.isnan(v[0]) and np.isnan(v[1]) and v[2] == 1.0
    with pytest.raises(QLearnError, match="not finite"):
        evaluate_policy(env, pol, 1.0)
    assert np.isfinite(evaluate_policy(env, pol, 0.9))
    assert evaluate_policy(env, pol, 1.0, horizon=4) == -2.0
    # visiting the -1 cell once and then looping on zero reward is finite:
    # (0,0) right -> (0,1) down -> (1,1) [-1] right -> (1,2) up -> (0,2) up -> bump forever
    once = np.zeros(16, int)
    once[[0, 1, 5, 6, 2]] = [3, 1, 3, 0, 0]
    assert evaluate_policy(env, once, 1.0) == -1.0


def test_undiscounted_ties_prefer_terminating_actions_and_traps_are_fine():
    # state 0: action 0 -> trap state 2 (zero reward forever), action 1 -> end with reward 0
    P = np.zeros((3, 2, 3))
    P[0, 0, 2] = 1
    P[0, 1, 1] = 1
    P[2, :, 2] = 1
    mdp = TabularMDP(P, np.zeros((3, 2)), terminal=[False, True, False])
    sol = solve(mdp, 1.0)
    assert sol.value == 0.0 and sol.policy[0] == 1 and sol.policy[2] == 0
    assert evaluate_policy(mdp, sol.policy, 1.0) == 0.0


def test_undiscounted_never_terminating_reward_everywhere_is_nan():
    taxi = make("taxi")
    v = policy_values(taxi, np.zeros(500, int), 1.0, horizon=None)  # always south: -1 forever
    assert np.isnan(v).all()
    with pytest.raises(QLearnError, match="not finite"):
        evaluate_policy(taxi, np.zeros(500, int), 1.0, horizon=None)
    assert evaluate_policy(taxi, solve(taxi, 1.0).policy, 1.0, horizon=None) == pytest.approx(7.93)


def test_more_error_paths():
    class Broken:
        def to_mdp(self):
            return "not an mdp"

    with pytest.raises(QLearnError, match="must return a TabularMDP"):
        solve(Broken(), 0.9)
    with pytest.raises(QLearnError, match="diverged"):
        solve(loop_mdp(1e308), 1.0)
    with pytest.raises(QLearnError, match="actions or action probabilities"):
        evaluate_policy(make("gridworld"), [[0, 1], [0]], 0.9)


def test_one_discount_default_the_envs_own_else_0_9():
    """``ql.solve``, ``ql.evaluate_policy``, ``qlearn solve`` and the tabular learners take the
    env's own ``gamma`` where it has one, else 0.9 (they defaulted to 0.99, 1.0 and 0.9)."""
    import qlearn as ql
    from qlearn.planning import DEFAULT_GAMMA

    grid = ql.make("gridworld")
    assert DEFAULT_GAMMA == 0.9
    assert ql.solve(grid).value == pytest.approx(0.81)  # γ² from the start
    assert ql.evaluate_policy(grid, ql.solve(grid).policy) == pytest.approx(0.81)

    class Discounted:  # a finite env that carries its own discount, as the application envs do
        gamma = 0.5

        def to_mdp(self):
            return grid.to_mdp()

    env = Discounted()
    assert ql.solve(env).value == pytest.approx(0.25) and ql.solve(env, gamma=0.9).value == pytest.approx(0.81)
    assert ql.evaluate_policy(env, ql.solve(grid).policy) == pytest.approx(0.25)
    run = ql.train(env, episodes=20, seeds=1)
    assert run.config["gamma"] == 0.5 and run.discount() == 0.5
    assert ql.train(env, episodes=20, seeds=1, gamma=0.8).config["gamma"] == 0.8
