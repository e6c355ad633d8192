"""Matrix-game solvers against published equilibria and against scipy's HiGHS."""

import numpy as np
import pytest
from scipy.optimize import linprog

import qlearn as ql
from qlearn.errors import QLearnError
from qlearn.planning import equilibria as eq


def _payoffs(name):
    return ql.make(name).rewards[:, 0, ..., 0]


def _scipy_value(M):
    m, n = M.shape
    c = np.r_[np.zeros(m), -1.0]
    res = linprog(c, A_ub=np.c_[-M.T, np.ones(n)], b_ub=np.zeros(n), A_eq=np.r_[np.ones(m), 0.0][None],
                  b_eq=[1.0], bounds=[(0, None)] * m + [(None, None)], method="highs")
    return res.x[-1]


def test_rock_paper_scissors_value_zero_at_uniform():
    sol = eq.minimax(_payoffs("rock-paper-scissors")[0])
    assert sol.value == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(sol.row, [1 / 3] * 3, atol=1e-12)
    np.testing.assert_allclose(sol.col, [1 / 3] * 3, atol=1e-12)


def test_biased_rps_equilibrium_of_openspiel():
    sol = eq.minimax(_payoffs("biased-rps")[0])
    np.testing.assert_allclose(sol.row, [1 / 16, 10 / 16, 5 / 16], atol=1e-12)
    np.testing.assert_allclose(sol.col, [1 / 16, 10 / 16, 5 / 16], atol=1e-12)
    assert sol.value == pytest.approx(0.0, abs=1e-12)


@pytest.mark.heavy
def test_minimax_matches_scipy_on_random_games():
    rng = np.random.default_rng(0)
    for shape in [(2, 2), (3, 3), (5, 5), (2, 5), (5, 3), (1, 4)]:
        games = rng.uniform(-1, 1, (300, *shape))
        games[:100] = rng.integers(-2, 3, (100, *shape))  # degenerate: ties and zeros
        for M in games:
            sol = eq.minimax(M)
            assert sol.value == pytest.approx(_scipy_value(M), abs=1e-9)
            # the strategies certify the value: each guarantees it against every reply
            assert (sol.row @ M).min() >= sol.value - 1e-9
            assert (M @ sol.col).max() <= sol.value + 1e-9


def test_chicken_utilitarian_ce_is_5_25_each():
    ce = eq.correlated(_payoffs("chicken"), "utilitarian")
    np.testing.assert_allclose(ce.values, [5.25, 5.25], atol=1e-8)
    # the known distribution: 1/2 on (swerve, swerve), 1/4 on each asymmetric outcome
    np.testing.assert_allclose(ce.distribution, [[0.5, 0.25], [0.25, 0.0]], atol=1e-8)


def test_correlated_objectives_on_chicken_and_battle_of_the_sexes():
    U = _payoffs("chicken")
    np.testing.assert_allclose(eq.correlated(U, "egalitarian").values, [5.25, 5.25], atol=1e-8)
    rep = eq.correlated(U, "republican")
    assert rep.values.max() == pytest.approx(7.0, abs=1e-8)  # a pure equilibrium of one player's choice
    lib = eq.correlated(U, "libertarian")
    np.testing.assert_allclose(lib.values, [7.0, 7.0], atol=1e-8)
    assert lib.distribution.shape == (2, 2, 2)
    np.testing.assert_allclose(eq.correlated(_payoffs("battle-of-the-sexes"), "egalitarian").values, [2.5, 2.5],
                               atol=1e-8)


def test_correlated_equilibria_satisfy_the_incentive_constraints():
    rng = np.random.default_rng(1)
    for _ in range(50):
        U = rng.uniform(-1, 1, (2, 3, 3))
        for objective in ("utilitarian", "egalitarian"):
            p = eq.correlated(U, objective).distribution
            for a in range(3):
                for b in range(3):
                    assert p[a] @ (U[0][a] - U[0][b]) >= -1e-8
                    assert p[:, a] @ (U[1][:, a] - U[1][:, b]) >= -1e-8


def test_nash_equilibria_of_the_classics():
    def as_set(eqs):
        return sorted((tuple(np.round(e.row, 6)), tuple(np.round(e.col, 6))) for e in eqs)

    assert as_set(eq.nash(_payoffs("prisoners-dilemma"))) == [((0.0, 1.0), (0.0, 1.0))]
    bos = eq.nash(_payoffs("battle-of-the-sexes"))
    assert as_set(bos) == sorted([((1.0, 0.0), (1.0, 0.0)), ((0.0, 1.0), (0.0, 1.0)), ((0.6, 0.4), (0.4, 0.6))])
    mixed = [e for e in bos if 0 < e.row[0] < 1][0]
    np.testing.assert_allclose(mixed.values, [1.2, 1.2], atol=1e-9)
    chicken = eq.nash(_payoffs("chicken"))
    assert len(chicken) == 3
    assert as_set(eq.nash(_payoffs("matching-pennies"))) == [((0.5, 0.5), (0.5, 0.5))]


def test_bad_payoffs_get_one_sentence():
    with pytest.raises(QLearnError, match="payoffs must be"):
        eq.correlated([1, 2, 3])
    with pytest.raises(QLearnError, match="Unknown correlated-equilibrium objective 'utilitarin'"):
        eq.correlated(_payoffs("chicken"), "utilitarin")
    with pytest.raises(QLearnError, match="zero-sum"):
        eq.minimax(_payoffs("chicken"))
    with pytest.raises(QLearnError, match="2-player"):
        eq.nash(np.zeros((3, 2, 2, 2)))
