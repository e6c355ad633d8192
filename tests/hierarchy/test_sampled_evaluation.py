"""MAXQ-Q's and h-q's two evaluations agree (issue 31, item 3): ``run.evaluate(episodes=N)``
samples the policy ``run.evaluate(exact=True)`` computes — MAXQ-Q's recursively greedy policy on
its task stack, h-q's goal kept until reached — not the flat table ``run.greedy_policy()``."""

from __future__ import annotations

import numpy as np
import pytest
from test_maxq_pseudo import corridor

import qlearn as ql
from qlearn.agents.tabular.base import Problem
from qlearn.agents.tabular.h_q import HQ, HQConfig
from qlearn.agents.tabular.maxq_q import MaxQConfig, MaxQQ
from qlearn.envs.hdqn_chain import LEFT, RIGHT
from qlearn.planning.sampling import simulate_policy

Z = 4.0  # standard errors
S1, S2, S6 = 0, 1, 5  # hdqn-chain positions


def assert_sampled_matches_exact(run, episodes, gamma):
    """Per seed: the mean sampled return lies within Z standard errors of the exact value."""
    exact = run.evaluate(exact=True, gamma=gamma)
    returns = run.evaluate_episodes(episodes, gamma=gamma)
    mean = run.evaluate(episodes=episodes, gamma=None if gamma == 1.0 else gamma)
    np.testing.assert_array_equal(mean, returns.mean(axis=1))  # the same episodes (the same eval seed)
    se = returns.std(axis=1, ddof=1) / np.sqrt(episodes)
    assert np.all(np.abs(mean - exact) <= Z * se + 1e-9), (exact, mean, se)
    return exact, mean, se


@pytest.mark.heavy
def test_maxq_on_taxi_the_issues_scenario():
    """The issue's run: Taxi, default γ 0.9, 3,000 episodes; exact undiscounted against 200 sampled
    episodes. The flat polling table ``greedy_policy()`` loops on illegal pickups until the time
    limit (about −1,900); the recursively greedy policy the agent acts with does not."""
    run = ql.train("taxi", "maxq-q", episodes=3_000, seeds=2)
    exact, _, se = assert_sampled_matches_exact(run, 200, 1.0)
    assert np.all(exact > -20.0) and np.all(se > 0)
    flat = [simulate_policy(run.mdp, p, 200, np.random.default_rng(0)).mean() for p in run.greedy_policy()]
    assert np.all(np.asarray(flat) < exact - 500.0)  # what run.evaluate(episodes) used to sample
    assert_sampled_matches_exact(run, 400, run.discount())


def maxq_learner(env_or_mdp, hierarchy="taxi"):
    mdp = env_or_mdp.to_mdp()
    config = MaxQConfig(hierarchy=hierarchy)
    return MaxQQ(config, Problem(mdp.num_states, mdp.num_actions, mdp.time_limit, 0, 10, env=env_or_mdp, mdp=mdp)), mdp


def test_maxq_random_tables_sample_the_recursively_greedy_policy():
    """Random tables reach every branch of the hierarchy (pops, fallbacks); on deterministic Taxi
    only the start is random, so the sampled mean is near exact with 2,000 episodes."""
    learner, mdp = maxq_learner(ql.make("taxi"))
    rng = np.random.default_rng(3)
    N, K = learner.N, learner.K
    tables = {"v": rng.normal(size=(2, N, 500)), "c": rng.normal(size=(2, N, 500, K))}
    choices = np.zeros((2, 500), np.int64)
    exact = learner.greedy_values(choices, mdp, 0.95, tables=tables)
    returns = learner.sample_greedy_returns(choices, mdp, tables, 2_000, np.random.default_rng(0), 0.95)
    se = returns.std(axis=1, ddof=1) / np.sqrt(2_000)
    assert np.all(np.abs(returns.mean(axis=1) - exact) <= Z * se + 1e-9), (exact, returns.mean(axis=1), se)


@pytest.mark.parametrize("pseudo", [3.0, None])
def test_maxq_with_pseudo_rewards_samples_the_policy_its_private_completions_choose(pseudo):
    """The corridor starts in 3 and is deterministic: every episode's return is the exact value."""
    mdp, h = corridor(pseudo)
    learner, mdp = maxq_learner(mdp, h)
    rng = np.random.default_rng(1)
    for _ in range(10):
        tables = {"v": rng.normal(size=(1, learner.N, 6)), "c": rng.normal(size=(1, learner.N, 6, learner.K))}
        if learner.pseudo:
            tables["c_tilde"] = rng.normal(size=tables["c"].shape)
        choices = np.zeros((1, 6), np.int64)
        for gamma in (1.0, 0.9):
            exact = learner.greedy_values(choices, mdp, gamma, tables=tables)
            returns = learner.sample_greedy_returns(choices, mdp, tables, 3, rng, gamma)
            np.testing.assert_allclose(returns, exact[0], atol=1e-9)


def test_h_q_on_the_chain():
    """Learned to the optimum (0.208 undiscounted: right until s6, then left): the returns are
    1 or 0.01 by chance, and both evaluations agree, undiscounted and discounted."""
    run = ql.train("hdqn-chain", algo="h-q", episodes=3_000, seeds=2, controller_anneal=200)
    exact, _, _ = assert_sampled_matches_exact(run, 2_000, 1.0)
    np.testing.assert_allclose(exact, 0.208, atol=1e-9)
    assert_sampled_matches_exact(run, 2_000, 0.9)


def test_h_q_keeps_its_goal_and_splits_greedy_ties_evenly():
    """Meta: s6 from s2, s1 from s6; controller: right toward s6, left toward s1; value 0.208. The
    flat table of those choices (the greedy goal's action per state) differs: in s3..s5 the meta
    row is 0, goal s1 (lowest index), so it turns left at once. With a tie between s1 and s6 in
    s2 the value is halfway: (0.208 + 0.01) / 2."""
    env = ql.make("hdqn-chain")
    mdp = env.to_mdp()
    learner = HQ(HQConfig(), Problem(12, 2, None, 0, 10, env=env, mdp=mdp))
    meta = np.zeros((6, 6))
    meta[S2, S6] = meta[S6, S1] = 1.0
    ctrl = np.zeros((6, 6, 2))
    ctrl[:, S6, RIGHT] = 1.0
    ctrl[:, S1, LEFT] = 1.0
    tie = meta.copy()
    tie[S2, S1] = 1.0
    tables = {"meta": np.stack([meta, tie]), "controller": np.stack([ctrl, ctrl])}
    choices = np.zeros((2, 12), np.int64)
    exact = learner.greedy_values(choices, mdp, 1.0, tables=tables)
    np.testing.assert_allclose(exact, [0.208, (0.208 + 0.01) / 2], atol=1e-9)
    n = 4_000
    returns = learner.sample_greedy_returns(choices, mdp, tables, n, np.random.default_rng(0), 1.0)
    se = returns.std(axis=1, ddof=1) / np.sqrt(n)
    assert np.all(np.abs(returns.mean(axis=1) - exact) <= Z * se), (exact, returns.mean(axis=1), se)
    flat = learner.actions_of(np.argmax(learner.q_values(tables), axis=2))
    assert simulate_policy(mdp, flat[0], n, np.random.default_rng(0)).mean() < 0.1  # not the goal policy
