"""Exact value of a MAXQ hierarchy's recursively greedy policy on the MDP.

A hierarchical policy acts on the state *and* its stack of active tasks, so it is not a policy
of the MDP's states. Its exact value comes from the Markov chain over (state, stack) pairs: in
(s, stack), the tasks that terminated in s are popped, the agent descends from the top task to a
primitive by each task's greedy child (lowest index among ties), pushing the composite tasks
it passes; the primitive's action moves the MDP to s', and the chain to (s', the pushed stack).
The stacks are the paths from the root to a composite task, so the chain has S x (paths)
states (Taxi: 500 x 11). Over the MDP's time limit the value is computed by as many backups;
without one, by a sparse linear solve.

This is how MAXQ-Q acts (Dietterich 2000, "recursively greedy" execution, §4.1), and the policy
whose value MAXQ-Q converges to (the recursively optimal one, with exploration gone).
:func:`sample_recursive_greedy` samples episodes of the same policy (``run.evaluate(episodes=N)``),
with ``qlearn.planning.sampling.simulate_with_memory`` (a policy acting on the state and a
memory: here the task stack).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from qlearn.errors import QLearnError


def task_values(h: Any, v_tab: np.ndarray, c_tab: np.ndarray,
                c_tilde: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(V (N, S), Q (N, S, K)) from one seed's tables: Q(i, s, k) = V(child_k, s) + C(i, abs_i(s), k)
    over i's children available in s (−inf elsewhere), what task i chooses by, and V(i, s) its
    max (0 where no child is available). With pseudo-rewards (``c_tilde``, Dietterich 2000 §4.3)
    Q uses C̃ and V(i, s) = V(a*, s) + C(i, s, a*) for a* = argmax Q (lowest index among ties)."""
    N, K = h.children.shape
    S = h.mask.shape[0]
    v = np.zeros((N, S))
    q = np.full((N, S, K), -np.inf)
    for i in range(N):  # topological: children first
        if h.action[i] >= 0:
            v[i] = v_tab[i, h.abstraction[i]]
            continue
        c = c_tab[i, h.abstraction[i]]  # (S, K)
        choose = c if c_tilde is None else c_tilde[i, h.abstraction[i]]
        child_v = np.zeros((S, K))
        for k, child in enumerate(h.children[i]):
            if child >= 0:
                child_v[:, k] = v[child]
                q[i, :, k] = np.where(h.mask[:, i, k], v[child] + choose[:, k], -np.inf)
        best = np.argmax(q[i], axis=1)
        value = np.take_along_axis(child_v + c, best[:, None], axis=1)[:, 0]
        v[i] = np.where(np.isfinite(q[i].max(axis=1)), value, 0.0)
    return v, q


def stack_paths(h: Any, root: int) -> list[tuple[int, ...]]:
    """Every path of composite tasks from the root (the stacks the agent can have)."""
    out = []

    def walk(path):
        out.append(path)
        for child in h.children[path[-1]]:
            if child >= 0 and h.action[child] < 0 and child not in path:
                walk((*path, child))

    walk((root,))
    return out


def recursive_greedy_controller(mdp: Any, hierarchy: Any, v_tab: np.ndarray, c_tab: np.ndarray,
                                c_tilde: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, int]:
    """The recursively greedy policy of one seed's MAXQ tables as a controller on (state, stack):
    ``action`` (S, C) the primitive taken in s with stack j (after popping the tasks that ended
    in s and descending greedily), ``after`` (S, C) the stack it leaves (the composites pushed on
    the way), and ``start`` the index of the root's stack, C = :func:`stack_paths`. What
    :func:`recursive_greedy_value` evaluates and :func:`sample_recursive_greedy` samples."""
    h = hierarchy.arrays()
    root = h.names.index(hierarchy.root)
    terminal = hierarchy.terminal_array()  # (S, N)
    _, q = task_values(h, v_tab, c_tab, c_tilde)
    live = h.mask.any(axis=2)  # (S, N): some child available
    greedy = np.where(live, np.argmax(np.where(np.transpose(h.mask, (1, 0, 2)), q, -np.inf), axis=2).T,
                      0)  # (S, N): the greedy child slot (the first child where none is available)
    paths = stack_paths(h, root)
    index = {p: j for j, p in enumerate(paths)}
    S, C = mdp.num_states, len(paths)
    action = np.zeros((S, C), np.int64)
    after = np.zeros((S, C), np.int64)
    for s in range(S):
        for j, path in enumerate(paths):
            while len(path) > 1 and terminal[s, path[-1]]:
                path = path[:-1]
            node = path[-1]
            for _ in range(h.depth + 1):
                child = h.children[node, greedy[s, node]]
                if h.action[child] >= 0:
                    break
                path, node = (*path, child), child
            if h.action[child] < 0:
                raise QLearnError(f"task '{h.names[node]}' has no child it can invoke in state {s}.")
            action[s, j], after[s, j] = h.action[child], index[path]
    return action, after, index[(root,)]


def recursive_greedy_value(mdp: Any, hierarchy: Any, v_tab: np.ndarray, c_tab: np.ndarray, gamma: float,
                           c_tilde: np.ndarray | None = None) -> float:
    """Exact expected discounted return from the start distribution of the recursively greedy
    policy of one seed's MAXQ tables (module docstring); with pseudo-rewards each task chooses
    by its private completion ``c_tilde``. The return is the MDP's: pseudo-rewards are not in it."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    action, after, start = recursive_greedy_controller(mdp, hierarchy, v_tab, c_tab, c_tilde)
    S, C = action.shape
    P, R, T = mdp.transitions, mdp.rewards, mdp.terminates
    rows, cols, vals = [], [], []
    reward = np.zeros(S * C)
    for s in range(S):
        for j in range(C):
            a, x = action[s, j], s * C + j
            nxt = np.flatnonzero(P[s, a])
            p = P[s, a, nxt]
            r = R[s, a, nxt] if R.ndim == 3 else np.full(len(nxt), R[s, a])
            t = T[s, a, nxt] if T.ndim == 3 else np.zeros(len(nxt), bool)
            reward[x] = float(p @ r)
            keep = ~t
            rows += [x] * int(keep.sum())
            cols += list(nxt[keep] * C + after[s, j])
            vals += list(p[keep])
    M = sp.csr_matrix((vals, (rows, cols)), shape=(S * C, S * C))
    if mdp.time_limit:
        value = np.zeros(S * C)
        for _ in range(int(mdp.time_limit)):
            value = reward + gamma * (M @ value)
    else:
        if gamma >= 1.0:
            raise QLearnError("the recursively greedy value needs gamma < 1 on an env without a time limit.")
        value = spla.spsolve((sp.identity(S * C, format="csc") - gamma * M.tocsc()), reward)
    return float(mdp.initial @ value[np.arange(S) * C + start])


def sample_recursive_greedy(mdp: Any, hierarchy: Any, v_tab: np.ndarray, c_tab: np.ndarray, episodes: int,
                            rng: np.random.Generator, gamma: float = 1.0, c_tilde: np.ndarray | None = None,
                            max_steps: int = 10_000) -> np.ndarray:
    """Returns (discounted by ``gamma``) of ``episodes`` sampled episodes of the policy
    :func:`recursive_greedy_value` evaluates: the agent acts on its state and its task stack."""
    action, after, start = recursive_greedy_controller(mdp, hierarchy, v_tab, c_tab, c_tilde)

    def act(s, m, u):
        return action[s, m], after[s, m]

    from qlearn.planning.sampling import simulate_with_memory

    return simulate_with_memory(mdp, lambda s, u: np.full(len(s), start), act, None, episodes, rng, gamma,
                                max_steps)
