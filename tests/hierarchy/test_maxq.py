"""MAXQ-Q: hand-computed completion updates, the exact value of the recursively greedy policy
against an independent simulation, and Taxi learned to the optimum faster than flat Q-learning."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError
from qlearn.hierarchy import Hierarchy, Task, taxi_hierarchy
from qlearn.planning.hierarchy import recursive_greedy_value, stack_paths


def chain():
    """0 → 1 → 2 → 3 (terminal, +10 on entering); 'right' pays −1 elsewhere, 'stay' −2."""
    S, A = 4, 2
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    for s in range(S):
        P[s, 0, min(s + 1, 3)] = 1.0
        R[s, 0, min(s + 1, 3)] = 10.0 if s == 2 else -1.0
        P[s, 1, s] = 1.0
        R[s, 1, s] = -2.0
    terminal = np.zeros(S, bool)
    terminal[3] = True
    mdp = ql.TabularMDP(P, R, terminal=terminal, initial=np.eye(S)[0], name="chain")
    zeros = np.zeros(S, np.int32)
    h = Hierarchy([
        Task("right", action=0, abstraction=zeros), Task("stay", action=1, abstraction=zeros),
        Task("walk", children=("right",), terminal=np.array([False, False, True, True])),
        Task("root", children=("walk", "stay"), available={"stay": np.array([False, False, True, False])}),
    ], "root", S, A, name="chain")
    return mdp, h


def test_hand_computed_updates():
    """Three greedy steps (right, right, stay) from 0 with α = 0.5, γ = 0.9, every value −1 at first."""
    mdp, h = chain()
    run = ql.train(mdp, "maxq-q", hierarchy=h, steps=3, alpha=0.5, gamma=0.9, epsilon=0.0, q_init=-1.0,
                   record_transitions=True, seeds=1)
    np.testing.assert_array_equal(run.transitions["action"][0], [0, 0, 1])
    learner = run.trainer.learner
    names = learner.h.names
    tables = {k: np.asarray(v)[0] for k, v in run.trainer.state.learner.tables.items()}
    v, c = tables["v"], tables["c"]
    walk, root, right, stay = (names.index(n) for n in ("walk", "root", "right", "stay"))
    assert v[right, 0] == pytest.approx(-1.0)  # −1 + 0.5 (−1 − (−1)), twice
    assert v[stay, 0] == pytest.approx(-1.5)  # −1 + 0.5 (−2 − (−1))
    # walk, after right in 0: 0.5 · γ · V(walk, 1) = 0.5 · 0.9 · (V(right) + C(walk, 1, right)) = −0.45
    assert c[walk, 0, 0] == pytest.approx(-0.45)
    # after right in 1 walk ends in 2, so completing it is worth 0 (not γ V(walk, 2))
    assert c[walk, 1, 0] == pytest.approx(0.0)
    # root, after walk (N = 2 steps) from 0: 0.5 · γ² · V(root, 2), only 'stay' available there: −1
    assert c[root, 0, 0] == pytest.approx(0.5 * 0.81 * -1.0)
    # root, after stay in 2 (N = 1): 0.5 · γ · V(root, 2) = 0.5 · 0.9 · (−1.5 + 0)
    assert c[root, 2, 1] == pytest.approx(0.5 * 0.9 * -1.5)


def simulate_recursive(mdp, hierarchy, v_tab, c_tab, gamma):
    """The recursively greedy policy run step by step on a deterministic MDP, with a Python stack:
    an implementation independent of the (state, stack) chain."""
    h = hierarchy.arrays()
    term = hierarchy.terminal_array()
    names = h.names

    def value(i, s):
        if h.action[i] >= 0:
            return v_tab[i, h.abstraction[i, s]]
        qs = [value(ch, s) + c_tab[i, h.abstraction[i, s], k]
              for k, ch in enumerate(h.children[i]) if ch >= 0 and h.mask[s, i, k]]
        return max(qs) if qs else 0.0

    def greedy(i, s):
        best, arg = -np.inf, None
        for k, ch in enumerate(h.children[i]):
            if ch >= 0 and h.mask[s, i, k]:
                q = value(ch, s) + c_tab[i, h.abstraction[i, s], k]
                if q > best:
                    best, arg = q, ch
        return arg if arg is not None else h.children[i, 0]

    total = 0.0
    for s0 in np.flatnonzero(mdp.initial):
        s, stack, ret = s0, [names.index(hierarchy.root)], 0.0
        for t in range(mdp.time_limit):
            while len(stack) > 1 and term[s, stack[-1]]:
                stack.pop()
            node = greedy(stack[-1], s)
            while h.action[node] < 0:
                stack.append(node)
                node = greedy(node, s)
            a = h.action[node]
            s2 = int(np.argmax(mdp.transitions[s, a]))
            ret += gamma**t * mdp.rewards[s, a, s2]
            if mdp.terminates[s, a, s2]:
                break
            s = s2
        total += mdp.initial[s0] * ret
    return total


def test_chain_value_by_the_stack_chain_matches_simulation():
    mdp, h = chain()
    mdp = ql.TabularMDP(mdp.transitions, mdp.rewards, terminal=mdp.terminal, initial=mdp.initial, time_limit=20)
    rng = np.random.default_rng(0)
    for _ in range(20):
        v, c = rng.normal(size=(4, 4)), rng.normal(size=(4, 4, 2))
        assert recursive_greedy_value(mdp, h, v, c, 0.9) == pytest.approx(simulate_recursive(mdp, h, v, c, 0.9))


def test_taxi_value_by_the_stack_chain_matches_simulation():
    """Random tables exercise every branch of the Taxi hierarchy (pops, bindings, fallbacks)."""
    env = ql.make("taxi")
    mdp, h = env.to_mdp(), taxi_hierarchy(env)
    a = h.arrays()
    assert len(stack_paths(a, a.names.index("root"))) == 11  # root, get, put, and 4 navigates under each
    rng = np.random.default_rng(1)
    N, K = a.children.shape
    for _ in range(2):
        v, c = rng.normal(size=(N, 500)), rng.normal(size=(N, 500, K))
        assert recursive_greedy_value(mdp, h, v, c, 0.95) == pytest.approx(simulate_recursive(mdp, h, v, c, 0.95))


@pytest.mark.heavy
def test_taxi_learned_to_the_optimum_faster_than_flat_q():
    """Dietterich 2000, Fig. 6: with its state abstractions MAXQ-Q learns Taxi much faster than flat
    Q-learning. 4 seeds, 50k steps: every MAXQ-Q seed's recursively greedy policy is exactly
    optimal; flat Q-learning with the same α, ε, γ and steps is not, on any seed."""
    optimum = ql.solve("taxi", gamma=0.95).value
    maxq = ql.train("taxi", "maxq-q", steps=50_000, seeds=4, alpha=0.5, epsilon=0.1, gamma=0.95)
    np.testing.assert_allclose(maxq.evaluate(exact=True), optimum, rtol=1e-9)
    flat = ql.train("taxi", "q-learning", steps=50_000, seeds=4, alpha=0.5, epsilon=0.1, gamma=0.95)
    assert np.all(flat.evaluate(exact=True) < optimum - 1e-3)
    # Determinism: same seed, same tables; other seeds, other tables.
    again = ql.train("taxi", "maxq-q", steps=2_000, seeds=2, seed=3)
    same = ql.train("taxi", "maxq-q", steps=2_000, seeds=2, seed=3)
    np.testing.assert_array_equal(again.q, same.q)
    assert not np.array_equal(again.q[0], again.q[1])


def test_saved_maxq_run_loads_and_evaluates_the_same(tmp_path):
    run = ql.train("taxi", "maxq-q", steps=5_000, seeds=2)
    run.save(tmp_path / "run")
    back = ql.load(tmp_path / "run")
    np.testing.assert_array_equal(back.evaluate(exact=True), run.evaluate(exact=True))


def test_bad_hierarchies_are_one_sentence():
    S, A = 4, 2
    with pytest.raises(QLearnError, match="unknown child 'nope'"):
        Hierarchy([Task("root", children=("nope",))], "root", S, A)
    with pytest.raises(QLearnError, match="cycle"):
        Hierarchy([Task("root", children=("a",)), Task("a", children=("root",))], "root", S, A)
    with pytest.raises(QLearnError, match=r"action in \[0, 2\)"):
        Hierarchy([Task("root", children=("p",)), Task("p", action=5)], "root", S, A)
    with pytest.raises(QLearnError, match=r"abstraction must be \(4,\)"):
        Hierarchy([Task("root", children=("p",), abstraction=np.zeros(3, int)), Task("p", action=0)], "root", S, A)
    with pytest.raises(QLearnError, match="Unknown hierarchy 'taxy'"):
        ql.train("taxi", "maxq-q", hierarchy="taxy", steps=10, seeds=1)
    with pytest.raises(QLearnError, match="needs the Taxi env"):
        ql.train("gridworld", "maxq-q", steps=10, seeds=1)
    with pytest.raises(QLearnError, match=r"epsilon poly:0.5 \(per-state-visit\) is not available to maxq-q"):
        ql.train("taxi", "maxq-q", epsilon="poly:0.5", steps=10, seeds=1)
    with pytest.raises(QLearnError, match="'ucb' is not available to maxq-q"):
        ql.train("taxi", "maxq-q", exploration="ucb", steps=10, seeds=1)
