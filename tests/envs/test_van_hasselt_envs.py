"""van Hasselt (2010)'s grid world and roulette: exact Q*, rewards, registry round trip."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.van_hasselt import POCKETS, american_bets
from qlearn.planning import value_iteration


@pytest.mark.parametrize("gamma", [0.95, 0.9, 0.5])
def test_grid_optimal_start_value(gamma):
    grid = ql.make("van-hasselt-grid")
    q = value_iteration(grid.to_mdp(), gamma=gamma).q
    expected = 5 * gamma ** 4 - sum(gamma ** k for k in range(4))
    assert q[6].max() == pytest.approx(expected, abs=1e-9)
    assert grid.optimal_start_value(gamma) == pytest.approx(expected, abs=1e-12)
    if gamma == 0.95:
        assert expected == pytest.approx(0.36266, abs=1e-5)  # the paper's "≈ 0.36"
    # in the goal every action is worth +5; next to it, moving into it is worth −1 + 5γ
    np.testing.assert_allclose(q[2], 5.0, atol=1e-9)
    assert q[5, 0] == pytest.approx(-1 + 5 * gamma, abs=1e-9)  # (1,2) up
    assert q[1, 3] == pytest.approx(-1 + 5 * gamma, abs=1e-9)  # (0,1) right


def test_grid_rewards_sampled_by_the_engine():
    """Outside the goal: −12 or +10, each with probability ½; in the goal: +5 and the end."""
    run = ql.train("van-hasselt-grid", "q-learning", steps=20_000, seeds=1, epsilon=0.5, record_transitions=True)
    tr = {k: v[0] for k, v in run.transitions.items()}
    away = tr["obs"] != 2
    r = tr["reward"][away]
    assert np.isin(r, [-12.0, 10.0]).all()
    assert abs(np.mean(r == 10.0) - 0.5) < 5 * np.sqrt(0.25 / r.size)
    assert (tr["reward"][~away] == 5.0).all() and tr["terminated"][~away].all()
    assert not tr["terminated"][away].any()


def test_roulette_bets_and_exact_values():
    bets = american_bets()
    assert len(bets) == 161 and len({b[1] for b in bets}) == 161  # distinct pocket sets
    counts = {k: sum(len(c) == k for _, c, _ in bets) for k in (1, 2, 3, 4, 5, 6, 12, 18)}
    assert counts == {1: 38, 2: 62, 3: 15, 4: 22, 5: 1, 6: 11, 12: 6, 18: 6}
    env = ql.make("roulette")
    mdp = env.to_mdp()
    assert (env.num_states, env.num_actions) == (1, 162)
    means = mdp.mean_rewards[0]
    top = [i for i, (_, c, _) in enumerate(bets) if len(c) == 5]
    np.testing.assert_allclose(np.delete(means[:-1], top), -2 / 38, atol=1e-12)
    np.testing.assert_allclose(means[top], -3 / 38, atol=1e-12)
    assert means[-1] == 0.0 and env.action_name(161) == "walk away"
    # each bet: payout with probability k/38, else −1
    name, cover, payout = bets[0]
    np.testing.assert_allclose(mdp.reward_values[0, 0, 0], [payout, -1.0])
    np.testing.assert_allclose(mdp.reward_probs[0, 0, 0], [len(cover) / POCKETS, 1 - len(cover) / POCKETS])
    for gamma in (0.95, 0.5):
        q = value_iteration(mdp, gamma=gamma).q[0]
        np.testing.assert_allclose(q, means, atol=1e-9)  # walking away is optimal: V* = 0


def test_rebuilt_from_spec_and_exported():
    from gymnasium.utils.env_checker import check_env

    for name in ("van-hasselt-grid", "roulette"):
        env = ql.make(name)
        again = ql.make(env.spec["name"], **env.spec["kwargs"])
        np.testing.assert_array_equal(again.to_mdp().reward_values, env.to_mdp().reward_values)
        check_env(env.as_gymnasium(), skip_render_check=True)


def test_monte_carlo_evaluation_samples_the_rewards():
    """The optimal path: four steps of −12 / +10, then +5: returns 5 + 22k − 48, k ~ Binomial(4, ½)."""
    from qlearn.planning.sampling import simulate_policy

    grid = ql.make("van-hasselt-grid")
    mdp = grid.to_mdp()
    policy = value_iteration(mdp, gamma=0.95).policy
    returns = simulate_policy(mdp, policy, 4000, np.random.default_rng(0))
    assert set(np.unique(returns)) <= {5 + 22 * k - 48 for k in range(5)}
    assert abs(returns.mean() - 1.0) < 5 * np.sqrt(4 * 121 / 4000)
    assert returns.std() == pytest.approx(22.0, rel=0.05)  # sd of 4 draws of ±11
