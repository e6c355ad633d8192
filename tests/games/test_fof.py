"""Friend-or-Foe Q (Littman 2001): replayed by hand, on a common-payoff game, against minimax-Q."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.core.zero_sum import solve_numpy
from qlearn.envs.games import MarkovGame
from qlearn.errors import QLearnError
from qlearn.planning.games import shapley


def _general_sum_game(seed=0, S=4, A=2, B=3):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), (S, A, B))
    return MarkovGame(P, rng.uniform(-1, 1, (2, S, A, B)), initial=np.ones(S) / S)


@pytest.mark.heavy
@pytest.mark.parametrize("algo", ["friend-q", "foe-q"])
def test_replayed_by_hand(algo):
    """Every update of a recorded run on a general-sum game, redone in NumPy float64."""
    g = _general_sum_game(3, S=5, A=3, B=2)
    A, B = g.num_actions
    run = ql.train(g, algo=algo, steps=4000, seeds=1, alpha=0.3, gamma=0.9, record_transitions=True)
    tr = {k: v[0] for k, v in run.transitions.items()}
    Q, V = np.zeros((2, g.num_states, A, B)), np.zeros((2, g.num_states))
    for s, a, r, s2, term in zip(tr["obs"], tr["action"], tr["reward"], tr["next_obs"], tr["terminated"]):
        a0, a1 = divmod(int(a), B)
        for i in range(2):
            nxt = Q[i, s2].max() if algo == "friend-q" else V[i, s2]
            Q[i, s, a0, a1] += 0.3 * (r[i] + 0.9 * (1 - term) * nxt - Q[i, s, a0, a1])
            V[i, s] = solve_numpy(Q[i, s] if i == 0 else Q[i, s].T)[2]
    np.testing.assert_allclose(run.tables["q0"][0], Q[0], atol=1e-4)
    np.testing.assert_allclose(run.tables["q1"][0], Q[1], atol=1e-4)
    assert np.abs(Q[0] - Q[1]).max() > 0.5  # the two agents' tables differ: general-sum
    if algo == "foe-q":
        np.testing.assert_allclose(run.tables["v1"][0], V[1], atol=1e-4)
    else:  # greedy: each agent's part of its table's first best joint action
        j = Q.reshape(2, g.num_states, -1).argmax(-1)
        np.testing.assert_array_equal(run.policy(0)[0].argmax(-1), j[0] // B)
        np.testing.assert_array_equal(run.policy(1)[0].argmax(-1), j[1] % B)


@pytest.mark.parametrize("game, best", [("climbing", (0, 0)), ("penalty", (0, 0))])
def test_friend_q_finds_the_optimal_joint_action_of_a_common_payoff_game(game, best):
    run = ql.train(game, algo="friend-q", steps=3000, seeds=4, alpha=0.1, epsilon=0.2)
    for i in range(2):
        np.testing.assert_array_equal(run.policy(i)[:, 0].argmax(-1), best[i])
    np.testing.assert_allclose(run.q[:, 0].max(axis=(-2, -1)), {"climbing": 11, "penalty": 10}[game], atol=1e-3)
    assert np.abs(run.exploitability().gain).max() < 1e-9  # (11, 11) is a Nash equilibrium: no gain


@pytest.mark.heavy
def test_foe_q_on_a_zero_sum_game_is_minimax_q():
    g = MarkovGame(*_zero_sum_arrays(), initial=np.ones(4) / 4)
    sol = shapley(g, 0.9)
    kw = dict(steps=100_000, seeds=2, alpha="poly:0.7", epsilon=0.3)
    foe, mm = ql.train(g, algo="foe-q", **kw), ql.train(g, algo="minimax-q", **kw)
    assert np.abs(foe.q - sol.q[0]).max() < 0.1
    assert np.abs(foe.tables["q1"] + foe.tables["q0"]).max() < 1e-4  # agent 1's table is -Q, as minimax-Q assumes
    np.testing.assert_allclose(foe.tables["v0"], mm.tables["v"], atol=0.05)
    np.testing.assert_allclose(foe.tables["v1"], -foe.tables["v0"], atol=1e-4)
    assert np.abs(foe.exploitability().gain).max() < 0.05


def _zero_sum_arrays(seed=0, S=4, A=2, B=3):
    rng = np.random.default_rng(seed)
    P = rng.dirichlet(np.ones(S), (S, A, B))
    R = rng.uniform(-1, 1, (S, A, B))
    return P, np.stack([R, -R])


def test_bad_input_one_sentence():
    three = MarkovGame(np.ones((1, 2, 2, 2, 1)), np.zeros((3, 1, 2, 2, 2)), terminal=np.ones(1, bool))
    with pytest.raises(QLearnError, match="needs a 2-agent game; 'game' has 3 agents"):
        ql.train(three, algo="friend-q", steps=10, seeds=1)
