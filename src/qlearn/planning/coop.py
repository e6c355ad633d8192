"""Exact answers for the cooperative multi-agent tasks (``qlearn.envs.coop``): the optimal team
return (value iteration on the joint-action MDP), the exact value of a deterministic joint
policy (a linear solve), and independent Q-learners' fixed point: the marl family's oracles."""

from __future__ import annotations

import numpy as np

from qlearn.envs.games.game import MarkovGame
from qlearn.errors import check_range


def joint_optimum(game: MarkovGame, gamma: float) -> float:
    """The optimal expected team return from the start distribution (value iteration on the
    joint-action MDP)."""
    from qlearn.planning.value_iteration import value_iteration

    return float(value_iteration(game.joint(), gamma).value)


def joint_policy_value(game: MarkovGame, actions: np.ndarray, gamma: float) -> float:
    """The exact expected team return of the deterministic joint policy ``actions`` ((S, n): each
    agent's action per state) from the start distribution."""
    from qlearn.planning.evaluation import evaluate_policy

    joint = np.ravel_multi_index(tuple(np.asarray(actions, np.int64).T), game.num_actions)
    return float(evaluate_policy(game.joint(), joint, gamma))


def iql_fixed_point(game: MarkovGame, gamma: float, epsilon: float = 1.0,
                    report_gamma: float | None = None) -> float:
    """The team return that independent Q-learners' greedy policies get when each learns from
    partners acting epsilon-greedily (``epsilon = 1``: uniformly).

    With the partners' behaviour fixed, an agent's Q-learning converges to the optimal Q of the
    single-agent MDP in which the partners act by that behaviour. Each agent's greedy policy is
    that MDP's optimal policy (its greedy choices made with ``gamma``); for epsilon < 1 the
    partners' greedy part is taken from the joint optimum (the most favourable case for IQL).
    Returns the exact team return of all agents' fixed-point greedy policies together, from the
    start distribution, discounted by ``report_gamma`` (default ``gamma``)."""
    from qlearn.envs.tabular import TabularMDP
    from qlearn.planning.value_iteration import value_iteration

    epsilon = check_range("epsilon", epsilon, 0.0, 1.0)
    n, A, S = game.n_agents, game.num_actions, game.num_states
    star = np.array(np.unravel_index(value_iteration(game.joint(), gamma).policy, A)).T  # (S, n)
    actions = star.copy()
    for agent in range(n):
        P = np.moveaxis(game.transitions, agent + 1, 1).reshape(S, A[agent], -1, S)
        R = np.moveaxis(game.rewards[agent], agent + 1, 1).reshape(S, A[agent], -1, S)
        T = np.moveaxis(game.terminates, agent + 1, 1).reshape(S, A[agent], -1, S)
        probs = np.ones((S, 1))
        for i in (i for i in range(n) if i != agent):  # the partners' behaviour, joint, row-major
            p = np.full((S, A[i]), epsilon / A[i])
            p[np.arange(S), star[:, i]] += 1.0 - epsilon
            probs = (probs[:, :, None] * p[:, None, :]).reshape(S, -1)
        w = probs[:, None, :, None]
        P1 = (P * w).sum(2)
        R1 = np.where(P1 > 0, (R * P * w).sum(2) / np.maximum(P1, 1e-300), 0.0)
        T1 = np.where(P1 > 0, (T * P * w).sum(2) / np.maximum(P1, 1e-300), 0.0) > 0.5
        mdp = TabularMDP(P1, R1, terminal=T1, initial=game.initial, time_limit=game.time_limit)
        actions[:, agent] = value_iteration(mdp, gamma).policy
    return joint_policy_value(game, actions, gamma if report_gamma is None else report_gamma)
