"""The exact answer for linear dynamics and quadratic costs: the discounted linear–quadratic
regulator (Bertsekas, *Dynamic Programming and Optimal Control* I, §4.1).

For x' = Ax + Bu and the per-step cost x'Qx + u'Ru discounted by γ, the optimal cost-to-go is
x'Px with P the solution of the discounted Riccati equation

    P = Q + γA'PA − γ²A'PB (R + γB'PB)⁻¹ B'PA,

the optimal action is u* = −Kx with K = γ(R + γB'PB)⁻¹B'PA, and (rewards being negated costs)

    V*(x) = −x'Px,   Q*(x, u) = −(x'Qx + u'Ru + γ(Ax + Bu)'P(Ax + Bu)),

which is quadratic in u with Hessian −2(R + γB'PB): in NAF's form V − ½(u − μ)'P_NAF(u − μ) the
optimum has μ = −Kx and P_NAF = 2(R + γB'PB). The discounted problem is the undiscounted one of
(√γA, √γB), solved by ``scipy.linalg.solve_discrete_are``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from qlearn.errors import QLearnError


@dataclass(frozen=True, eq=False)
class LQRSolution:
    """``P`` (n, n): V*(x) = −x'Px; ``K`` (m, n): u* = −Kx; ``naf_p`` (m, m): the action Hessian's
    negative, 2(R + γB'PB); ``value``: V* averaged over the env's start distribution; ``gamma``."""

    P: np.ndarray
    K: np.ndarray
    naf_p: np.ndarray
    value: float
    gamma: float
    A: np.ndarray
    B: np.ndarray
    Q: np.ndarray
    R: np.ndarray

    def v(self, x) -> np.ndarray:
        x = np.asarray(x, np.float64)
        return -np.einsum("...i,ij,...j->...", x, self.P, x)

    def q(self, x, u) -> np.ndarray:
        x, u = np.asarray(x, np.float64), np.asarray(u, np.float64)
        nxt = x @ self.A.T + u @ self.B.T
        return -(np.einsum("...i,ij,...j->...", x, self.Q, x) + np.einsum("...i,ij,...j->...", u, self.R, u)
                 + self.gamma * np.einsum("...i,ij,...j->...", nxt, self.P, nxt))

    def action(self, x) -> np.ndarray:
        return -np.asarray(x, np.float64) @ self.K.T


def solve_lqr(A, B, Q, R, gamma: float, start_second_moment=None) -> LQRSolution:
    """The discounted LQR's P, K and NAF form (the module docstring); ``start_second_moment``
    E[x0 x0'] gives ``value`` = −tr(P E[x0 x0'])."""
    from scipy.linalg import solve_discrete_are

    A, B, Q, R = (np.atleast_2d(np.asarray(m, np.float64)) for m in (A, B, Q, R))
    if not 0.0 < gamma <= 1.0:
        raise QLearnError(f"gamma must be in (0, 1] for the LQR, got {gamma!r}.")
    g = float(gamma)
    try:
        P = solve_discrete_are(np.sqrt(g) * A, np.sqrt(g) * B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as e:
        raise QLearnError(f"the Riccati equation has no stabilising solution for these matrices ({e}).") from None
    P = (P + P.T) / 2
    H = R + g * B.T @ P @ B
    K = g * np.linalg.solve(H, B.T @ P @ A)
    m2 = np.zeros_like(P) if start_second_moment is None else np.asarray(start_second_moment, np.float64)
    return LQRSolution(P=P, K=K, naf_p=2 * H, value=float(-np.trace(P @ m2)), gamma=g, A=A, B=B, Q=Q, R=R)
