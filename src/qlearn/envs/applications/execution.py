"""``optimal-execution``: selling a block of shares over a few periods against market impact and
price risk (Almgren & Chriss 2001), in whole shares.

The trader holds ``shares`` X and must have sold them all after ``periods`` N periods of length
τ = ``horizon``/N. Selling n_k shares in period k (holding x_k after it) costs, in expectation,
the temporary impact ``eta``·n_k²/τ and the permanent impact ``gamma_perm``·n_k·x_k (the later
sales' price falls by ``gamma_perm`` per share sold), and the position x_k carries the price
risk σ²·τ·x_k² (``sigma``); with risk aversion λ ``risk`` the reward of period k is
−(eta·n_k²/τ + gamma_perm·n_k·x_k + λ·σ²·τ·x_k²), so the episode's return is minus Almgren and
Chriss's mean–variance objective E[cost] + λ·Var[cost] (up to the constant ½·gamma_perm·X², and
without their fixed cost ε per share). γ 1.

The state is (period, shares left); the action is the number of shares sold this period, at
most those left, and in the last period exactly those left.

Baselines: ``twap`` (equal sales, X/N a period, the remainder spread over the first periods)
and ``almgren-chriss`` (their closed-form trajectory x_k = X·sinh(κ(T − t_k))/sinh(κT), with
κ from 2(cosh(κτ) − 1)/τ² = λσ²/η̃ and η̃ = η − ½·gamma_perm·τ, rounded to whole shares). With
λ = 0 the trajectory is TWAP; as λ grows it sells sooner.
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.applications.base import ApplicationEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError, check_range


class OptimalExecution(ApplicationEnv):
    """Almgren–Chriss execution in whole shares (the module docstring has the model)."""

    def __init__(self, shares: int = 20, periods: int = 10, horizon: float = 10.0, eta: float = 0.05,
                 gamma_perm: float = 0.01, sigma: float = 0.3, risk: float = 0.1):
        X = int(check_range("shares", shares, 1, 500, integer=True))
        N = int(check_range("periods", periods, 1, 200, integer=True))
        T = float(check_range("horizon", horizon, 0.0, low_open=True))
        eta, gp = check_range("eta", eta, 0.0), check_range("gamma_perm", gamma_perm, 0.0)
        sigma, risk = check_range("sigma", sigma, 0.0), check_range("risk", risk, 0.0)
        tau = T / N
        if eta - 0.5 * gp * tau <= 0:
            raise QLearnError(f"eta must exceed gamma_perm·tau/2 = {0.5 * gp * tau:g} (Almgren & Chriss's η̃ > 0), "
                              f"got eta={eta!r}.")
        self.shares, self.periods, self.tau = X, N, tau
        self.eta, self.gamma_perm, self.sigma, self.risk = float(eta), float(gp), float(sigma), float(risk)
        self.period = np.repeat(np.arange(N + 1), X + 1)  # period k = sales made so far
        self.left = np.tile(np.arange(X + 1), N + 1)
        S, A = (N + 1) * (X + 1), X + 1
        P, R = np.zeros((S, A, S)), np.zeros((S, A, S))
        mask = np.zeros((S, A), bool)
        terminal = self.period == N
        for i in range(S):
            k, x = int(self.period[i]), int(self.left[i])
            if k == N:
                mask[i, 0] = True  # no decision after the last period
                continue
            for n in (range(x + 1) if k < N - 1 else [x]):  # the last period sells what is left
                mask[i, n] = True
                after = x - n
                j = (k + 1) * (X + 1) + after
                P[i, n, j] = 1.0
                R[i, n, j] = -self.period_cost(n, after)
        self.state_names = tuple(f"k{k} x{x}" for k, x in zip(self.period, self.left))
        init = np.zeros(S)
        init[X] = 1.0  # period 0, all shares held
        mdp = TabularMDP(P, R, terminal=terminal, initial=init, action_mask=mask, name="optimal-execution")
        kwargs = dict(shares=X, periods=N, horizon=float(T), eta=float(eta), gamma_perm=float(gp), sigma=float(sigma),
                      risk=float(risk))
        super().__init__(mdp, "optimal-execution", kwargs, 1.0)

    def period_cost(self, sold: float, after: float) -> float:
        """Expected impact cost plus λ × the variance of one period."""
        return (self.eta * sold ** 2 / self.tau + self.gamma_perm * sold * after
                + self.risk * self.sigma ** 2 * self.tau * after ** 2)

    def kappa(self) -> float:
        eta_tilde = self.eta - 0.5 * self.gamma_perm * self.tau
        k2 = self.risk * self.sigma ** 2 / eta_tilde
        return float(np.arccosh(1.0 + 0.5 * k2 * self.tau ** 2) / self.tau)

    def almgren_chriss_holdings(self) -> np.ndarray:
        """Their trajectory x_0..x_N (continuous shares)."""
        t = np.arange(self.periods + 1) * self.tau
        T = self.periods * self.tau
        kappa = self.kappa()
        if kappa * T < 1e-9:
            return self.shares * (1.0 - t / T)
        return self.shares * np.sinh(kappa * (T - t)) / np.sinh(kappa * T)

    def _schedule_policy(self, holdings: np.ndarray) -> np.ndarray:
        """The policy that follows ``holdings`` (whole shares) from the start, and from any other
        state sells toward the same schedule (as much as is left)."""
        target = np.round(holdings).astype(np.int64)
        target[-1] = 0
        k, x = self.period, self.left
        nxt = target[np.minimum(k + 1, self.periods)]
        policy = np.clip(x - nxt, 0, x)
        policy = np.where(k == self.periods - 1, x, policy)
        return np.where(k == self.periods, 0, policy).astype(np.int64)

    def baselines(self) -> dict[str, np.ndarray]:
        X, N = self.shares, self.periods
        sales = np.full(N, X // N) + (np.arange(N) < X % N)
        twap = X - np.concatenate([[0], np.cumsum(sales)])
        return {"twap": self._schedule_policy(twap), "almgren-chriss": self._schedule_policy(self.almgren_chriss_holdings())}

    def holdings_of(self, policy: np.ndarray) -> np.ndarray:
        """The shares held after each period when ``policy`` is followed from the start."""
        x, out = self.shares, [self.shares]
        for k in range(self.periods):
            x -= int(np.asarray(policy)[k * (self.shares + 1) + x])
            out.append(x)
        return np.asarray(out)
