"""Why Minimax-Q on Littman's soccer ends about as exploitable as independent Q at 1M steps
(issue 31; ``benchmarks/soccer_exploitability.py`` has the curves, ``docs/algorithms/minimax-q.md``
the finding): not the LP, which agrees with scipy on the learned tables, but what it does with a
table still at its initial zeros — a degenerate matrix game whose solver returns one pure
strategy per player, stand for A and N for B — so self-play from Q = 0 stays passive and the
states a best response leads to stay unlearned."""

import numpy as np
import pytest
from scipy.optimize import linprog

import qlearn as ql

N, STAND = 0, 4


def _maximin(M):
    m, n = M.shape
    res = linprog(np.r_[np.zeros(m), -1.0], A_ub=np.c_[-M.T, np.ones(n)], b_ub=np.zeros(n),
                  A_eq=np.r_[np.ones(m), 0.0][None], b_eq=[1.0], bounds=[(0, None)] * m + [(None, None)],
                  method="highs")
    return res.x[:m], float(res.x[-1])


@pytest.mark.heavy  # 20k soccer steps and 300 LPs: 7 s on the 2-core machine
def test_minimax_q_soccer_lp_agrees_with_scipy_and_an_all_zero_table_stands_still():
    run = ql.train("littman-soccer", algo="minimax-q", steps=20_000, seeds=1, seed=3, gamma=0.9)
    t = {k: np.asarray(v[0], np.float64) for k, v in run.tables.items()}
    solved = np.nonzero(np.abs(t["pi"] - 0.2).max(-1) > 1e-6)[0]  # states whose LP was solved (π left uniform)
    assert len(solved) > 300
    gaps = []
    for s in solved:
        Q = t["q"][s]
        value = _maximin(Q)[1]
        gaps.append([abs(value - t["v"][s]), value - (t["pi"][s] @ Q).min(), (Q @ t["pi_opponent"][s]).max() - value])
    # the stored value, and each player's guarantee, against HiGHS on the same learned matrix
    assert np.max(gaps) < 5e-4
    assert np.abs(t["q"][solved]).max() > 0.5  # goals were scored: not only all-zero matrices
    # A solved state whose table is still all zeros: each player gets the same pure strategy —
    # A stands, B steps N: with the ball, B does not run for its goal unless ε makes it. (Should the
    # solver's tie-break change, the explanation in docs/algorithms/minimax-q.md must be redone.)
    zero = [s for s in solved if not t["q"][s].any()]
    assert len(zero) > 50
    np.testing.assert_array_equal(t["pi"][zero], np.eye(5)[[STAND] * len(zero)])
    np.testing.assert_array_equal(t["pi_opponent"][zero], np.eye(5)[[N] * len(zero)])


@pytest.mark.slow
def test_littmans_mm_foe_q_from_one_is_far_less_exploitable_than_minimax_q_from_zero():
    """1M steps, 4 seeds (~3 min): Foe-Q (two tables) with Littman's Q = V = 1 against the
    one-table Minimax-Q from 0 and independent Q (the benchmark's 1M column)."""
    kw = dict(steps=1_000_000, seeds=4, seed=3, gamma=0.9)
    mm = ql.train("littman-soccer", algo="foe-q", q_init=1.0, **kw).exploitability().worst_case
    zero = ql.train("littman-soccer", algo="minimax-q", **kw).exploitability().worst_case
    iql = ql.train("littman-soccer", algo="iql", **kw).exploitability().worst_case
    assert mm.min() > -0.06
    assert zero.mean() < -0.3 and iql.mean() < -0.2
