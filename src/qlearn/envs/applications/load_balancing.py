"""``load-balancing``: routing jobs to two servers with finite buffers (Winston 1977; Hajek 1984),
as a uniformized discrete-time MDP (Lippman 1975).

Jobs arrive as a Poisson stream of rate ``arrival``; server i serves its queue at exponential
rate ``service[i]``; each queue holds at most ``buffer`` jobs, and a job routed to a full queue
is lost at ``drop_cost``. Uniformizing at Λ = arrival + μ1 + μ2, each step is one event: an
arrival with probability arrival/Λ, a service completion at server i with probability μi/Λ (a
non-event when that queue is empty). The state is the two queue lengths (n1, n2); the action
routes the next arrival (0: server 1, 1: server 2) should one come this step; the cost of a
step is n1 + n2 (the jobs in the system, Little's law turns it into waiting time) plus the
drop cost of a lost job, and the reward is its negative, discounted by ``gamma`` (0.99).

Baselines: ``join-shortest-queue`` (ties to the faster server, then to server 1), ``random``
(each server with probability ½) and ``round-robin`` (servers in turn, whatever their queues;
it remembers the last server, so its exact value is computed on the chain augmented by that
memory: ``memory_baseline_values``). With equal service rates join-shortest-queue is optimal
(Winston 1977); with unequal rates the optimum is a switching curve: route to server 1 while
n1 is at most a threshold that grows with n2 (Hajek 1984). See
``docs/applications/load-balancing.md``.
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.applications.base import ApplicationEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError, check_range


def _rate(name: str, value) -> float:
    return float(check_range(name, value, 0.0, low_open=True))


class LoadBalancing(ApplicationEnv):
    """Two-server routing (the module docstring has the model)."""

    action_names = ("to server 1", "to server 2")

    def __init__(self, buffer: int = 10, arrival: float = 1.6, service=(1.0, 1.0), drop_cost: float = 100.0,
                 gamma: float = 0.99):
        B = int(check_range("buffer", buffer, 1, 100, integer=True))
        lam = _rate("arrival", arrival)
        if np.ndim(service) != 1 or len(service) != 2:
            raise QLearnError(f"service must be two rates (mu1, mu2), got {service!r}.")
        mu = (_rate("service[0]", service[0]), _rate("service[1]", service[1]))
        drop = float(check_range("drop_cost", drop_cost, 0.0))
        self.buffer, self.arrival, self.service, self.drop_cost = B, lam, mu, drop
        self.n1 = np.repeat(np.arange(B + 1), B + 1)
        self.n2 = np.tile(np.arange(B + 1), B + 1)
        S = (B + 1) ** 2
        P, R = np.zeros((S, 2, S)), np.zeros((S, 2, S))
        for i in range(S):
            for a in (0, 1):
                for prob, j, cost, _ in self._events(i, a):
                    R[i, a, j] = (R[i, a, j] * P[i, a, j] - cost * prob) / (P[i, a, j] + prob)
                    P[i, a, j] += prob
        self.state_names = tuple(f"({a},{b})" for a, b in zip(self.n1, self.n2))
        mdp = TabularMDP(P, R, initial=np.eye(S)[0], name="load-balancing")
        kwargs = dict(buffer=B, arrival=lam, service=list(mu), drop_cost=drop, gamma=float(gamma))
        super().__init__(mdp, "load-balancing", kwargs, gamma)

    def index(self, n1: int, n2: int) -> int:
        return int(n1) * (self.buffer + 1) + int(n2)

    def _events(self, i: int, route: int):
        """The step's events from state ``i`` routing an arrival to ``route``: (probability, next
        state, cost, an arrival came) — the one model the MDP and round robin's chain are built on."""
        B, total = self.buffer, self.arrival + sum(self.service)
        n = [int(self.n1[i]), int(self.n2[i])]
        hold = float(n[0] + n[1])
        if n[route] < B:
            to = list(n)
            to[route] += 1
            yield self.arrival / total, self.index(*to), hold, True
        else:
            yield self.arrival / total, i, hold + self.drop_cost, True  # lost
        for k in (0, 1):
            out = list(n)
            out[k] = max(out[k] - 1, 0)
            yield self.service[k] / total, self.index(*out), hold, False

    def baselines(self) -> dict[str, np.ndarray]:
        faster = 0 if self.service[0] >= self.service[1] else 1
        jsq = np.where(self.n1 < self.n2, 0, np.where(self.n2 < self.n1, 1, faster)).astype(np.int64)
        return {"join-shortest-queue": jsq, "random": np.full((self.num_states, 2), 0.5)}

    def memory_baseline_values(self, gamma: float) -> dict[str, float]:
        """Round robin's exact value: its policy needs the last server, so it is evaluated on the
        chain of (state, next server) pairs."""
        mdp = self.to_mdp()
        S = self.num_states
        # (state, k): route to server k; the pointer moves to 1 - k only when an arrival comes
        P = np.zeros((2 * S, 2 * S))
        r = np.zeros(2 * S)
        for k in (0, 1):
            for i in range(S):
                for prob, j, cost, arrived in self._events(i, k):
                    P[k * S + i, ((1 - k) if arrived else k) * S + j] += prob
                    r[k * S + i] -= prob * cost
        v = np.linalg.solve(np.eye(2 * S) - gamma * P, r)
        return {"round-robin": float(mdp.initial @ v[:S])}
