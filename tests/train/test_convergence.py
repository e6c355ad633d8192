"""Learners against the exact oracle: Q-learning reaches Q*; the introduction's GridWorld is solved."""

import numpy as np
import pytest

import qlearn as ql


def random_mdp(seed, S=6, A=3):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.full(S, 0.5), size=(S, A))
    R = rng.uniform(0.0, 1.0, (S, A))
    return ql.TabularMDP(P, R, name=f"random-{seed}")


@pytest.mark.parametrize("mdp_seed", [0, 1, 2])
def test_q_learning_with_polynomial_steps_reaches_q_star_on_random_mdps(mdp_seed):
    mdp = random_mdp(mdp_seed)
    sol = ql.solve(mdp, gamma=0.9)
    run = ql.train(mdp, steps=300_000, seeds=4, alpha=ql.schedules.polynomial(0.8), gamma=0.9, epsilon=0.5)
    err = np.abs(run.q - sol.q[None]).max(axis=(1, 2))
    # α = 1/n^0.8 forgets the zero start slowly (Even-Dar & Mansour 2003): measured 2-3% of
    # max Q* after 300k steps; the bound below is 5%.
    assert np.all(err <= 0.05 * np.abs(sol.q).max()), err
    np.testing.assert_array_equal(run.greedy_policy(), np.broadcast_to(sol.policy, (4, mdp.num_states)))


def test_double_q_also_converges_to_q_star():
    mdp = random_mdp(1)
    sol = ql.solve(mdp, gamma=0.9)
    run = ql.train(mdp, algo="double-q", steps=400_000, seeds=2, alpha="poly:0.8", gamma=0.9, epsilon=0.5)
    err = np.abs(run.q - sol.q[None]).max(axis=(1, 2))
    assert np.all(err <= 0.08 * np.abs(sol.q).max()), err


def greedy_path(env, policy, max_steps=50):
    """Follow a deterministic policy on a deterministic grid; return the visited cells."""
    mdp = env.to_mdp()
    s = int(np.argmax(mdp.initial))
    path = []
    for _ in range(max_steps):
        a = int(policy[s])
        s2 = int(np.argmax(mdp.transitions[s, a]))
        path.append(a)
        if mdp.terminates[s, a, s2]:
            return path
        s = s2
    return None


def test_introduction_gridworld_with_decaying_epsilon_every_seed_learns_the_3_step_path():
    env = ql.make("gridworld")
    eps = ql.schedules.linear(1.0, 0.1, 0.5)  # 1 -> 0.1 over the first 500 episodes
    run = ql.train(env, algo="q-learning", episodes=1000, seeds=64, alpha=0.1, gamma=0.9, epsilon=eps)
    for k, policy in enumerate(run.greedy_policy()):
        assert greedy_path(env, policy) == [3, 3, 3], k  # right, right, right
    np.testing.assert_allclose(run.evaluate(exact=True), ql.solve(env, gamma=0.9).value)  # 0.9^2 = 0.81


def test_introduction_gridworld_with_the_articles_settings():
    """α 0.1, γ 0.9, constant ε 0.1, 1000 episodes: most seeds, not all, find the 3-step path.

    Measured: 98.4% of 256 seeds here and 98.0% of 256 seeds for a plain NumPy re-implementation
    of the article's loop (random tie-breaking, correct indexing): with constant ε = 0.1 a seed
    that settles early on a longer path rarely explores enough to revise it. Optimistic
    ``q_init=1`` or a decaying ε (the test above) make every seed find it.
    """
    env = ql.make("gridworld")
    run = ql.train(env, algo="q-learning", episodes=1000, seeds=256, alpha=0.1, gamma=0.9, epsilon=0.1)
    found = np.mean([greedy_path(env, p) == [3, 3, 3] for p in run.greedy_policy()])
    # binomial(256, 0.98): 5 standard errors ≈ 0.044
    assert found >= 0.93, found
    assert np.nanmean(run.episode_returns[:, -100:]) > 0.9
    optimistic = ql.train(env, episodes=1000, seeds=64, alpha=0.1, gamma=0.9, epsilon=0.1, q_init=1.0)
    assert all(greedy_path(env, p) == [3, 3, 3] for p in optimistic.greedy_policy())


@pytest.mark.slow
def test_q_learning_solves_taxi():
    env = ql.make("taxi")
    run = ql.train(env, algo="q-learning", episodes=5000, seeds=4, alpha=0.5, gamma=0.99, epsilon=0.1)
    values = run.evaluate(exact=True, gamma=1.0)
    optimum = ql.solve(env, gamma=1.0).value  # 7.93 (REFERENCES.md)
    assert optimum == pytest.approx(7.93, abs=0.01)
    assert np.all(values >= optimum - 0.2), values
