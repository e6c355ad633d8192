"""Exact solutions of Markov games and exact evaluation of learned policies in them.

- :func:`shapley`: Shapley's (1953) value iteration for two-player zero-sum games,
  ``V(s) = val[ r(s, ., .) + gamma * sum_s' C(s, ., ., s') V(s') ]`` with ``val`` the matrix
  game's minimax value (``qlearn.core.zero_sum``) and ``C`` the continuation mass (terminating
  transitions do not bootstrap). It converges at rate gamma (a contraction).
- :func:`policy_values`: the exact values of every agent under fixed (mixed) policies.
- :func:`best_response`: the exact value of agent j's best response to the other agents'
  fixed policies (an MDP for j, solved by value iteration).
- :func:`exploitability`: for zero-sum games, how much each learned policy loses against its
  best response compared with the game value; for general-sum games, each agent's gain from
  deviating (NashConv's terms).

Policies are ``(S, A_i)`` probabilities per agent, or ``(seeds, S, A_i)`` for many at once.
"""

from __future__ import annotations

import string
from typing import Any, NamedTuple

import numpy as np

from qlearn.core.zero_sum import solve_numpy
from qlearn.errors import QLearnError
from qlearn.planning._common import check_gamma, discount_of

_TOL = 1e-10


class GameSolution(NamedTuple):
    q: np.ndarray  # (n, S, A_1, ..., A_n): each agent's action values of the joint actions
    v: np.ndarray  # (n, S) state values
    policies: tuple[np.ndarray, ...]  # per agent (S, A_i): an equilibrium strategy in each state
    value: np.ndarray  # (n,) expected value from the start distribution
    gamma: float
    iterations: int


def as_game(env: Any):
    to_game = getattr(env, "to_game", None)
    if to_game is None:
        raise QLearnError(f"this needs a Markov game (e.g. qlearn.make('littman-soccer')), got {type(env).__name__}.")
    return to_game()


def _sweep_limit(gamma: float, tol: float, scale: float = 1.0) -> int:
    """Sweeps a gamma-contraction needs to bring a change of ``scale / (1 - gamma)`` under the
    stopping threshold ``tol * (1 - gamma) / (2 gamma)`` (with room to spare)."""
    threshold = tol * (1 - gamma) ** 2 / (2 * gamma * max(scale, 1e-12))
    return int(np.ceil(np.log(threshold) / np.log(gamma))) + 50


def shapley(game: Any, gamma: float | None = None, tol: float = 1e-10, max_iterations: int | None = None) -> GameSolution:
    """Minimax values and strategies of a two-player zero-sum Markov game (see the module)."""
    game = as_game(game)
    if not game.zero_sum:
        raise QLearnError(f"game '{game.name}' is not two-player zero-sum; Shapley value iteration needs one.")
    gamma = discount_of(game, gamma)
    if gamma >= 1.0:
        raise QLearnError("gamma must be below 1 for Shapley value iteration on a game, got 1.0.")
    r = game.mean_rewards[0]  # (S, A, B)
    C = game.continue_prob  # (S, A, B, S)
    live = ~game.terminal
    V = np.zeros(game.num_states)
    limit = max_iterations or _sweep_limit(gamma, tol, float(np.max(np.abs(r), initial=1.0)))
    for it in range(1, limit + 1):
        Q = r + gamma * C @ V
        x, y, val = solve_numpy(Q[live])
        V_new = np.zeros_like(V)
        V_new[live] = val
        delta = np.max(np.abs(V_new - V))
        V = V_new
        if delta <= tol * (1 - gamma) / (2 * gamma):
            break
    else:
        raise QLearnError(f"Shapley value iteration did not converge in {limit} sweeps (last change {delta:.3g}).")
    Q = r + gamma * C @ V
    S, (A, B) = game.num_states, game.num_actions
    px, py = np.full((S, A), 1.0 / A), np.full((S, B), 1.0 / B)
    px[live], py[live] = x, y
    value = float(game.initial @ V)
    return GameSolution(np.stack([Q, -Q]), np.stack([V, -V]), (px, py), np.array([value, -value]), gamma, it)


def _policies(game, policies) -> tuple[list[np.ndarray], tuple[int, ...]]:
    """Check ``policies`` (one (seeds?, S, A_i) array per agent); return them with a common batch."""
    if len(policies) != game.n_agents:
        raise QLearnError(f"give one policy per agent ({game.n_agents}), got {len(policies)}.")
    out, batch = [], None
    for i, p in enumerate(policies):
        p = np.asarray(p, np.float64)
        want = (game.num_states, game.num_actions[i])
        if p.shape[-2:] != want or p.ndim > 3:
            raise QLearnError(f"policy of agent {i} must have shape (S, A_{i}) = {want} or (seeds, {want[0]}, "
                              f"{want[1]}), got {p.shape}.")
        if np.any(p < -1e-6) or not np.allclose(p.sum(-1), 1.0, atol=1e-5):
            raise QLearnError(f"policy of agent {i} must hold probability distributions over its actions.")
        p = np.clip(p, 0.0, None)
        p = p / p.sum(-1, keepdims=True)
        out.append(p if p.ndim == 3 else p[None])
        batch = max(batch or 1, out[-1].shape[0])
    return [np.broadcast_to(p, (batch, *p.shape[1:])) for p in out], (batch,)


def _mix(game, arr: np.ndarray, pols: list[np.ndarray], skip: int | None) -> np.ndarray:
    """Average ``arr`` (S, A_1, ..., A_n, ...) over every agent's policy except ``skip``'s."""
    n = game.n_agents
    letters = string.ascii_lowercase[:n]
    spec = "s" + letters + "..."
    inputs, subs = [arr], [spec]
    for i in range(n):
        if i != skip:
            inputs.append(pols[i])
            subs.append("Ks" + letters[i])
    out = "Ks" + (letters[skip] if skip is not None else "") + "..."
    return np.einsum(f"{','.join(subs)}->{out}", *inputs, optimize=True)


def policy_values(game: Any, policies, gamma: float = 0.9) -> np.ndarray:
    """Every agent's exact expected discounted return from the start distribution when all
    follow ``policies``: ``(seeds, n)`` (``(n,)`` for unbatched policies)."""
    game = as_game(game)
    gamma = check_gamma(gamma)
    pols, _ = _policies(game, policies)
    C = _mix(game, game.continue_prob, pols, None)  # (K, S, S)
    r = _mix(game, np.moveaxis(game.mean_rewards, 0, -1), pols, None)  # (K, S, n)
    system = np.eye(game.num_states)[None] - gamma * C
    V = np.linalg.solve(system, r)  # (K, S, n)
    values = np.einsum("s,ksn->kn", game.initial, V)
    return values if np.ndim(policies[0]) == 3 else values[0]


def best_response(game: Any, policies, agent: int, gamma: float = 0.9, tol: float = 1e-10,
                  return_policy: bool = False):
    """The exact value (from the start distribution) of ``agent``'s best response to the other
    agents' ``policies`` (``policies[agent]`` is ignored): ``(seeds,)``; with ``return_policy``
    also the best response itself, ``(seeds, S)`` actions."""
    game = as_game(game)
    gamma = check_gamma(gamma)
    if gamma >= 1.0:
        raise QLearnError("gamma must be below 1 for best responses in a game, got 1.0.")
    pols, _ = _policies(game, policies)
    C = _mix(game, game.continue_prob, pols, agent)  # (K, S, A_j, S)
    r = _mix(game, game.mean_rewards[agent], pols, agent)  # (K, S, A_j)
    V = np.zeros(r.shape[:2])
    for _ in range(_sweep_limit(gamma, tol, float(np.max(np.abs(r), initial=1.0)))):
        V_new = np.max(r + gamma * np.einsum("ksat,kt->ksa", C, V), axis=-1)
        V_new[:, game.terminal] = 0.0
        delta = np.max(np.abs(V_new - V))
        V = V_new
        if delta <= tol * (1 - gamma) / (2 * gamma):
            break
    if return_policy:
        return V @ game.initial, np.argmax(r + gamma * np.einsum("ksat,kt->ksa", C, V), axis=-1)
    return V @ game.initial


class Exploitability(NamedTuple):
    worst_case: np.ndarray  # (seeds, n) zero-sum: each agent's value against a best response
    gain: np.ndarray  # (seeds, n) zero-sum: game value - worst case; general-sum: BR value - value
    reference: np.ndarray  # (n,) the game value (zero-sum) or (seeds, n) the policies' own values


def exploitability(game: Any, policies, gamma: float | None = None) -> Exploitability:
    """How far learned policies are from an equilibrium, exactly (see the module docstring).

    ``policies`` is one ``(seeds?, S, A_i)`` array per agent, or a run of a multi-agent learner
    (its ``policies()``). For a zero-sum game, ``worst_case[k, i]`` is agent i's value when the
    other plays a best response to it, and ``gain[k, i] = game value_i - worst_case[k, i] >= 0``
    (0: the policy is a minimax policy). For general-sum games, ``gain[k, i]`` is what agent i
    would win by deviating to a best response while the others keep their policies."""
    gamma = discount_of(policies if hasattr(policies, "discount") else game, gamma)  # a run: its discount
    game = as_game(game)
    if hasattr(policies, "policies"):
        policies = policies.policies()
    pols, (K,) = _policies(game, policies)
    n = game.n_agents
    br = np.stack([best_response(game, pols, j, gamma) for j in range(n)], axis=-1)  # (K, n)
    if game.zero_sum:
        value = shapley(game, gamma).value
        worst = -br[:, ::-1]
        return Exploitability(worst, value[None] - worst, value)
    own = policy_values(game, pols, gamma)
    return Exploitability(own, br - own, own)
