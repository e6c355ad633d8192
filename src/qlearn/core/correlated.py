"""Correlated equilibria of a two-player bimatrix game chosen by Greenwald & Hall's objectives,
in JAX (CE-Q's solve).

A correlated equilibrium (Aumann 1974) is a distribution p over joint actions under which no
player gains by deviating from its recommended action: for player 1 and actions a ≠ a',
Σ_b p(a, b) [U1(a', b) − U1(a, b)] ≤ 0, and likewise for player 2. Greenwald & Hall (2003)
select one by an objective (``OBJECTIVES``):

- ``utilitarian`` (uCE-Q): maximise U1·p + U2·p;
- ``egalitarian`` (eCE-Q): maximise min(U1·p, U2·p);
- ``republican`` (rCE-Q): maximise max(U1·p, U2·p) — the better of the two one-player optima
  (ties: player 1's);
- ``libertarian`` (lCE-Q): each player i its own equilibrium p_i maximising U_i·p_i, valued at
  U_i·p_i. That is one distribution per player, not one joint; the joint this module returns
  is the product of player 1's marginal of p_1 and player 2's of p_2 (each plays its own
  recommendation's marginal), while the values are the players' own U_i·p_i.

Each is a linear program for the revised simplex of ``qlearn.core.zero_sum``
(:func:`~qlearn.core.zero_sum.simplex_eta_jax`: ``max c·x, A x ≤ b, x ≥ 0`` from the slack basis,
B^-1 updated by eta matrices and inverted afresh every ``REFRESH`` pivots and before optimality
is declared; 2.5–3.7× faster per solve than inverting every basis, the answers as accurate:
``benchmarks/ce_lp_speed.py``):

- the payoffs are shifted and scaled to [0, 1] (one shift and scale for both players, so the
  constraints keep their meaning);
- the rationality rows have right-hand side 0 and the row ``Σ p ≤ 1`` right-hand side 1, so the
  slack basis (p = 0) is feasible and no phase one is needed;
- a linear objective is ``c = w1 U1' + w2 U2' + 1`` > 0 (w = (½, ½) utilitarian, a unit vector for
  one player): the feasible set is a cone cut by Σ p ≤ 1, so any optimum has Σ p = 1, where c·p
  is the objective plus 1;
- the egalitarian one adds a variable t ≥ 0 and the rows t ≤ (U1' + 1)·p, t ≤ (U2' + 1)·p, and
  maximises t: both bounds grow with Σ p, so again Σ p = 1 at the optimum, where t is the
  smaller value plus 1.

Every answer is checked (p ≥ 0 sums to 1, every rationality row ≤ a tolerance, the simplex ended
optimal); :func:`solve_ce_jax` says whether the check passed, and the learner keeps its previous
equilibrium where it did not (and counts how often: ``tables["ce_fallbacks"]``).
"""

from __future__ import annotations

import itertools

import numpy as np

from qlearn.core.zero_sum import Problem, simplex_eta_jax

CHECK_TOL = 1e-4  # on the [0, 1]-scaled payoffs, in float32
PIVOT_TOL = 1e-4  # smallest reduced cost taken as nonzero, and smallest pivot element relative to
# the pivot column's largest (absolute 1e-5, then 1e-4, let f32 rounding pick pivots that are 0 in
# exact arithmetic: singular bases)
NUDGE = 1e-3  # the fallback's perturbation, times the payoffs' span
NUDGE_TOL = 5e-3  # how far from a correlated equilibrium of the original game the fallback may be
REFRESH = 16  # pivots between fresh inverses of the basis (uCE per solve on random Gaussian 5 x 5
# games, one run beside other work: 8 → 0.35 ms, 16 → 0.30, 32 → 0.55, drift then costing extra
# pivots; 1, every basis inverted afresh, 0.94)
OBJECTIVES = ("utilitarian", "egalitarian", "republican", "libertarian")


def _rows(m: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Index arrays of the rationality rows: (player, recommended, deviation) pairs."""
    p1 = np.array(list(itertools.permutations(range(m), 2)), np.int32).reshape(-1, 2)
    p2 = np.array(list(itertools.permutations(range(n), 2)), np.int32).reshape(-1, 2)
    return p1[:, 0], p1[:, 1], p2[:, 0], p2[:, 1]


def ce_constraints(V1, V2):
    """(rows, m·n) rationality rows G with G p ≤ 0 (JAX or NumPy arrays)."""
    import jax.numpy as jnp

    m, n = V1.shape
    a, a2, b, b2 = _rows(m, n)
    r1 = V1[a2, :] - V1[a, :]  # (m(m−1), n): deviating from a to a' against each b
    G1 = jnp.zeros((len(a), m, n), V1.dtype).at[jnp.arange(len(a)), a, :].set(r1)
    r2 = (V2[:, b2] - V2[:, b]).T  # (n(n−1), m)
    G2 = jnp.zeros((len(b), m, n), V1.dtype).at[jnp.arange(len(b)), :, b].set(r2)
    return jnp.concatenate([G1, G2]).reshape(-1, m * n)


def solve_ce_jax(U1, U2, objective: str = "utilitarian", refresh: int = REFRESH):
    """``(p (m, n), values (2,), ok)``: the correlated equilibrium of (U1, U2) that ``objective``
    selects (see the module docstring; for ``libertarian`` the product of the players' marginals
    of their own equilibria), each player's expected payoff (its own equilibrium's, for
    ``libertarian``), and whether the answer passed the check. ``refresh``: pivots between fresh
    inverses of the basis (1: every basis inverted afresh)."""
    import jax.numpy as jnp

    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    if objective == "utilitarian":
        return _checked_solve(U1, U2, (0.5, 0.5), refresh)
    if objective == "egalitarian":
        return _checked_solve(U1, U2, None, refresh)
    p1, v1, ok1 = _checked_solve(U1, U2, (1.0, 0.0), refresh)
    p2, v2, ok2 = _checked_solve(U1, U2, (0.0, 1.0), refresh)
    if objective == "republican":  # the better one-player optimum among those that passed the check
        first = ok1 & (~ok2 | (v1[0] >= v2[1]))
        return jnp.where(first, p1, p2), jnp.where(first, v1, v2), ok1 | ok2
    joint = jnp.sum(p1, axis=1)[:, None] * jnp.sum(p2, axis=0)[None, :]
    return joint, jnp.stack([v1[0], v2[1]]), ok1 & ok2


def _checked_solve(U1, U2, weights, refresh: int = REFRESH):
    """One objective's solve (``weights`` (w1, w2), or None: egalitarian) with its check. Where the
    first solve fails its check (float32 rounding in an ill-conditioned basis: 4 of 2,000 solves
    of random 5 x 5 games, over the four objectives' LPs), the game is solved again with its payoffs nudged by a fixed
    pattern of ``NUDGE`` times their span, and that answer is kept if it is a correlated
    equilibrium of the original game to within ``NUDGE_TOL``."""
    import jax
    import jax.numpy as jnp

    m, n = U1.shape
    i, j = jnp.arange(m)[:, None], jnp.arange(n)[None, :]
    pattern = (((i * 7 + j * 13 + i * j * 5) % 17) / 16.0 - 0.5).astype(U1.dtype)
    span = jnp.maximum(jnp.max(U1), jnp.max(U2)) - jnp.minimum(jnp.min(U1), jnp.min(U2))
    step = NUDGE * jnp.where(span > 0, span, 1.0) * pattern

    def attempt(carry):
        k, _, _, _ = carry  # 0: the game itself; 1: the nudged game (one copy of the simplex)
        p, ok = _solve(U1 + k * step, U2 - k * step[::-1, ::-1], CHECK_TOL, weights, refresh)
        ok = jnp.where(k == 0, ok, _is_ce(p, U1, U2, NUDGE_TOL))
        return k + 1, p, jnp.stack([jnp.sum(p * U1), jnp.sum(p * U2)]), ok

    init = (jnp.asarray(0, U1.dtype), jnp.zeros((m, n), U1.dtype), jnp.zeros((2,), U1.dtype), jnp.bool_(False))
    _, p, values, ok = jax.lax.while_loop(lambda c: (~c[3]) & (c[0] < 2), attempt, init)
    return p, values, ok


def _is_ce(p, U1, U2, tol):
    """Whether ``p`` is a correlated equilibrium of (U1, U2) to within ``tol`` of the payoffs' span."""
    import jax.numpy as jnp

    lo = jnp.minimum(jnp.min(U1), jnp.min(U2))
    span = jnp.maximum(jnp.max(U1), jnp.max(U2)) - lo
    span = jnp.where(span > 0, span, 1.0)
    G = ce_constraints((U1 - lo) / span, (U2 - lo) / span)
    flat = p.reshape(-1)
    return jnp.all(jnp.isfinite(flat)) & (jnp.abs(jnp.sum(flat) - 1.0) <= tol) & (jnp.max(G @ flat) <= tol)


def _solve(U1, U2, tol, weights, refresh: int = REFRESH):
    import jax.numpy as jnp

    m, n = U1.shape
    lo = jnp.minimum(jnp.min(U1), jnp.min(U2))
    span = jnp.maximum(jnp.max(U1), jnp.max(U2)) - lo
    span = jnp.where(span > 0, span, 1.0)
    V1, V2 = (U1 - lo) / span, (U2 - lo) / span
    G = ce_constraints(V1, V2)
    J = m * n
    ones = jnp.ones((1, J), G.dtype)
    if weights is None:  # egalitarian: max t, t ≤ (V_i + 1)·p (the module docstring)
        bounds = -jnp.stack([V1.reshape(-1), V2.reshape(-1)]) - 1.0
        rows_p = jnp.concatenate([G, ones, bounds])  # (rows, J)
        t_col = jnp.zeros((rows_p.shape[0], 1), G.dtype).at[-2:].set(1.0)
        rows = rows_p.shape[0]
        A = jnp.concatenate([rows_p, t_col, jnp.eye(rows, dtype=G.dtype)], axis=1)
        cost = jnp.zeros((J + 1 + rows,), G.dtype).at[J].set(1.0)
        n_vars = J + 1
    else:
        rows = G.shape[0] + 1
        A = jnp.concatenate([jnp.concatenate([G, ones]), jnp.eye(rows, dtype=G.dtype)], axis=1)
        objective = weights[0] * V1 + weights[1] * V2
        cost = jnp.concatenate([objective.reshape(-1) + 1.0, jnp.zeros((rows,), G.dtype)])
        n_vars = J
    b = jnp.zeros((rows,), G.dtype).at[G.shape[0]].set(1.0)
    lp = Problem(A, b, cost, n_vars)
    basis = jnp.arange(n_vars, n_vars + rows)
    basis, optimal, Binv = simplex_eta_jax(lp, basis, PIVOT_TOL, 50 * (n_vars + rows), refresh)
    x_B = Binv @ b
    p = jnp.sum(jnp.where(basis[:, None] == jnp.arange(J), x_B[:, None], 0.0), axis=0)
    total = jnp.sum(p)
    ok = optimal & jnp.all(jnp.isfinite(p)) & (jnp.min(p) >= -tol) & (jnp.abs(total - 1.0) <= tol)
    p = jnp.maximum(p, 0.0)
    p = p / jnp.where(jnp.sum(p) > 0, jnp.sum(p), 1.0)
    ok = ok & (jnp.max(G @ p) <= tol)
    return p.reshape(m, n), ok
