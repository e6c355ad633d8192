"""Minimax-Q and independent Q-learning: replayed by hand, against Shapley's values, and as
runs (determinism, checkpoints, bad input)."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.core.zero_sum import solve_numpy
from qlearn.envs.games import MarkovGame
from qlearn.errors import QLearnError
from qlearn.planning.games import shapley


def _random_game(seed=0, S=4, A=2, B=3):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), (S, A, B))
    R = rng.uniform(-1, 1, (S, A, B))
    return MarkovGame(P, np.stack([R, -R]), initial=np.ones(S) / S)


@pytest.mark.parametrize("which", ["littman-soccer", "random"])
def test_minimax_q_replayed_by_hand(which):
    """Every update of a recorded run, redone in NumPy float64 with the exact LP."""
    g = ql.make(which) if which != "random" else _random_game(2, S=5, A=3, B=3)
    A, B = g.num_actions
    steps = 20_000 if which != "random" else 5000
    run = ql.train(g, algo="minimax-q", steps=steps, seeds=1, alpha=0.3, gamma=0.9, record_transitions=True)
    tr = {k: v[0] for k, v in run.transitions.items()}
    Q, V = np.zeros((g.num_states, A, B)), np.zeros(g.num_states)
    for s, a, r, s2, term in zip(tr["obs"], tr["action"], tr["reward"], tr["next_obs"], tr["terminated"]):
        a0, a1 = divmod(int(a), B)
        target = r[0] + 0.9 * (1 - term) * V[s2]
        Q[s, a0, a1] += 0.3 * (target - Q[s, a0, a1])
        V[s] = solve_numpy(Q[s])[2]
    np.testing.assert_allclose(run.q[0], Q, atol=1e-4)
    np.testing.assert_allclose(run.tables["v"][0], V, atol=1e-4)
    assert np.abs(Q).max() > 0.1  # goals were scored (rewards came in): the check is not vacuous
    if which == "random":
        assert np.abs(V).min() > 0.1  # and the matrix-game values moved in every state


def test_iql_replayed_by_hand():
    g = ql.make("littman-soccer")
    run = ql.train(g, algo="iql", steps=3000, seeds=1, alpha=0.3, gamma=0.9, record_transitions=True)
    tr = {k: v[0] for k, v in run.transitions.items()}
    Q = [np.zeros((g.num_states, 5)), np.zeros((g.num_states, 5))]
    for s, a, r, s2, term in zip(tr["obs"], tr["action"], tr["reward"], tr["next_obs"], tr["terminated"]):
        for i, ai in enumerate(divmod(int(a), 5)):
            target = r[i] + 0.9 * (1 - term) * Q[i][s2].max()
            Q[i][s, ai] += 0.3 * (target - Q[i][s, ai])
    np.testing.assert_allclose(run.tables["q0"][0], Q[0], atol=1e-5)
    np.testing.assert_allclose(run.tables["q1"][0], Q[1], atol=1e-5)


def test_minimax_q_converges_to_shapleys_q():
    g = _random_game()
    sol = shapley(g, 0.9)
    run = ql.train(g, algo="minimax-q", steps=100_000, seeds=2, alpha="poly:0.7", epsilon=0.3)
    assert np.abs(run.q - sol.q[0]).max() < 0.1
    assert np.abs(run.exploitability().gain).max() < 0.05


def test_minimax_q_learns_rock_paper_scissors_and_iql_does_not_settle():
    run = ql.train("biased-rps", algo="minimax-q", steps=20_000, seeds=2, alpha=0.05)
    np.testing.assert_allclose(run.policy(0), [[[1 / 16, 10 / 16, 5 / 16]]] * 2, atol=0.05)
    assert np.abs(run.exploitability().gain).max() < 0.5  # out of a payoff range of 100
    iql = ql.train("biased-rps", algo="iql", steps=20_000, seeds=2, alpha=0.05)
    assert iql.exploitability().gain.min() > 2.0  # a deterministic policy in RPS is exploited


def test_random_opponent_plays_uniformly():
    run = ql.train("littman-soccer", algo="minimax-q", steps=2000, seeds=1, opponent="random")
    np.testing.assert_allclose(run.policy(1), 0.2)
    run = ql.train("chicken", algo="iql", steps=200, seeds=1, opponent="random")
    np.testing.assert_allclose(run.policy(1), 0.5)
    np.testing.assert_array_equal(run.tables["q1"], 0.0)


@pytest.mark.heavy
def test_same_seed_same_run_different_seeds_differ():
    a = ql.train("littman-soccer", algo="minimax-q", steps=5000, seeds=2, seed=3)
    b = ql.train("littman-soccer", algo="minimax-q", steps=5000, seeds=2, seed=3)
    np.testing.assert_array_equal(a.q, b.q)
    assert not np.array_equal(a.q[0], a.q[1])
    c = ql.train("littman-soccer", algo="minimax-q", steps=5000, seeds=2, seed=4)
    assert not np.array_equal(a.q, c.q)


@pytest.mark.heavy
def test_checkpoint_resumes_bit_identically(tmp_path):
    from qlearn.train.games.trainer import GameTrainer

    full = ql.train("littman-soccer", algo="minimax-q", steps=6000, seeds=2, chunk_size=2000)
    t = GameTrainer("littman-soccer", "minimax-q", steps=6000, seeds=2, chunk_size=2000)
    t.run_chunk()
    t.checkpoint(tmp_path / "ck")
    resumed = GameTrainer.restore(tmp_path / "ck").run()
    np.testing.assert_array_equal(resumed.q, full.q)
    np.testing.assert_array_equal(resumed.episode_returns, full.episode_returns)
    full.save(tmp_path / "run")
    loaded = ql.load(tmp_path / "run")
    np.testing.assert_array_equal(loaded.policy(0), full.policy(0))


def test_an_unnamed_game_survives_a_checkpoint(tmp_path):
    g = _random_game(1)
    run = ql.train(g, algo="iql", steps=500, seeds=1)
    run.save(tmp_path / "run")
    loaded = ql.load(tmp_path / "run")
    np.testing.assert_allclose(loaded.game.transitions, g.transitions, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(loaded.tables["q0"], run.tables["q0"])


def test_episode_returns_are_per_agent_and_zero_sum():
    run = ql.train("littman-soccer", algo="iql", steps=20_000, seeds=2)
    R = run.agent_returns
    assert R.shape[2] == 2
    np.testing.assert_array_equal(run.episode_returns, R[..., 0])
    done = ~np.isnan(R[..., 0])
    np.testing.assert_array_equal(R[..., 0][done], -R[..., 1][done])
    assert set(np.unique(R[..., 0][done])) <= {-1.0, 1.0}


def test_bad_input_one_sentence():
    with pytest.raises(QLearnError, match="needs a two-player zero-sum game; 'chicken' is not one"):
        ql.train("chicken", algo="minimax-q", steps=10, seeds=1)
    with pytest.raises(QLearnError, match="multi-agent algorithms need a Markov game"):
        ql.train("gridworld", algo="minimax-q", steps=10, seeds=1)
    with pytest.raises(QLearnError, match="finite environment"):
        ql.train("littman-soccer", algo="q-learning", steps=10, seeds=1)
    with pytest.raises(QLearnError, match="Unknown opponent 'randm'"):
        ql.train("chicken", algo="iql", steps=10, opponent="randm", seeds=1)
    with pytest.raises(QLearnError, match=r"gamma must be a number in \[0.0, 1.0\)"):
        ql.train("chicken", algo="iql", steps=10, gamma=1.0, seeds=1)


def test_iql_with_a_per_visit_step_size_counts_its_visits():
    """IQL keeps per-agent visit counts when α is per visit (1/n^0.7 here): each agent's counts sum
    to the steps taken (mutmut: a mutant that dropped the count tables crashed this configuration,
    and no test ran it)."""
    run = ql.train("biased-rps", algo="iql", steps=300, seeds=1, alpha="poly:0.7")
    for i in range(2):
        n = np.asarray(run.tables[f"n{i}"])
        assert n.sum() == 300 and n.min() >= 0
