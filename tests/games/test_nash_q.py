"""Nash-Q (Hu & Wellman 2003): replayed by hand, and learning a Nash equilibrium pair in grid game 1."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.core.bimatrix import TOL
from qlearn.envs.games import MarkovGame
from qlearn.planning.equilibria import nash


def _select(A, B):
    eqs = nash(np.stack([A, B]))
    if not eqs:  # degenerate: the pure profile of least total regret
        regret = (A.max(0, keepdims=True) - A) / max(np.ptp(A), 1e-30) + (B.max(1, keepdims=True) - B) / max(np.ptp(B), 1e-30)
        i, j = np.unravel_index(np.argmin(regret), A.shape)
        return np.array([A[i, j], B[i, j]])
    sums = np.array([e.values.sum() for e in eqs])
    return eqs[int(np.argmax(sums >= sums.max() - TOL * (np.ptp(A) + np.ptp(B))))].values


def test_nash_q_replayed_by_hand():
    rng = np.random.default_rng(5)
    S, A, B = 3, 2, 3
    g = MarkovGame(rng.dirichlet(np.ones(S), (S, A, B)), rng.uniform(-1, 1, (2, S, A, B)), initial=np.ones(S) / S)
    run = ql.train(g, algo="nash-q", steps=1500, seeds=1, alpha=0.3, gamma=0.9, record_transitions=True)
    tr = {k: v[0] for k, v in run.transitions.items()}
    Q, V = np.zeros((2, S, A, B)), np.zeros((2, S))
    for s, a, r, s2, term in zip(tr["obs"], tr["action"], tr["reward"], tr["next_obs"], tr["terminated"]):
        a0, a1 = divmod(int(a), B)
        for i in range(2):
            Q[i, s, a0, a1] += 0.3 * (r[i] + 0.9 * (1 - term) * V[i, s2] - Q[i, s, a0, a1])
        V[:, s] = _select(Q[0, s], Q[1, s])
    np.testing.assert_allclose(run.tables["q0"][0], Q[0], atol=1e-4)
    np.testing.assert_allclose(run.tables["q1"][0], Q[1], atol=1e-4)
    np.testing.assert_allclose(run.tables["v1"][0], V[1], atol=1e-4)
    assert np.abs(V).min() > 0.05 and np.abs(Q[0] - Q[1]).max() > 0.5  # not vacuous, general-sum


@pytest.mark.heavy
def test_nash_q_learns_a_nash_equilibrium_pair_in_grid_game_1():
    run = ql.train("grid-game-1", algo="nash-q", steps=10_000, seeds=4, alpha=0.5, gamma=0.99, epsilon=0.3)
    e = run.exploitability(0.99)
    assert np.abs(e.gain).max() < 1e-6  # neither agent gains by deviating, exactly
    np.testing.assert_allclose(e.reference, 100 * 0.99 ** 3, rtol=1e-9)  # both reach their goals in 4 moves


@pytest.mark.slow
def test_nash_q_grid_game_1_many_seeds():
    run = ql.train("grid-game-1", algo="nash-q", steps=50_000, seeds=16, alpha=0.5, gamma=0.99, epsilon=0.3)
    gain = run.exploitability(0.99).gain.max(axis=1)
    # measured: 15 of the 16 seeds at an exact Nash equilibrium; seed 9's pair is not (one
    # agent gains 6.47 by deviating): Hu & Wellman's convergence conditions do not hold here
    assert (gain < 1e-6).sum() == 15 and 6.0 < gain.max() < 7.0
