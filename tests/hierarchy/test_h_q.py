"""Tabular h-DQN (``h-q``, Kulkarni et al. 2016) on the paper's stochastic decision process."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.registry import make_config
from qlearn.agents.tabular.base import Clock, Draws, LearnerState, Problem, Step
from qlearn.agents.tabular.h_q import HQ, HQConfig
from qlearn.envs.hdqn_chain import LEFT, RIGHT, chain_state
from qlearn.errors import QLearnError
from qlearn.planning.goals import goal_greedy_value

import benchmark_scripts

S1, S2, S3, S5, S6 = 0, 1, 2, 4, 5  # positions


def test_chain_dynamics_and_the_exact_optimum():
    env = ql.make("hdqn-chain")
    mdp = env.to_mdp()
    P, R = mdp.transitions, mdp.rewards
    s2 = chain_state(S2, False)
    assert mdp.initial[s2] == 1.0
    assert P[s2, LEFT, chain_state(S1, False)] == 1.0
    assert P[s2, RIGHT, chain_state(S3, False)] == 0.5 and P[s2, RIGHT, chain_state(S1, False)] == 0.5
    assert R[s2, LEFT, chain_state(S1, False)] == pytest.approx(0.01)
    assert R[chain_state(S2, True), LEFT, chain_state(S1, True)] == 1.0
    assert P[chain_state(S5, False), RIGHT, chain_state(S6, True)] == 0.5  # arriving in s6 sets the bit
    assert P[chain_state(S6, True), RIGHT, chain_state(S6, True)] == 0.5
    assert mdp.terminal[chain_state(S1, False)] and mdp.terminal[chain_state(S1, True)]
    np.testing.assert_array_equal(env.observations, np.arange(12) % 6)
    # V* = P(symmetric walk from s2 hits s6 before s1) · 1 + (1 − that) · 0.01 = 1/5 + 4/5 · 0.01
    assert ql.solve(env, gamma=1.0).value == pytest.approx(0.208, abs=1e-9)


def learner(**hp):
    env = ql.make("hdqn-chain")
    mdp = env.to_mdp()
    config = make_config("h-q", {"alpha": 0.5, "gamma": 0.9, **hp})
    hq = HQ(config, Problem(12, 2, None, 0, 1000, env=env, mdp=mdp))
    return hq, {k: jnp.asarray(v) for k, v in hq.hyper().items()}


def step(s, a, r, s2, terminated):
    gamma = 0.9
    return Step(jnp.int32(s), jnp.int32(a), jnp.float32(r), jnp.float32(0.0 if terminated else gamma),
                jnp.int32(s2), jnp.ones(2, bool), jnp.int32(1), jnp.bool_(terminated))


CLOCK = Clock(jnp.float32(0.0), jnp.float32(1000.0))
DRAWS = Draws(jnp.float32(0.0), ())


def test_hand_computed_updates_of_both_tables():
    """α = 0.5, γ = 0.9. Goal s6 chosen in s2; right to s3 (not reached), right to s4 ... then to s6."""
    hq, hyper = learner()
    state = hq.init(hyper)
    meta = np.zeros((6, 6), np.float32)
    meta[S6, S1] = 0.8
    meta[S1, S2] = 0.4  # a terminal row: never bootstrapped from
    ctrl = np.zeros((6, 6, 2), np.float32)
    ctrl[S3, S6] = [0.2, 0.6]
    ctrl[S6, S6] = [0.3, 0.1]  # never read: the goal is reached in s6
    tables = {**state.tables, "meta": jnp.asarray(meta), "controller": jnp.asarray(ctrl)}
    carry = {"goal": jnp.int32(S6), "start": jnp.int32(S2), "extrinsic": jnp.float32(0.0)}
    st = LearnerState(tables, carry)

    # s2 → s3 by right, goal s6 not reached: Q₁(s2, s6, right) = 0 + 0.5 (0 + 0.9 · 0.6 − 0) = 0.27
    st = hq.update(st, step(chain_state(S2, False), RIGHT, 0.0, chain_state(S3, False), False), hyper, CLOCK, DRAWS)
    q1, q2 = np.asarray(st.tables["controller"]), np.asarray(st.tables["meta"])
    assert q1[S2, S6, RIGHT] == pytest.approx(0.27)
    np.testing.assert_array_equal(q2, meta)  # the goal goes on: the meta-controller waits
    assert int(st.carry["goal"]) == S6 and int(st.tables["attempts"][S6]) == 0

    # s5 → s6 by right: reached. Q₁(s5, s6, right) = 0.5 · 1 (intrinsic 1, no bootstrap);
    # Q₂(s2, s6) = 0.5 (F + γ max_g Q₂(s6, g)) = 0.5 (0 + 0.9 · 0.8) = 0.36
    st = hq.update(st, step(chain_state(S5, False), RIGHT, 0.0, chain_state(S6, True), False), hyper, CLOCK, DRAWS)
    q1, q2 = np.asarray(st.tables["controller"]), np.asarray(st.tables["meta"])
    assert q1[S5, S6, RIGHT] == pytest.approx(0.5)
    assert q2[S2, S6] == pytest.approx(0.36)
    assert int(st.carry["goal"]) == -1  # a decision point next
    assert int(st.tables["attempts"][S6]) == 1 and float(st.tables["success"][S6]) == pytest.approx(0.01)

    # New goal s3 from s6 (F starts at 0); left twice: s6 → s5 → s4, then left, left ... s2 → s1 ends
    # the episode with extrinsic 1: goal s3 failed. The controller: Q₁(s2, s3, left) = 0.5 · (0 + 0) (terminal,
    # goal not reached); the meta: Q₂(s6, s3) = 0.5 · (F = 1) with no bootstrap at termination.
    _, st = hq.choose(st, chain_state(S6, True), jax_one_hot(S3 * 2 + LEFT, 12), jnp.float32(0.5))
    assert int(st.carry["goal"]) == S3 and int(st.carry["start"]) == S6
    st = hq.update(st, step(chain_state(S6, True), LEFT, 0.0, chain_state(S5, True), False), hyper, CLOCK, DRAWS)
    st = LearnerState(st.tables, {**st.carry, "extrinsic": jnp.float32(0.0)})
    st = hq.update(st, step(chain_state(S2, True), LEFT, 1.0, chain_state(S1, True), True), hyper, CLOCK, DRAWS)
    q1, q2 = np.asarray(st.tables["controller"]), np.asarray(st.tables["meta"])
    assert q1[S2, S3, LEFT] == pytest.approx(0.0)
    assert q2[S6, S3] == pytest.approx(0.5)
    assert int(st.carry["goal"]) == -1
    assert int(st.tables["attempts"][S3]) == 1 and float(st.tables["success"][S3]) == 0.0


def jax_one_hot(j, n):
    return jnp.zeros(n, jnp.float32).at[j].set(1.0)


def test_extrinsic_reward_is_summed_over_the_goal():
    """Two rewarding steps inside one goal: the meta-controller learns from their sum, once."""
    hq, hyper = learner(alpha=1.0)
    st = hq.init(hyper)
    st = LearnerState(st.tables, {"goal": jnp.int32(S6), "start": jnp.int32(S2), "extrinsic": jnp.float32(0.0)})
    st = hq.update(st, step(chain_state(S2, False), RIGHT, 0.25, chain_state(S3, False), False), hyper, CLOCK, DRAWS)
    assert float(st.tables["meta"][S2, S6]) == 0.0 and float(st.carry["extrinsic"]) == pytest.approx(0.25)
    st = hq.update(st, step(chain_state(S3, False), LEFT, 0.5, chain_state(S2, False), True), hyper, CLOCK, DRAWS)
    assert float(st.tables["meta"][S2, S6]) == pytest.approx(0.75)


def test_controller_epsilon_follows_each_goals_success():
    hq, hyper = learner(controller_epsilon=0.1, controller_anneal=100, success_threshold=0.9)
    tables = {**hq.init(hyper).tables, "attempts": jnp.asarray([0, 50, 100, 500, 10, 0], jnp.int32),
              "success": jnp.asarray([0.0, 0.5, 0.0, 0.5, 0.95, 0.0], jnp.float32)}
    eps = np.asarray(hq.controller_epsilons(tables, hyper))
    np.testing.assert_allclose(eps, [1.0, 0.55, 0.1, 0.1, 0.1, 1.0], rtol=1e-6)
    # The joint (goal, action) distribution: a running goal is kept; its actions ε₁,g-greedy.
    ctrl = tables["controller"].at[S2, S3, RIGHT].set(1.0)
    st = LearnerState({**tables, "controller": ctrl}, {"goal": jnp.int32(S3), "start": jnp.int32(S2),
                                                       "extrinsic": jnp.float32(0.0)})
    eps3 = 0.1  # goal s3: 100 attempts, its anneal is over
    probs = np.asarray(hq.policy(st, chain_state(S2, False), jnp.ones(2, bool), hyper, CLOCK)).reshape(6, 2)
    np.testing.assert_allclose(probs[S3], [eps3 / 2, 1 - eps3 / 2], rtol=1e-6)
    assert probs.sum() == pytest.approx(1.0) and probs[[S1, S2, 3, S5, S6]].sum() == 0.0


def test_exact_value_of_the_goal_policy_matches_flat_evaluation():
    """Meta: s6 from s2, s1 from s6; controller: right toward s6, left toward s1. That is the flat
    policy 'right until s6 is visited, then left' on the 12 states, whose value we know exactly."""
    env = ql.make("hdqn-chain")
    mdp = env.to_mdp()
    meta = np.zeros((6, 6))
    meta[S2, S6] = meta[S6, S1] = 1.0
    ctrl = np.zeros((6, 6, 2))
    ctrl[:, S6, RIGHT] = 1.0
    ctrl[:, S1, LEFT] = 1.0
    flat = np.where(np.arange(12) < 6, RIGHT, LEFT)
    for gamma in (1.0, 0.9, 0.5):
        want = ql.planning.evaluate_policy(mdp, flat, gamma=gamma)
        assert goal_greedy_value(mdp, env.observations, meta, ctrl, gamma) == pytest.approx(want, abs=1e-9)
    assert goal_greedy_value(mdp, env.observations, meta, ctrl, 1.0) == pytest.approx(0.208, abs=1e-9)
    meta_left = np.zeros((6, 6))
    meta_left[:, S1] = 1.0  # always aim for s1: straight left, 0.01
    assert goal_greedy_value(mdp, env.observations, meta_left, ctrl, 1.0) == pytest.approx(0.01)
    # ties split evenly: in s2 goals s1 and s6 tie → half of each
    meta_tie = meta.copy()
    meta_tie[S2, S1] = 1.0
    assert goal_greedy_value(mdp, env.observations, meta_tie, ctrl, 1.0) == pytest.approx((0.208 + 0.01) / 2)


def test_h_q_learns_the_optimum_where_flat_q_learning_does_not():
    """Kulkarni et al. (2016) Fig. 3 in miniature: 4 seeds, 3,000 episodes."""
    run = ql.train("hdqn-chain", algo="h-q", episodes=3_000, seeds=4, controller_anneal=200)
    np.testing.assert_allclose(run.evaluate(exact=True, gamma=1.0), 0.208, atol=1e-9)
    assert np.nanmean(run.episode_returns[:, -500:]) > 0.1  # with ε₂ at 0.1 by now
    flat = ql.train("hdqn-chain", algo="q-learning", episodes=3_000, seeds=4)
    np.testing.assert_allclose(flat.evaluate(exact=True, gamma=1.0), 0.01, atol=1e-9)
    assert np.nanmean(flat.episode_returns[:, -500:]) < 0.02


def chain_benchmark():
    return benchmark_scripts.load("hdqn_chain")


def test_optimal_policy_visits_by_hand():
    """Right until s6, then left: a fair walk from s2 absorbed at s1 or s6 arrives in s3, s4, s5
    2(5 − j)/5 times (j = 2, 3, 4: 1.2, 0.8, 0.4) and in s6 with probability 1/5; from s6 the walk
    back passes s5, s4, s3 once each: 1.4, 1.0, 0.6, 0.2 per episode."""
    bench = chain_benchmark()
    solved = ql.solve("hdqn-chain", gamma=1.0)
    visits = bench.expected_visits(ql.make("hdqn-chain").to_mdp(), np.asarray(solved.policy))
    np.testing.assert_allclose(visits, [1.0, 0.8, 1.4, 1.0, 0.6, 0.2], atol=1e-12)


def test_h_q_visits_s6_far_more_often_than_flat_q_learning():
    """Kulkarni et al. (2016) Fig. 3's visit panel in miniature (4 seeds, 4,000 episodes): over
    the last 1,000 episodes h-q arrives in s6 0.07-0.28 times per episode per seed (the optimal
    policy: 0.2), flat Q-learning about 0.003 (it learned the left walk; only ε visits s6)."""
    bench = chain_benchmark()
    E = 4_000
    runs = {algo: ql.train("hdqn-chain", algo=algo, episodes=E, seeds=4, record_transitions=True)
            for algo in ("h-q", "q-learning")}
    late = {algo: bench.visits_per_episode(run.transitions, E)[:, -1_000:].mean(axis=1) for algo, run in runs.items()}
    # Counting check: every episode arrives in s1 exactly once (it ends there; no time limit).
    np.testing.assert_array_equal(late["h-q"][:, 0], 1.0)
    assert np.all(late["h-q"][:, 5] > 0.05) and late["h-q"][:, 5].mean() > 0.1
    assert late["q-learning"][:, 5].mean() < 0.01
    assert late["h-q"][:, 5].mean() > 10 * late["q-learning"][:, 5].mean()
    assert np.all(late["h-q"][:, 2:6].sum(axis=1) > 5 * late["q-learning"][:, 2:6].sum(axis=1))  # s3..s6 too


def test_same_seed_same_tables_other_seeds_other_tables():
    a = ql.train("hdqn-chain", algo="h-q", episodes=300, seeds=4, seed=5)  # the shapes of the test above: no compile
    b = ql.train("hdqn-chain", algo="h-q", episodes=300, seeds=4, seed=5)
    ta, tb = a.trainer.state.learner.tables, b.trainer.state.learner.tables
    for name in ("meta", "controller", "attempts", "success"):
        np.testing.assert_array_equal(np.asarray(ta[name]), np.asarray(tb[name]))
    assert not np.array_equal(np.asarray(ta["controller"][0]), np.asarray(ta["controller"][1]))


def test_checkpoint_resume_continues_bit_identically(tmp_path):
    from qlearn.train.tabular.trainer import TabularTrainer

    whole = TabularTrainer("hdqn-chain", "h-q", episodes=600, seeds=2, chunk_size=500)
    whole.run()
    half = TabularTrainer("hdqn-chain", "h-q", episodes=600, seeds=2, chunk_size=500)
    half.run_chunk()
    half.checkpoint(tmp_path / "ck")
    back = TabularTrainer.restore(tmp_path / "ck")
    back.run()
    for name in ("meta", "controller", "attempts", "success"):
        np.testing.assert_array_equal(np.asarray(back.state.learner.tables[name]),
                                      np.asarray(whole.state.learner.tables[name]))
    run = back.result()
    run.save(tmp_path / "run")
    np.testing.assert_array_equal(ql.load(tmp_path / "run").evaluate(exact=True, gamma=1.0),
                                  run.evaluate(exact=True, gamma=1.0))


@pytest.mark.parametrize("hp, words", [
    ({"controller_anneal": 0}, "controller_anneal"),
    ({"success_threshold": 1.5}, "success_threshold"),
    ({"controller_epsilon": -0.1}, "controller_epsilon"),
    ({"exploration": "softmax"}, "exploration must be 'epsilon-greedy'"),
    ({"alpha": "poly:0.8"}, "per-visit"),
])
def test_bad_hyperparameters_are_one_sentence(hp, words):
    with pytest.raises(QLearnError, match=words):
        ql.train("hdqn-chain", algo="h-q", episodes=10, **hp)


def test_bad_observations_are_one_sentence():
    env = ql.make("hdqn-chain")

    class Bad:
        observations = np.arange(5)

        def to_mdp(self):
            return env.to_mdp()

    with pytest.raises(QLearnError, match="env.observations must be 12 non-negative integers"):
        ql.train(Bad(), algo="h-q", episodes=10, seeds=1)


def test_the_issues_literal_h_dqn_call_on_the_chain_runs_its_tabular_twin():
    """``ql.train("hdqn-chain", algo="h-dqn", episodes=...)`` as the issue writes it: on a finite
    env h-dqn's registered ``finite_twin``, h-q, runs (the same run bit for bit); on a JAX env
    h-dqn stays the deep learner."""
    from qlearn.agents.registry import algo_for_env

    run = ql.train("hdqn-chain", algo="h-dqn", episodes=300, seeds=2, seed=4)
    twin = ql.train("hdqn-chain", algo="h-q", episodes=300, seeds=2, seed=4)
    assert run.algo == "h-q"
    np.testing.assert_array_equal(run.q, twin.q)
    np.testing.assert_array_equal(run.episode_returns, twin.episode_returns)
    assert algo_for_env("h-dqn", ql.make("hdqn-chain")).name == "h-q"
    assert algo_for_env("h-dqn", "key-door-jax").name == "h-dqn"
    assert algo_for_env("dqn", "hdqn-chain").name == "dqn"  # no twin: the deep family's own sentence



def test_a_sweep_of_h_dqn_on_the_chain_sweeps_its_tabular_twin():
    sw = ql.sweep("hdqn-chain", "h-dqn", episodes=200, seeds=2, seed=4, grid={"gamma": [0.9, 1.0]})
    assert [r.algo for r in sw.runs] == ["h-q", "h-q"]
    alone = ql.train("hdqn-chain", algo="h-q", episodes=200, seeds=2, seed=4, gamma=0.9)
    np.testing.assert_array_equal(sw.runs[0].q, alone.q)
