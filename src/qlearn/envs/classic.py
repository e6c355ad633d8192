"""Small classic MDPs from the literature.

* :class:`MaximizationBias` — Sutton & Barto (2nd ed., 2018), Example 6.7 / Figure 6.5.
* :class:`RiverSwim` — Strehl & Littman (2008), "An analysis of model-based Interval
  Estimation for Markov Decision Processes", JCSS 74(8), Figure 1.
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.finite import FiniteEnv
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError, check_range


class MaximizationBias(FiniteEnv):
    """Sutton & Barto Example 6.7: the MDP that shows Q-learning's maximization bias.

    States: 0 = A, 1 = B, 2 = terminal. In A only actions 0 (left → B) and 1 (right →
    terminal) are allowed (``action_mask``), both with reward 0. In B each of the ``n_actions``
    actions ends the episode with a reward drawn from N(``b_mean``, ``b_std``²) (the book: mean
    -0.1, variance 1). The MDP has ``max(2, n_actions)`` actions; actions beyond 1 are masked in
    A. Optimal: go right in A (value 0); left is worth ``b_mean`` < 0.
    """

    LEFT, RIGHT = 0, 1

    def __init__(self, n_actions: int = 10, b_mean: float = -0.1, b_std: float = 1.0,
                 name: str = "maximization-bias"):
        n_actions = int(check_range("n_actions", n_actions, 1, None, integer=True))
        b_mean = check_range("b_mean", b_mean)
        b_std = check_range("b_std", b_std, 0.0)
        A = max(2, n_actions)
        S = 3
        P = np.zeros((S, A, S))
        R = np.zeros((S, A))
        std = np.zeros((S, A))
        mask = np.zeros((S, A), dtype=bool)
        P[0, 0, 1] = 1.0
        P[0, 1, 2] = 1.0
        mask[0, :2] = True
        P[1, :n_actions, 2] = 1.0
        R[1, :n_actions] = b_mean
        std[1, :n_actions] = b_std
        mask[1, :n_actions] = True
        mask[2, :] = True
        terminal = np.array([False, False, True])
        mdp = TabularMDP(P, R, terminal=terminal, initial=[1.0, 0.0, 0.0], action_mask=mask,
                         reward_std=std, name=name)
        super().__init__(mdp, name=name, spec={"name": "maximization-bias", "kwargs": {
            "n_actions": n_actions, "b_mean": b_mean, "b_std": b_std}})

    def render_text(self, s: int) -> str:
        return f"{['A', 'B', 'terminal'][int(s)]}\n"


class RiverSwim(FiniteEnv):
    """RiverSwim (Strehl & Littman 2008, Fig. 1), six states in a row, 0-indexed.

    Action 0 (swim left, with the current) always moves one state left; in state 0 it stays and
    gives reward ``small_reward`` (paper: 5). Action 1 (swim right, against the current):
    state 0: stay 0.7, right 0.3; states 1-4: right 0.3, stay 0.6, left 0.1; state 5: stay 0.3
    with reward ``large_reward`` (paper: 10000), left 0.7. The agent starts in state 0 or 1
    (the paper's states 1 and 2) uniformly. A continuing task: no terminal state; pass
    ``time_limit`` for episodes. (Later papers, e.g. Osband et al. 2013, use a variant with
    different probabilities and rewards 5/1000 and 1; this is the original.)
    """

    def __init__(self, n_states: int = 6, small_reward: float = 5.0, large_reward: float = 10000.0,
                 time_limit: int | None = None, name: str = "riverswim"):
        n = int(check_range("n_states", n_states, 2, None, integer=True))
        small_reward = check_range("small_reward", small_reward)
        large_reward = check_range("large_reward", large_reward)
        P = np.zeros((n, 2, n))
        R = np.zeros((n, 2, n))
        for s in range(n):
            P[s, 0, max(s - 1, 0)] = 1.0
        R[0, 0, 0] = small_reward
        P[0, 1, 0], P[0, 1, 1] = 0.7, 0.3
        for s in range(1, n - 1):
            P[s, 1, s + 1], P[s, 1, s], P[s, 1, s - 1] = 0.3, 0.6, 0.1
        P[n - 1, 1, n - 1], P[n - 1, 1, n - 2] = 0.3, 0.7
        R[n - 1, 1, n - 1] = large_reward
        init = np.zeros(n)
        init[:2] = 0.5
        mdp = TabularMDP(P, R, initial=init, time_limit=time_limit, name=name)
        super().__init__(mdp, name=name, spec={"name": "riverswim", "kwargs": {
            "n_states": n, "small_reward": small_reward, "large_reward": large_reward,
            "time_limit": time_limit}})
