"""The jitted tabular engine: updates inside the scan, exploration, budgets, determinism, resume."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError
from qlearn.train.tabular.trainer import TabularTrainer


def chain(n=3, reward=1.0, time_limit=None):
    """States 0..n-1; action 1 moves right, action 0 stays; entering n-1 ends with `reward`."""
    P = np.zeros((n, 2, n))
    R = np.zeros((n, 2))
    for s in range(n - 1):
        P[s, 0, s] = 1
        P[s, 1, s + 1] = 1
    R[n - 2, 1] = reward
    term = np.zeros(n, bool)
    term[-1] = True
    return ql.TabularMDP(P, R, terminal=term, time_limit=time_limit)


def bandit(rewards, time_limit=1):
    """One state, one step per episode: action a pays rewards[a]."""
    A = len(rewards)
    P = np.ones((1, A, 1))
    return ql.TabularMDP(P, np.array([rewards], float), time_limit=time_limit)


def test_first_update_inside_the_engine_is_the_hand_computed_one():
    # q_init 0.5, α 0.1, γ 0.9: whatever action is taken first from state 0 (reward 0, not
    # terminal), Q(0, a) = 0.5 + 0.1 * (0 + 0.9 * 0.5 - 0.5) = 0.495
    run = ql.train(chain(), steps=1, alpha=0.1, gamma=0.9, q_init=0.5, record_transitions=True, seeds=1)
    a = int(run.transitions["action"][0, 0])
    assert run.transitions["obs"][0, 0] == 0 and run.transitions["next_obs"][0, 0] == a
    expected = np.full((3, 2), 0.5)
    expected[0, a] = 0.495
    np.testing.assert_allclose(run.q[0], expected, rtol=1e-6)


def test_engine_transitions_replay_to_the_same_table():
    """Re-apply every recorded transition with the textbook update in NumPy: same Q."""
    mdp = chain(4)
    for algo in ["q-learning", "sarsa", "expected-sarsa"]:
        trainer = TabularTrainer(mdp, algo, steps=300, alpha=0.3, gamma=0.8, epsilon=0.4, record_transitions=True, seeds=1)
        run = trainer.run()
        tr = {k: v[0] for k, v in run.transitions.items()}
        # Sarsa's last update used the action it will take next: kept in the trainer state.
        following = np.append(tr["action"][1:], int(np.asarray(trainer.state.learner.carry["pending"])[0]) if algo == "sarsa" else -1)
        q = np.zeros((4, 2))
        for i in range(300):
            s, a, r, s2 = tr["obs"][i], tr["action"][i], tr["reward"][i], tr["next_obs"][i]
            cont = 0.0 if tr["terminated"][i] else 0.8
            if algo == "q-learning":
                v = q[s2].max()
            elif algo == "sarsa":
                v = 0.0 if tr["terminated"][i] else q[s2, following[i]]
            else:
                ties = q[s2] == q[s2].max()
                pi = 0.4 / 2 + 0.6 * ties / ties.sum()
                v = pi @ q[s2]
            q[s, a] += 0.3 * (r + cont * v - q[s, a])
        np.testing.assert_allclose(run.q[0], q, rtol=1e-5, atol=1e-6, err_msg=algo)


def test_episode_bookkeeping_and_episode_budget():
    run = ql.train(chain(3), episodes=50, seeds=3, epsilon=0.5, record_transitions=True)
    assert run.episode_returns.shape == (3, 50) and np.all(run.num_episodes == 50)
    np.testing.assert_array_equal(run.episode_returns, 1.0)  # every episode ends at the goal
    assert np.all(run.episode_lengths >= 2)
    tr = run.transitions
    # the recorded valid steps are exactly the steps of the 50 episodes
    assert np.all(tr["valid"].sum(axis=1) == run.episode_lengths.sum(axis=1))
    assert np.all(tr["episode"][tr["valid"]] < 50)


def test_epsilon_greedy_action_frequencies_in_the_engine():
    # Bandit: action 0 pays 1, others 0. With γ = 0 the greedy action is 0 once tried, so
    # P(a = 0) = 1 - ε + ε/3 = 0.8 and P(a) = 0.1 for the others (ε = 0.3).
    run = ql.train(bandit([1.0, 0.0, 0.0]), steps=40_000, epsilon=0.3, gamma=0.0, record_transitions=True, seeds=1)
    actions = run.transitions["action"][0, 100:]
    freq = np.bincount(actions, minlength=3) / len(actions)
    tol = 5 * np.sqrt(0.16 / len(actions))  # 5 standard errors
    np.testing.assert_allclose(freq, [0.8, 0.1, 0.1], atol=tol)


def test_softmax_and_ucb_in_the_engine():
    # Softmax with Q fixed near (1, 0) by α→ tiny changes: frequencies ∝ exp(Q/τ).
    mdp = bandit([1.0, 0.0])
    run = ql.train(mdp, steps=20_000, exploration="softmax", temperature=0.5, gamma=0.0, alpha=1.0,
                   record_transitions=True, seeds=1)
    a = run.transitions["action"][0, 10:]
    p0 = np.exp(2.0) / (np.exp(2.0) + 1.0)
    assert abs(np.mean(a == 0) - p0) < 5 * np.sqrt(p0 * (1 - p0) / len(a))
    # UCB: tries every action once before repeating any
    run = ql.train(bandit([0.0, 0.0, 0.0, 1.0]), steps=4, exploration="ucb", gamma=0.0, record_transitions=True, seeds=1)
    assert sorted(run.transitions["action"][0].tolist()) == [0, 1, 2, 3]


def test_action_mask_is_respected_by_every_rule():
    P = np.ones((1, 4, 1))
    mdp = ql.TabularMDP(P, np.array([[0.0, 5.0, 0.0, 9.0]]), time_limit=1, action_mask=[[True, True, True, False]])
    for rule in ["epsilon-greedy", "softmax", "ucb"]:
        run = ql.train(mdp, steps=2000, exploration=rule, epsilon=0.5, record_transitions=True, seeds=1)
        assert not np.any(run.transitions["action"] == 3), rule
        assert run.greedy_policy()[0, 0] == 1


def test_truncation_bootstraps_termination_does_not():
    # One state, reward 1 per step, time limit 2, γ = 0.5: truncation bootstraps, so Q → 1/(1-γ) = 2.
    P = np.ones((1, 1, 1))
    looping = ql.TabularMDP(P, [[1.0]], time_limit=2)
    run = ql.train(looping, steps=20_000, alpha="poly:0.8", gamma=0.5, seeds=1)
    assert run.q[0, 0, 0] == pytest.approx(2.0, abs=1e-3)
    # The same reward on a terminating step: Q → 1 (no bootstrap).
    ending = ql.TabularMDP(P, [[1.0]], terminal=np.ones((1, 1, 1), bool))
    run = ql.train(ending, steps=2_000, alpha="poly:0.8", gamma=0.5, seeds=1)
    assert run.q[0, 0, 0] == pytest.approx(1.0, abs=1e-6)


def test_gaussian_reward_noise_has_the_stated_mean_and_std():
    P = np.ones((1, 1, 1))
    mdp = ql.TabularMDP(P, [[-0.1]], time_limit=1, reward_std=[[2.0]])
    run = ql.train(mdp, steps=50_000, record_transitions=True, seeds=1)
    r = run.transitions["reward"][0]
    assert abs(r.mean() + 0.1) < 5 * 2.0 / np.sqrt(len(r))
    assert abs(r.std() - 2.0) < 0.05


def test_same_seed_is_bit_identical_and_seeds_differ():
    env = ql.make("frozenlake-4x4")
    a = ql.train(env, steps=5_000, seeds=4, seed=7)
    b = ql.train(env, steps=5_000, seeds=4, seed=7)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
    for i in range(4):
        for j in range(i):
            assert not np.array_equal(a.q[i], a.q[j])
    c = ql.train(env, steps=5_000, seeds=4, seed=8)
    assert not np.array_equal(a.q, c.q)


def test_seed_k_does_not_depend_on_how_many_seeds_run():
    env = ql.make("frozenlake-4x4")
    many = ql.train(env, steps=3_000, seeds=6, seed=3)
    one = ql.train(env, steps=3_000, seeds=1, seed=3)
    np.testing.assert_array_equal(many.q[0], one.q[0])


@pytest.mark.parametrize("algo, env, extra", [
    ("q-learning", "gridworld", {}), ("double-q", "gridworld", {}), ("sarsa", "gridworld", {}),
    ("ucb-q", "gridworld", {"horizon": 20}),
    ("smdp-q", "four-rooms", {"options": "hallway", "primitives": False, "episodes": 60}),
    ("intra-option-q", "four-rooms", {"options": "hallway", "episodes": 60}),
])
def test_checkpoint_and_restore_continue_bit_identically(tmp_path, algo, env, extra):
    kw = dict(episodes=300, seeds=2, seed=1, chunk_size=500, record_transitions=True) | extra
    full = TabularTrainer(env, algo, **kw).run()
    part = TabularTrainer(env, algo, **kw)
    part.run_chunk()
    part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    resumed = TabularTrainer.restore(tmp_path / "ck").run()
    np.testing.assert_array_equal(full.q, resumed.q)
    np.testing.assert_array_equal(full.episode_returns, resumed.episode_returns)
    for k in full.transitions:
        np.testing.assert_array_equal(full.transitions[k], resumed.transitions[k])
    loaded = ql.load(tmp_path / "ck")
    assert loaded.algo == algo and loaded.q.shape == full.q.shape


def test_custom_mdp_round_trips_through_a_checkpoint(tmp_path):
    run = ql.train(chain(4), steps=500, seeds=2)
    run.save(tmp_path / "run")
    back = ql.load(tmp_path / "run")
    np.testing.assert_array_equal(back.q, run.q)
    np.testing.assert_array_equal(back.mdp.transitions, run.mdp.transitions)
    # terminal states stay terminal states (no decision there), not only terminating entries
    np.testing.assert_array_equal(back.mdp.terminal, run.mdp.terminal)
    np.testing.assert_array_equal(back.mdp.terminates, run.mdp.terminates)


def test_double_q_reports_the_mean_of_its_tables():
    t = TabularTrainer(chain(3), "double-q", steps=200, epsilon=0.5, seeds=1)
    t.run()
    q1 = np.asarray(t.state.learner.tables["q"])[0]
    q2 = np.asarray(t.state.learner.tables["q2"])[0]
    np.testing.assert_allclose(t.result().q[0], (q1 + q2) / 2)
    assert not np.array_equal(q1, q2)


def test_ucb_q_shapes_and_optimism():
    run = ql.train(chain(3), algo="ucb-q", episodes=1000, horizon=4, gamma=1.0, c=0.05, seeds=2)
    assert run.q.shape == (2, 4, 3, 2)
    assert run.greedy_policy().shape == (2, 4, 3)
    # Undiscounted, staying is free: any policy reaching the goal within H = 4 steps is optimal.
    optimum = ql.solve(chain(3), gamma=1.0, horizon=4).value
    assert optimum == 1.0
    np.testing.assert_allclose(run.evaluate(exact=True), optimum)
    assert np.nanmean(run.episode_returns[:, -100:]) > 0.95


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(alpha=0.0), r"alpha must be a number in \(0.0, 1.0\]"),
        (dict(alpha=1.5), "alpha"),
        (dict(gamma=1.1), r"gamma must be a number in \[0.0, 1.0\]"),
        (dict(epsilon=-0.1), "epsilon"),
        (dict(epsilon="linear:1,2,0.5"), "epsilon"),
        (dict(temperature=0), "temperature"),
        (dict(exploration="softmx"), "Did you mean 'softmax'"),
        (dict(alpah=0.1), "Did you mean 'alpha'"),
        (dict(seeds=0), "seeds"),
        (dict(episodes=-5), "episodes"),
        (dict(steps=10, episodes=10), "exactly one budget"),
        (dict(epsilon=float("nan")), "NaN"),
    ],
)
def test_bad_hyperparameters_get_one_sentence(kwargs, match):
    kwargs.setdefault("episodes", 10) if "steps" not in kwargs else None
    with pytest.raises(QLearnError, match=match):
        ql.train(chain(), **kwargs)


def test_unknown_algorithm_suggests_the_closest():
    with pytest.raises(QLearnError, match="Did you mean 'q-learning'"):
        ql.train(chain(), algo="q-leaning", seeds=1)


def test_ucb_q_without_horizon_on_an_unlimited_env_is_refused():
    with pytest.raises(QLearnError, match="horizon"):
        ql.train(chain(), algo="ucb-q", episodes=5, seeds=1)


def test_expected_sarsa_with_greedy_policy_matches_q_learning():
    kw = dict(steps=3000, epsilon=0.0, alpha=0.3, gamma=0.9, seed=4)
    a = ql.train(chain(4), algo="q-learning", **kw)
    b = ql.train(chain(4), algo="expected-sarsa", **kw)
    np.testing.assert_allclose(a.q, b.q, rtol=1e-6)
    assert np.abs(a.q).max() > 0.5  # it learned something


def test_episode_budget_on_a_continuing_task_is_refused():
    with pytest.raises(QLearnError, match="steps budget"):
        ql.train("sutton-barto-3.5", episodes=10, seeds=1)
    run = ql.train("sutton-barto-3.5", steps=1000, seeds=1)
    assert run.num_episodes[0] == 0 and run.episode_returns.shape == (1, 0)


@pytest.mark.parametrize("budget", [dict(steps=2_345), dict(episodes=40)])
def test_results_do_not_depend_on_the_chunk_size(budget):
    env = ql.make("frozenlake-4x4")
    runs = [TabularTrainer(env, seeds=3, seed=5, chunk_size=c, **budget).run() for c in (None, 100, 777)]
    for other in runs[1:]:
        np.testing.assert_array_equal(runs[0].q, other.q)
        np.testing.assert_array_equal(runs[0].episode_returns, other.episode_returns)


def test_huge_budgets_are_clamped_or_refused():
    t = TabularTrainer(chain(), episodes=100_000, seeds=1)
    assert t.max_steps == 2**31 - 1
    with pytest.raises(QLearnError, match="at most"):
        TabularTrainer(chain(), steps=2**31, seeds=1)


def test_a_second_run_with_the_same_shapes_compiles_nothing_and_uses_its_own_values():
    from qlearn.train.tabular import engine as tabular

    mdp = chain(4)
    ql.train(mdp, steps=50, seeds=2, alpha=0.1, gamma=0.9, epsilon=0.1)
    programs = dict(tabular._PROGRAMS)
    # other α, γ, ε, q_init, budget and seed: the same compiled program, its own numbers
    for alpha, gamma, q0 in ((0.5, 0.8, 0.5), (0.25, 0.5, 2.0)):
        run = ql.train(mdp, steps=1, seeds=2, seed=7, alpha=alpha, gamma=gamma, epsilon=0.3, q_init=q0,
                       record_transitions=False)
        assert tabular._PROGRAMS.keys() == programs.keys()
        assert all(p._cache_size() == 1 for p in tabular._PROGRAMS.values())
        expected = q0 + alpha * (gamma * q0 - q0)  # the first update from state 0, reward 0
        touched = run.q[:, 0][run.q[:, 0] != q0]
        np.testing.assert_allclose(touched, expected, rtol=1e-6)
        assert touched.size == 2  # one update per seed
    # a schedule's numbers are values too; its kind is part of the program
    ql.train(mdp, steps=50, seeds=2, epsilon="linear:1,0.1,0.5")
    n = len(tabular._PROGRAMS)
    ql.train(mdp, steps=80, seeds=2, epsilon="linear:0.5,0.2,0.3")
    assert len(tabular._PROGRAMS) == n


def test_predict_is_the_greedy_action_of_a_state():
    run = ql.train(chain(3), episodes=200, seeds=2, alpha=0.5, gamma=0.9, epsilon=0.3)
    policy = run.greedy_policy()
    assert run.predict(0) == policy[0, 0] == 1 and run.predict(1, seed_index=1) == policy[1, 1] == 1
    np.testing.assert_array_equal(run.predict(np.array([0, 1])), policy[0, :2])
    with pytest.raises(QLearnError, match="obs must be a state index"):
        run.predict(7)
    with pytest.raises(QLearnError, match="seed_index"):
        run.predict(0, seed_index=2)


def test_no_budget_on_a_task_that_never_ends_an_episode_is_a_million_steps():
    """1,000 episodes by default, but on a continuing task (no terminal transition, no time
    limit) an episodes budget could never end: the family's continuing budget, 1M steps, instead,
    in the API as on the command line; an explicit episodes budget there stays an error."""
    run = ql.train("riverswim", seeds=1)
    assert run.steps == 1_000_000
    assert ql.train("gridworld", seeds=1).num_episodes[0] == 1000
    with pytest.raises(QLearnError, match="never ends an episode"):
        ql.train("riverswim", episodes=10, seeds=1)
