"""Monte Carlo episodes of a policy on a finite MDP: what every sampled evaluation
(``run.evaluate(episodes=N)``) runs, numpy on the host, all episodes side by side.

:func:`simulate_with_memory` plays a policy that acts on the state and a memory (an integer per
episode: the step for a per-step table, a task stack, the running option, a goal);
:func:`simulate_policy` is it for a table of actions (deterministic, per step, or stochastic).
Each step's transition is ``TabularMDP.sample_step``.
"""

from __future__ import annotations

from typing import Any

import numpy as np


def sample_rows(probs: np.ndarray, u: np.ndarray) -> np.ndarray:
    """One index per row of ``probs`` (..., K) by inverse CDF from the uniforms ``u`` (...)."""
    cdf = np.cumsum(probs, axis=-1)
    return np.minimum((cdf <= (u * cdf[..., -1])[..., None]).sum(axis=-1), probs.shape[-1] - 1)


def simulate_with_memory(mdp: Any, start, act, observe, episodes: int, rng: np.random.Generator,
                         gamma: float = 1.0, max_steps: int = 10_000) -> np.ndarray:
    """Returns (discounted by ``gamma``) of ``episodes`` episodes of a policy that acts on the
    state and a memory (an integer per episode: a task stack, the executing option, a goal),
    run side by side, each cut at the MDP's time limit or ``max_steps``.

    ``start(s, u) -> m`` the memory in the start states; ``act(s, m, u) -> (a, m)`` the actions in
    states ``s`` and the memory after deciding (an action −1 stops that episode: no decision can
    be taken there, and its return from there is 0); ``observe(s2, m, u) -> m`` (or None) the
    memory on arrival in the non-terminal states ``s2``. ``u`` holds one uniform in [0, 1) per
    episode given; every argument is a vector over the live episodes."""
    limit = mdp.time_limit or max_steps
    s = rng.choice(mdp.num_states, size=episodes, p=mdp.initial)
    m = np.asarray(start(s, rng.random(episodes)), np.int64)
    returns = np.zeros(episodes)
    live = np.arange(episodes)  # the episodes still running
    discount = 1.0
    for _ in range(limit):
        if not len(live):
            break
        a, m = act(s, m, rng.random(len(live)))
        go = a >= 0
        if not go.all():
            live, s, a, m = live[go], s[go], a[go], m[go]
        s2, r, ends = mdp.sample_step(s, a, rng)
        returns[live] += discount * r
        discount *= gamma
        keep = ~ends
        live, s, m = live[keep], s2[keep], m[keep]
        if observe is not None and len(live):
            m = np.asarray(observe(s, m, rng.random(len(live))), np.int64)
    return returns


def simulate_policy(mdp: Any, policy: np.ndarray, episodes: int, rng: np.random.Generator,
                    max_steps: int = 10_000, gamma: float = 1.0) -> np.ndarray:
    """Returns (discounted by ``gamma``) of ``episodes`` episodes of a deterministic policy (int
    (S,), or per step (H, S): episodes end after H steps) or of a stochastic one (float action
    probabilities (S, A)), each cut at the MDP's time limit or ``max_steps``."""
    policy = np.asarray(policy)
    if np.issubdtype(policy.dtype, np.floating):
        def act(s, m, u):
            return sample_rows(policy[s], u), m
    elif policy.ndim == 2:  # the memory is the step
        def act(s, t, u):
            return np.where(t < policy.shape[0], policy[np.minimum(t, policy.shape[0] - 1), s], -1), t + 1
    else:
        def act(s, m, u):
            return policy[s], m

    return simulate_with_memory(mdp, lambda s, u: np.zeros(len(s), np.int64), act, None, episodes, rng, gamma,
                                max_steps)
