"""Exact solution of small two-player zero-sum matrix games by the simplex method, written once
for NumPy (batched, float64: the planners' oracle) and for JAX (inside the jitted learners).

For the row player's payoff matrix ``M`` (m x n), the game is shifted and scaled to
``M' = (M - min M) / span + 1`` (entries in [1, 2], so the pivots stay well conditioned), and the
column player's linear program is solved by the revised simplex method (each pivot recomputes
the basic solution from the original data, so float32 rounding does not accumulate)::

    maximise  sum(w)   subject to   M' w <= 1,  w >= 0

from the slack basis (feasible at w = 0, so no phase one). At the optimum ``z = sum(w)`` is
``1 / value(M')``; the column player's strategy is ``w / z`` and the row player's is the dual
solution divided by ``z`` (LP duality).

Degenerate games (ties, zeros: most Q tables early in learning) can make the simplex cycle;
the lexicographic ratio test (Dantzig, Orden & Wolfe 1955) rules that out: among the rows with
the smallest ratio, the leaving row is the one whose row of ``B^-1`` divided by the pivot
column is lexicographically smallest, as if the right-hand side were perturbed infinitesimally.
The entering column is the first one with a positive reduced cost (Bland's rule).

Every answer is checked: the strategies bracket the value between ``min_j (x M)_j`` and
``max_i (M y)_i``, and an exact solution's bracket has width 0. Where float32 rounding in a
degenerate game (identical columns, a near-singular basis) breaks the check, the game is solved
again with its entries nudged by a fixed pattern of size ``FALLBACK_NUDGE`` times their span,
and the value is the middle of that solution's bracket in the original game (off by at most
half its width, which the nudge bounds). Should that fail too, the pure security strategies
(maximin row, minimax column) are returned with the middle of their bracket: the result is
always finite.

``solve(M)`` returns ``(x, y, value)``: the row player's maximin strategy, the column player's
minimax strategy and the value of the game to the row player.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np



FALLBACK_NUDGE = 1e-4


def _tolerance(dtype) -> float:
    """Smallest reduced cost and pivot element taken as nonzero (entries of A are in [1, 2])."""
    return 1e-9 if np.dtype(dtype) == np.float64 else 1e-5


class Problem(NamedTuple):
    """``maximise cost·x subject to A x <= b (the last m columns of A are the slacks), x >= 0``,
    with ``b >= 0`` so the slack basis is feasible; ``n`` structural columns."""

    A: Any
    b: Any
    cost: Any
    n: int


def _problem(xp: Any, M):
    """The LP's data: ``A = [M', I]`` (batch, m, n + m), ``b = 1``, the costs (1 on the n
    structural columns), the slack basis, and the shift."""
    lo = xp.min(M, axis=(-2, -1), keepdims=True)
    span = xp.max(M, axis=(-2, -1), keepdims=True) - lo
    span = xp.where(span > 0, span, xp.ones_like(span))
    *batch, m, n = M.shape
    eye = xp.broadcast_to(xp.eye(m, dtype=M.dtype), (*batch, m, m))
    A = xp.concatenate([(M - lo) / span + 1.0, eye], axis=-1)
    basis = xp.broadcast_to(xp.arange(n, n + m), (*batch, m))
    b = xp.ones((*batch, m), M.dtype)
    cost = xp.broadcast_to((xp.arange(n + m) < n).astype(M.dtype), (*batch, n + m))
    return Problem(A, b, cost, n), basis, lo[..., 0, 0], span[..., 0, 0]


def _inverse(xp: Any, B):
    """``B^-1``: NumPy's batched inverse (a pseudo-inverse where a basis is singular), or in
    JAX an unrolled Gauss-Jordan elimination with partial pivoting (m is tiny, and inside the
    engine's scalar loop this is far cheaper than a LAPACK call)."""
    if xp is np:
        try:
            return np.linalg.inv(B)
        except np.linalg.LinAlgError:
            return np.linalg.pinv(B)
    import jax.numpy as jnp

    import jax

    m = B.shape[-1]
    rows = jnp.arange(m)
    G = jnp.concatenate([B, jnp.eye(m, dtype=B.dtype)], axis=-1)

    def eliminate(k, G):
        p = jnp.argmax(jnp.where(rows >= k, jnp.abs(G[:, k]), -1.0))
        row_k, row_p = G[k], G[p]
        G = G.at[p].set(row_k).at[k].set(row_p)
        G = G.at[k].set(G[k] / G[k, k])
        return G - jnp.where(rows[:, None] == k, 0.0, G[:, k][:, None]) * G[k][None, :]

    if m <= 8:  # unrolled: small bases (matrix games) compile to straight-line code
        for k in range(m):
            G = eliminate(k, G)
    else:  # correlated-equilibrium LPs have dozens of rows: a loop keeps the program small
        G = jax.lax.fori_loop(0, m, eliminate, G)
    return G[:, m:]


def _basic(xp: Any, lp: Problem, basis):
    """``B^-1``, the basic solution and the duals of ``basis``, computed afresh from the
    original data (a revised simplex: rounding does not pile up from pivot to pivot)."""
    B = xp.take_along_axis(lp.A, basis[..., None, :], axis=-1)  # (batch, m, m)
    Binv = _inverse(xp, B)
    c_B = xp.take_along_axis(lp.cost, basis, axis=-1)
    x_B = xp.einsum("...ij,...j->...i", Binv, lp.b)
    duals = xp.einsum("...i,...ij->...j", c_B, Binv)
    return Binv, x_B, duals, c_B


def _pivot(xp: Any, lp: Problem, basis, eps: float, dantzig: bool = False):
    """One pivot of every problem that is not optimal yet (``has`` marks those): the entering
    column is the first improving one (Bland's rule) or, with ``dantzig``, the most improving."""
    A = lp.A
    m, total = A.shape[-2], A.shape[-1]
    Binv, x_B, duals, _ = _basic(xp, lp, basis)
    reduced = lp.cost - xp.einsum("...i,...ij->...j", duals, A)
    basic = xp.any(basis[..., :, None] == xp.arange(total), axis=-2)
    cand = (reduced > eps) & ~basic  # basic columns' reduced costs are 0 up to rounding
    has = xp.any(cand, axis=-1)
    # the first improving column, or the one with the largest reduced cost
    j = xp.argmax(xp.where(cand, reduced, -xp.inf), axis=-1) if dantzig else xp.argmax(cand, axis=-1)
    col = xp.einsum("...ij,...j->...i", Binv, xp.take_along_axis(A, j[..., None, None], axis=-1)[..., 0])
    ok = col > eps
    # Lexicographic ratio test: among the rows with the smallest ratio x_B / col, the one
    # whose row of B^-1 / col is lexicographically smallest (no cycling, Dantzig et al. 1955).
    safe = xp.where(ok, col, xp.ones_like(col))
    keep = ok
    for key in [x_B] + [Binv[..., :, k] for k in range(m)]:
        q = xp.where(keep, key / safe, xp.inf)
        keep = keep & (q <= xp.min(q, axis=-1, keepdims=True) + eps)
    r = xp.argmax(keep, axis=-1)
    basis2 = xp.where(xp.arange(m) == r[..., None], j[..., None], basis)
    return xp.where(has[..., None], basis2, basis), has


def _read(xp: Any, lp: Problem, basis, lo, span):
    n = lp.n
    _, x_B, duals, c_B = _basic(xp, lp, basis)
    z = xp.sum(c_B * x_B, axis=-1)
    w = xp.sum(xp.where(basis[..., None] == xp.arange(n), x_B[..., None], 0.0), axis=-2)
    # Exact up to rounding; clipped and renormalised so that float32 strategies sum to 1.
    x = xp.maximum(duals, 0.0)
    y = xp.maximum(w, 0.0)
    x = x / xp.sum(x, axis=-1, keepdims=True)
    y = y / xp.sum(y, axis=-1, keepdims=True)
    return x, y, (1.0 / z - 1.0) * span + lo


def _certified(xp: Any, M, x, y, tol):
    """The value bracket ``[min_j (x M)_j, max_i (M y)_i]`` and whether it is a certificate:
    finite strategies whose bracket is narrower than ``tol`` (an exact solution's has width 0)."""
    lower = xp.min(xp.einsum("...i,...ij->...j", x, M), axis=-1)
    upper = xp.max(xp.einsum("...ij,...j->...i", M, y), axis=-1)
    good = xp.isfinite(lower) & xp.isfinite(upper) & (upper - lower <= tol)
    return lower, upper, good


def _nudge(xp: Any, M):
    """A fixed pattern of size FALLBACK_NUDGE * span that breaks ties and dependent columns."""
    m, n = M.shape[-2], M.shape[-1]
    i, j = xp.arange(m)[:, None], xp.arange(n)[None, :]
    pattern = ((i * 7 + j * 13 + i * j * 5) % 17) / 16.0 - 0.5
    span = xp.max(M, axis=(-2, -1), keepdims=True) - xp.min(M, axis=(-2, -1), keepdims=True)
    return M + FALLBACK_NUDGE * xp.where(span > 0, span, 1.0) * pattern.astype(M.dtype)


def _pure(xp: Any, M):
    """The pure security strategies: the row that maximises its minimum, the column that
    minimises its maximum (the last resort, always finite)."""
    m, n = M.shape[-2], M.shape[-1]
    x = (xp.arange(m) == xp.argmax(xp.min(M, axis=-1), axis=-1)[..., None]).astype(M.dtype)
    y = (xp.arange(n) == xp.argmin(xp.max(M, axis=-2), axis=-1)[..., None]).astype(M.dtype)
    return x, y


def _finite_or_pure(xp: Any, M, x, y):
    ok = xp.all(xp.isfinite(x), axis=-1, keepdims=True) & xp.all(xp.isfinite(y), axis=-1, keepdims=True)
    px, py = _pure(xp, M)
    return xp.where(ok, x, px), xp.where(ok, y, py)


def _cert_tol(M):
    return 1e-9 if M.dtype == np.float64 else 1e-5


def _run_numpy(M, limit: int):
    lp, basis, lo, span = _problem(np, M)
    eps = _tolerance(M.dtype)
    for _ in range(limit):
        basis, has = _pivot(np, lp, basis, eps)
        if not has.any():
            break
    with np.errstate(invalid="ignore", divide="ignore"):
        return _read(np, lp, basis, lo, span)


def solve_numpy(M, max_pivots: int | None = None):
    """``(x, y, value)`` of every game in a ``(..., m, n)`` float64 batch (see the module)."""
    M = np.asarray(M, np.float64)
    limit = max_pivots or 50 * (M.shape[-1] + M.shape[-2])
    x, y, v = _run_numpy(M, limit)
    span = np.max(M, axis=(-2, -1)) - np.min(M, axis=(-2, -1))
    _, _, good = _certified(np, M, x, y, _cert_tol(M) * np.maximum(span, 1.0))
    if not np.all(good):  # rounding in a degenerate game: solve the nudged game, bracket the value
        bad = ~good
        x2, y2, _ = _run_numpy(_nudge(np, M[bad]), limit)
        x2, y2 = _finite_or_pure(np, M[bad], x2, y2)
        lower, upper, _ = _certified(np, M[bad], x2, y2, np.inf)
        x, y, v = x.copy(), y.copy(), np.array(v, copy=True)
        x[bad], y[bad], v[bad] = x2, y2, 0.5 * (lower + upper)
    return x, y, v


def simplex_jax(lp: Problem, basis, eps: float, limit: int, dantzig: bool = False):
    """Pivot one problem from ``basis`` until it is optimal or ``limit`` pivots are spent;
    returns the basis and whether it is optimal."""
    import jax
    import jax.numpy as jnp

    def cond(c):
        return c[1] & (c[2] < limit)

    def body(c):
        basis, _, i = c
        basis, has = _pivot(jnp, lp, basis, eps, dantzig)
        return basis, jnp.any(has), i + 1

    basis, more, _ = jax.lax.while_loop(cond, body, (basis, jnp.bool_(True), jnp.int32(0)))
    return basis, ~more


def simplex_eta_jax(lp: Problem, basis, eps: float, limit: int, refresh: int = 16):
    """The revised simplex of :func:`simplex_jax` (Dantzig's entering column, the lexicographic
    ratio test) for LPs with dozens of rows (the correlated equilibria's), keeping ``B^-1`` in
    the loop and updating it after each pivot by the pivot's elementary (eta) matrix, one rank-one
    update, instead of inverting the new basis afresh (a Gauss-Jordan loop of one step per row).
    Rounding from the updates is bounded by inverting afresh every ``refresh`` pivots and
    whenever the updated inverse finds no improving column: the basis is only called optimal on
    a fresh inverse, so the answer is the one a fresh revised simplex would certify.

    Returns ``(basis, optimal, Binv)``, ``Binv`` fresh when ``optimal``; an improving column with
    no positive entry (an unbounded LP, or rounding) stops the loop, not optimal."""
    import jax
    import jax.numpy as jnp

    A, b, cost = lp.A, lp.b, lp.cost
    m, total = A.shape
    rows, cols = jnp.arange(m), jnp.arange(total)
    zero = 1e-12 if A.dtype == jnp.float64 else 1e-6

    def fresh(basis):
        return _inverse(jnp, A[:, basis])

    def body(c):
        basis, Binv, age, _, i, _ = c
        x_B = Binv @ b
        reduced = cost - (cost[basis] @ Binv) @ A
        basic = jnp.any(basis[:, None] == cols, axis=0)
        cand = (reduced > eps) & ~basic
        has = jnp.any(cand)
        j = jnp.argmax(jnp.where(cand, reduced, -jnp.inf))
        col = Binv @ A[:, j]
        ok = col > eps * jnp.maximum(1.0, jnp.max(jnp.abs(col)))  # relative: B^-1's rounding scales with it
        safe = jnp.where(ok, col, 1.0)
        # Lexicographic ratio test. Its first key, the ratio x_B / col, ties only where it is
        # equal: x_B values within rounding (``zero``) of 0, degenerate rows, count as 0 and tie exactly,
        # other ratios are compared as they are (a tolerance there lets a row with a slightly
        # larger ratio leave, and another row's x_B goes negative by that excess times its col,
        # which ill-conditioned bases make large); the further keys, rows of B^-1 / col, use ``eps``.
        keep = ok
        for k, key in enumerate([jnp.where(x_B <= zero, 0.0, x_B)] + [Binv[:, k] for k in range(m)]):
            q = jnp.where(keep, key / safe, jnp.inf)
            keep = keep & (q <= jnp.min(q) + (0.0 if k == 0 else eps))
        r = jnp.argmax(keep)
        stuck = has & ~jnp.any(ok)
        has = has & ~stuck
        pivot_row = Binv[r] / col[r]
        updated = Binv - jnp.outer(jnp.where(rows == r, col - 1.0, col), pivot_row)
        basis = jnp.where(has, jnp.where(rows == r, j, basis), basis)
        need = jnp.where(has, age + 1 >= refresh, (age > 0) & ~stuck)  # a stale inverse found no improving column
        Binv = jax.lax.cond(need, fresh, lambda _: jnp.where(has, updated, Binv), basis)
        age = jnp.where(need, 0, jnp.where(has, age + 1, age))
        return basis, Binv, age, has | need, i + 1, stuck

    init = (basis, fresh(basis), jnp.int32(0), jnp.bool_(True), jnp.int32(0), jnp.bool_(False))
    basis, Binv, _, more, _, stuck = jax.lax.while_loop(lambda c: c[3] & (c[4] < limit), body, init)
    return basis, ~more & ~stuck, Binv


def _run_jax(M):
    import jax.numpy as jnp

    lp, basis, lo, span = _problem(jnp, M)
    basis, _ = simplex_jax(lp, basis, _tolerance(M.dtype), 50 * (M.shape[-1] + M.shape[-2]))
    return _read(jnp, lp, basis, lo, span)


def solve_jax(M):
    """``(x, y, value)`` of one game in JAX (jit-friendly; the engine calls it per seed)."""
    import jax
    import jax.numpy as jnp

    x, y, _ = _run_jax(M)
    span = jnp.max(M) - jnp.min(M)
    lower, upper, good = _certified(jnp, M, x, y, _cert_tol(M) * jnp.maximum(span, 1.0))
    v = 0.5 * (lower + upper)  # the value the strategies certify (the LP's own z can disagree)

    def fallback(_):
        x2, y2, _ = _run_jax(_nudge(jnp, M))
        x2, y2 = _finite_or_pure(jnp, M, x2, y2)
        lower, upper, _ = _certified(jnp, M, x2, y2, jnp.inf)
        return x2, y2, 0.5 * (lower + upper)

    return jax.lax.cond(good, lambda _: (x, y, v), fallback, None)
