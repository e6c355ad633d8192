"""Correlated-Q: the JAX correlated-equilibrium LP against scipy's, an update replayed by hand,
chicken's utilitarian equilibrium, and the minimax values in a zero-sum Markov game."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.core.correlated import ce_constraints, solve_ce_jax
from qlearn.envs.games import MarkovGame
from qlearn.planning.equilibria import correlated


@pytest.mark.parametrize("shape", [(2, 2), (3, 4), pytest.param((4, 4), marks=pytest.mark.slow),
                                   pytest.param((5, 5), marks=pytest.mark.slow)])
def test_ce_lp_matches_scipy(shape):
    """Utilitarian welfare equal to HiGHS's to 1e-4 and the answer a correlated equilibrium, on
    random games with continuous and with tied integer payoffs (degenerate LPs)."""
    rng = np.random.default_rng(sum(shape))
    games = [rng.normal(size=(2, *shape)) for _ in range(12)] + [rng.integers(-2, 3, size=(2, *shape)).astype(float)
                                                              for _ in range(12)]
    U = jnp.asarray(np.stack(games), jnp.float32)
    p, values, ok = jax.jit(lambda U: jax.lax.map(lambda u: solve_ce_jax(u[0], u[1]), U))(U)
    assert bool(np.all(ok))
    for g, pk, vk in zip(games, np.asarray(p, np.float64), np.asarray(values, np.float64)):
        ref = correlated(g, "utilitarian")
        assert vk.sum() == pytest.approx(ref.values.sum(), abs=1e-4)
        lo, span = g.min(), max(g.max() - g.min(), 1e-12)
        G = np.asarray(ce_constraints(jnp.asarray((g[0] - lo) / span), jnp.asarray((g[1] - lo) / span)))
        assert (G @ pk.ravel()).max() <= 1e-4 and pk.sum() == pytest.approx(1.0, abs=1e-5) and pk.min() >= 0


def test_ce_lp_first_solve_rarely_needs_its_fallback():
    """The simplex's own answer passes the check on all but a few of 500 random 5 x 5 games (half
    with tied integer payoffs) for every objective's LP: 4 of 2,000 solves. (With an absolute
    tolerance on the ratio test's first key and on pivot elements it was 74 of 2,000: a row with a
    slightly larger ratio could leave, or a pivot that is zero in exact arithmetic be taken.)"""
    from qlearn.core.correlated import CHECK_TOL, _solve

    rng = np.random.default_rng(2026)
    games = [rng.normal(size=(2, 5, 5)) for _ in range(250)] + [rng.integers(-2, 3, size=(2, 5, 5)).astype(float)
                                                               for _ in range(250)]
    U = jnp.asarray(np.stack(games), jnp.float32)
    fails = 0
    for weights in [(0.5, 0.5), (1.0, 0.0), (0.0, 1.0), None]:
        _, ok = jax.jit(lambda U: jax.lax.map(lambda u: _solve(u[0], u[1], CHECK_TOL, weights), U))(U)
        fails += int((~np.asarray(ok)).sum())
    assert fails <= 8


def test_eta_updates_reach_the_fresh_inverse_optimum():
    """The simplex that updates B^-1 by eta matrices (refreshing every 16 pivots) ends at an
    optimum of the same value as the one that inverts every basis afresh (refresh 1)."""
    from qlearn.core.zero_sum import Problem, simplex_eta_jax

    rng = np.random.default_rng(5)
    m, n = 12, 20
    A = np.concatenate([rng.uniform(0.1, 1.0, (m, n)), np.eye(m)], axis=1)
    cost = np.concatenate([rng.uniform(0.0, 1.0, n), np.zeros(m)])
    lp = Problem(jnp.asarray(A, jnp.float32), jnp.ones(m, jnp.float32), jnp.asarray(cost, jnp.float32), n)
    values = []
    for refresh in (1, 16):
        basis, optimal, Binv = simplex_eta_jax(lp, jnp.arange(n, n + m), 1e-5, 500, refresh)
        assert bool(optimal)
        values.append(float(jnp.asarray(cost)[basis] @ (Binv @ lp.b)))
    from scipy.optimize import linprog

    ref = -linprog(-cost[:n], A_ub=A[:, :n], b_ub=np.ones(m), method="highs").fun
    np.testing.assert_allclose(values, [ref, ref], rtol=1e-5)


@pytest.mark.heavy
def test_ce_q_on_greenwald_soccer_rarely_keeps_a_stale_equilibrium():
    """10,000 uCE-Q updates from random play on Greenwald & Hall's soccer: at most 0.1 % of the
    equilibrium solves fall back to the state's previous one (none here; 93 before the
    ratio-test fix, and 547 of 20,000)."""
    run = ql.train("greenwald-soccer", algo="ce-q", steps=10_000, seeds=1, epsilon=1.0, gamma=0.9, alpha=0.5)
    assert int(np.asarray(run.tables["ce_fallbacks"]).sum()) <= 10


def test_ce_q_replayed_by_hand():
    rng = np.random.default_rng(7)
    S, A, B = 3, 2, 2
    g = MarkovGame(rng.dirichlet(np.ones(S), (S, A, B)), rng.uniform(-1, 1, (2, S, A, B)), initial=np.ones(S) / S)
    run = ql.train(g, algo="ce-q", steps=400, seeds=1, alpha=0.3, gamma=0.9, record_transitions=True)
    tr = {k: v[0] for k, v in run.transitions.items()}
    Q, V = np.zeros((2, S, A, B)), np.zeros((2, S))
    for s, a, r, s2, term in zip(tr["obs"], tr["action"], tr["reward"], tr["next_obs"], tr["terminated"]):
        a0, a1 = divmod(int(a), B)
        for i in range(2):
            Q[i, s, a0, a1] += 0.3 * (r[i] + 0.9 * (1 - term) * V[i, s2] - Q[i, s, a0, a1])
        V[:, s] = correlated(Q[:, s], "utilitarian").values
    np.testing.assert_allclose(run.tables["q0"][0], Q[0], atol=1e-3)
    np.testing.assert_allclose(run.tables["q1"][0], Q[1], atol=1e-3)
    np.testing.assert_allclose(run.tables["v0"][0], V[0], atol=1e-3)
    assert int(run.tables["ce_fallbacks"][0]) == 0
    assert np.abs(V).min() > 0.05  # not vacuous


def test_ce_q_finds_chickens_utilitarian_equilibrium():
    """Chicken (6,6 / 2,7 / 7,2 / 0,0): the utilitarian CE puts 1/2 on (swerve, swerve) and 1/4 on
    each of the others, worth 5.25 to each driver, more than either mixed Nash equilibrium's 14/3."""
    run = ql.train("chicken", algo="ce-q", steps=4000, seeds=2, alpha="poly:1", epsilon=0.2)
    np.testing.assert_allclose(run.tables["v0"][:, 0], 5.25, atol=1e-4)
    np.testing.assert_allclose(run.tables["v1"][:, 0], 5.25, atol=1e-4)
    np.testing.assert_allclose(run.tables["ce"][:, 0], [[0.5, 0.25, 0.25, 0.0]] * 2, atol=1e-4)
    np.testing.assert_allclose(run.policy(agent=0)[:, 0], [[0.75, 0.25]] * 2, atol=1e-4)
    summary, lines = run.summary_extra()  # what qlearn train prints: it says the policies are marginals
    assert summary["policies_are_marginals"] and "correlated joint distribution" in lines[-1]
    # the marginals (3/4, 1/4) played independently are not an equilibrium: a driver gains by deviating
    assert np.all(np.asarray(summary["exploitability"]) > 0.1)


def test_ce_q_values_are_the_minimax_values_in_a_zero_sum_game():
    """In a zero-sum game every correlated equilibrium pays each player the minimax value, so
    CE-Q's values converge to Shapley's (here within 0.1 after 60k steps, 1/n step sizes)."""
    rng = np.random.default_rng(3)
    S, A = 3, 2
    r = rng.uniform(-1, 1, (S, A, A))
    g = MarkovGame(rng.dirichlet(np.ones(S), (S, A, A)), np.stack([r, -r]), initial=np.ones(S) / S)
    v_star = ql.solve(g, gamma=0.8).v  # Shapley value iteration
    run = ql.train(g, algo="ce-q", steps=60_000, seeds=2, alpha="poly:0.6", epsilon=0.3, gamma=0.8)
    v = np.asarray(run.tables["v0"])
    np.testing.assert_allclose(v, np.broadcast_to(v_star[0], v.shape), atol=0.1)
    np.testing.assert_allclose(np.asarray(run.tables["v1"]), -v, atol=1e-4)


@pytest.mark.heavy
def test_correlated_value_iteration_and_ce_q_agree_on_grid_game_1():
    """The model's CE fixed point of grid game 1 (γ = 0.99) is 100γ³ for both agents from the
    start, and CE-Q (20k steps, 4 seeds) learns exactly that, with fewer than 1 % of its
    equilibrium solves falling back to the previous one."""
    from qlearn.planning.correlated_vi import correlated_value_iteration

    game = ql.make("grid-game-1")
    sol = correlated_value_iteration(game, gamma=0.99)
    np.testing.assert_allclose(sol.value, 100 * 0.99**3, rtol=1e-9)
    run = ql.train("grid-game-1", algo="ce-q", steps=20_000, seeds=4, alpha=0.5, gamma=0.99, epsilon=0.3)
    start = int(np.argmax(game.initial))
    for i in range(2):
        np.testing.assert_allclose(np.asarray(run.tables[f"v{i}"])[:, start], sol.v[i, start], atol=1e-3)
    assert np.all(np.asarray(run.tables["ce_fallbacks"]) < 0.01 * 20_000)


def test_correlated_value_iteration_refuses_what_it_cannot_do():
    from qlearn.errors import QLearnError
    from qlearn.planning.correlated_vi import correlated_value_iteration

    with pytest.raises(QLearnError, match="gamma must be below 1"):
        correlated_value_iteration(ql.make("grid-game-1"), gamma=1.0)
    with pytest.raises(QLearnError, match="Unknown correlated-equilibrium objective 'fair'"):
        correlated_value_iteration(ql.make("grid-game-1"), objective="fair")
    # On a zero-sum game every correlated equilibrium pays the minimax values: Shapley's.
    sol = correlated_value_iteration(ql.make("matching-pennies"), gamma=0.9)
    np.testing.assert_allclose(sol.value, ql.solve("matching-pennies", gamma=0.9).value, atol=1e-9)


@pytest.mark.parametrize("objective", ["egalitarian", "republican", "libertarian"])
def test_ce_q_objectives_on_chicken_reach_their_equilibrium_values(objective):
    """Each objective's values on chicken (HiGHS on the payoffs), learnt in the jitted engine; the
    objectives disagree (republican favours one driver), so a solve on the wrong one fails."""
    U = np.asarray(ql.make("chicken").mean_rewards)[:, 0]
    ref = correlated(U, objective)
    run = ql.train("chicken", algo="ce-q", steps=4000, seeds=2, alpha="poly:1", epsilon=0.2, objective=objective)
    np.testing.assert_allclose(run.tables["v0"][:, 0], ref.values[0], atol=1e-4)
    np.testing.assert_allclose(run.tables["v1"][:, 0], ref.values[1], atol=1e-4)
    assert int(run.tables["ce_fallbacks"].max()) == 0
    if objective == "libertarian":  # the agents act on the product of their own equilibria's marginals
        joint = np.outer(ref.distribution[0].sum(1), ref.distribution[1].sum(0)).ravel()
        np.testing.assert_allclose(run.tables["ce"][:, 0], [joint] * 2, atol=1e-4)
    else:
        np.testing.assert_allclose(run.tables["ce"][:, 0].reshape(2, 2, 2) @ np.ones(2), [ref.distribution.sum(1)] * 2,
                                   atol=1e-4)


def test_ce_objectives_in_jax_match_highs_on_random_games():
    rng = np.random.default_rng(11)
    games = [rng.normal(size=(2, 3, 3)) for _ in range(10)] + [rng.integers(-2, 3, size=(2, 3, 3)).astype(float)
                                                             for _ in range(10)]
    U = jnp.asarray(np.stack(games), jnp.float32)
    pick = {"utilitarian": np.sum, "egalitarian": np.min, "republican": np.max, "libertarian": lambda v: v}
    for objective, f in pick.items():
        p, values, ok = jax.jit(lambda U: jax.lax.map(lambda u: solve_ce_jax(u[0], u[1], objective), U))(U)
        assert bool(np.all(ok))
        for g, v in zip(games, np.asarray(values, np.float64)):
            np.testing.assert_allclose(f(v), f(correlated(g, objective).values), atol=1e-4)


def test_correlated_value_iteration_takes_every_objective():
    """Chicken as a one-state game: each objective's fixed point is the stage game's equilibrium
    values (libertarian: each driver's own best). (On grid game 1 the egalitarian and libertarian
    iterations do not settle within 2,000 sweeps: the selection cycles, a sentence says so.)"""
    from qlearn.planning.correlated_vi import correlated_value_iteration

    game = ql.make("chicken")
    for objective in ("utilitarian", "egalitarian", "republican", "libertarian"):
        sol = correlated_value_iteration(game, gamma=0.9, objective=objective)
        np.testing.assert_allclose(sol.value, correlated(np.asarray(game.mean_rewards)[:, 0], objective).values,
                                   atol=1e-8)


def test_a_bad_objective_is_one_sentence():
    from qlearn.errors import QLearnError

    with pytest.raises(QLearnError, match="objective"):
        ql.train("chicken", algo="ce-q", steps=10, objective="monarchist", seeds=1)


def test_eta_simplex_stops_not_optimal_on_an_unbounded_lp():
    """max x_0 with x_0 − x_1 ≤ 1: x_0 enters, then x_1 improves with no positive column entry;
    the loop stops and says the LP was not solved (no pivot on a non-positive element)."""
    from qlearn.core.zero_sum import Problem, simplex_eta_jax

    A = jnp.asarray([[1.0, -1.0, 1.0]], jnp.float32)
    lp = Problem(A, jnp.ones(1, jnp.float32), jnp.asarray([1.0, 1.0, 0.0], jnp.float32), 2)
    basis, optimal, _ = simplex_eta_jax(lp, jnp.asarray([2]), 1e-5, 50)
    assert not bool(optimal) and int(basis[0]) == 0
