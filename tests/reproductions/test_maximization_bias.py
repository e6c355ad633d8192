"""Sutton & Barto Ex. 6.7 / Fig. 6.5 (maximization bias) reproduced with
``benchmarks/maximization_bias.py``.

Reference (shared/REFERENCES.md): n = 10 actions in B, ε 0.1, α 0.1, γ 1, 300 episodes,
10,000 runs; the fraction of runs going *left* in A rises well above the 5% line early for
Q-learning, while Double Q-learning stays near it. The book gives no numbers, only the figure;
the values below are 10,000-run measurements (qlearn: seed 0), and the tests compare qlearn with
independent NumPy implementations of the book's protocol run in the test itself
(``numpy_q_learning``, ``numpy_double_q``):

=====================  ==================  ==================  ============
                        left, episodes 1–20  left, episodes 201–300  peak
=====================  ==================  ==================  ============
Q-learning (qlearn)     0.8055 ± 0.0014     0.1318 ± 0.0017     0.94 (ep. 24)
Q-learning (NumPy)      0.8093              0.1287              0.94 (ep. 19)
Double Q (qlearn)       0.4226 ± 0.0022     0.0710 ± 0.0009     0.50 (ep. 4)
Double Q (NumPy)        0.4216 ± 0.0022     0.0699 ± 0.0008     0.51 (ep. 2)
=====================  ==================  ==================  ============

(An earlier version of this file held 0.4349 for Double Q, early: qlearn's own number from
some earlier version, which the code at the time of the change no longer gave — 0.4226 at
seed 0, the same before and after the tabular-engine refactor — and 6 standard errors from the
NumPy implementation. Double Q is now checked against ``numpy_double_q`` only.)

Tolerances: the standard errors are computed from the per-run fractions in the test itself
(1,000 runs in the fast test: ≈ 0.004 for episodes 1–20, ≈ 0.005 / 0.0025 late) and we allow 4 of
them plus 0.01 for the reference value's own uncertainty. Episode 1 is a tie at A (Q = 0), so a
fair tie-break gives 50% left: ± 4·sqrt(0.25/1000) ≈ 0.063.
"""

from __future__ import annotations


import numpy as np
import pytest

import benchmark_scripts



def _bench():
    return benchmark_scripts.load("maximization_bias")


bench = _bench()

MEASURED = {  # qlearn, 10,000 runs, seed 0 (benchmarks/results/maximization_bias.json)
    "q-learning": {"early": 0.8055, "late": 0.1318},
}


def numpy_q_learning(runs, episodes=300, n=10, eps=0.1, alpha=0.1, seed=0):
    """The book's protocol written independently of qlearn: per-episode fraction of left in A."""
    rng = np.random.default_rng(seed)
    qa = np.zeros((runs, 2))
    qb = np.zeros((runs, n))
    idx = np.arange(runs)

    def act(q):
        ties = q == q.max(axis=1, keepdims=True)
        greedy = (rng.random(q.shape) * ties).argmax(axis=1)  # uniform among the maxima
        return np.where(rng.random(runs) < eps, rng.integers(0, q.shape[1], runs), greedy)

    left = np.zeros(episodes)
    for e in range(episodes):
        a = act(qa)
        go = a == 0
        left[e] = go.mean()
        qa[idx, a] += alpha * (np.where(go, qb.max(axis=1), 0.0) - qa[idx, a])
        b = act(qb)
        r = rng.normal(-0.1, 1.0, runs)
        qb[idx, b] += np.where(go, alpha * (r - qb[idx, b]), 0.0)
    return left


def numpy_double_q(runs, episodes=300, n=10, eps=0.1, alpha=0.1, seed=0):
    """Double Q-learning (van Hasselt 2010; Sutton & Barto §6.7) on the same MDP, written
    independently of qlearn: two tables per state, ε-greedy on their sum (ties at random); each
    step a fair coin picks the table to update, whose own argmax at the next state (ties at
    random) the other table evaluates. Returns the per-episode fraction of left in A."""
    rng = np.random.default_rng(seed)
    qa = np.zeros((2, runs, 2))  # tables 1 and 2 at A
    qb = np.zeros((2, runs, n))  # tables 1 and 2 at B
    idx = np.arange(runs)

    def greedy(q):
        ties = q == q.max(axis=1, keepdims=True)
        return (rng.random(q.shape) * ties).argmax(axis=1)  # uniform among the maxima

    def act(q):
        return np.where(rng.random(runs) < eps, rng.integers(0, q.shape[1], runs), greedy(q))

    left = np.zeros(episodes)
    for e in range(episodes):
        a = act(qa[0] + qa[1])
        go = a == 0
        left[e] = go.mean()
        k = (rng.random(runs) < 0.5).astype(int)  # the table updated at A
        select, evaluate = qb[k, idx], qb[1 - k, idx]
        target = np.where(go, evaluate[idx, greedy(select)], 0.0)  # right: terminal, reward 0
        qa[k, idx, a] += alpha * (target - qa[k, idx, a])
        b = act(qb[0] + qb[1])
        r = rng.normal(-0.1, 1.0, runs)
        k = (rng.random(runs) < 0.5).astype(int)  # the table updated at B (terminal next)
        qb[k, idx, b] += np.where(go, alpha * (r - qb[k, idx, b]), 0.0)
    return left


class Result:
    def __init__(self, runs, seed):
        import qlearn as ql

        self.runs = runs
        env = ql.make("maximization-bias", n_actions=10)
        self.left = {}
        for algo in bench.ALGOS:
            run = ql.train(env, algo=algo, episodes=300, seeds=runs, seed=seed, record_transitions=True,
                           chunk_size=600, **bench.HYPER)
            self.left[algo] = bench.left_fraction_per_run(run, 300)

    def window(self, algo, lo, hi):
        """Mean fraction of left over episodes lo..hi (1-based, inclusive) and its standard error."""
        per_run = self.left[algo][:, lo - 1:hi].mean(axis=1)
        return per_run.mean(), per_run.std(ddof=1) / np.sqrt(self.runs)


@pytest.fixture(scope="module")
def fast():
    return Result(1000, seed=0)


def test_env_is_the_books_mdp():
    import qlearn as ql

    mdp = ql.make("maximization-bias", n_actions=10).to_mdp()
    assert mdp.initial.tolist() == [1.0, 0.0, 0.0] and mdp.terminal.tolist() == [False, False, True]
    assert mdp.action_mask[0].tolist() == [True, True] + [False] * 8  # A: left, right
    assert mdp.action_mask[1].all()  # B: 10 actions
    assert mdp.transitions[0, 0, 1] == 1.0 and mdp.transitions[0, 1, 2] == 1.0
    assert np.all(mdp.transitions[1, :, 2] == 1.0)
    assert np.all(mdp.mean_rewards[0] == 0.0)
    assert np.allclose(mdp.mean_rewards[1], -0.1) and np.allclose(mdp.reward_std[1], 1.0)


def test_first_episode_is_a_fair_tie(fast):
    for algo in bench.ALGOS:
        p = fast.left[algo][:, 0].mean()
        assert abs(p - 0.5) < 4 * np.sqrt(0.25 / fast.runs), (algo, p)


def test_q_learning_is_biased_left_early(fast):
    early, se = fast.window("q-learning", 1, 20)
    assert early > 0.6  # far above the optimal 5%
    assert abs(early - MEASURED["q-learning"]["early"]) < 4 * se + 0.01, (early, se)
    peak = fast.left["q-learning"].mean(axis=0).max()
    assert peak > 0.85  # measured 0.94 (10,000 runs)
    # Still well above 5% at the end of training (0.13 measured; the bias decays slowly).
    late, se_late = fast.window("q-learning", 201, 300)
    assert abs(late - MEASURED["q-learning"]["late"]) < 4 * se_late + 0.01, (late, se_late)


def test_double_q_stays_near_the_optimum(fast):
    early_q, _ = fast.window("q-learning", 1, 20)
    early_d, se = fast.window("double-q", 1, 20)
    assert early_d < early_q - 0.25  # measured 0.42 vs 0.81
    late, se_late = fast.window("double-q", 201, 300)
    assert abs(late - 0.05) < 0.035  # the band around the 5% line (measured 0.071)
    assert late < fast.window("q-learning", 201, 300)[0] - 0.03


def test_q_learning_matches_an_independent_implementation(fast):
    ref = numpy_q_learning(fast.runs, seed=123)
    ours = fast.left["q-learning"].mean(axis=0)
    for lo, hi in ((1, 20), (21, 100), (101, 300)):
        a, se = fast.window("q-learning", lo, hi)
        b = ref[lo - 1:hi].mean()
        assert abs(a - b) < 4 * np.sqrt(2) * se + 0.005, (lo, hi, a, b, se)
    assert abs(ours.argmax() - ref.argmax()) < 15


def test_double_q_matches_an_independent_implementation(fast):
    """qlearn's Double Q-learning against ``numpy_double_q`` (other random numbers: seed 123),
    window by window, within 4 combined standard errors (+0.005); NumPy, 1,000 runs, gave
    0.429 / 0.073 for episodes 1-20 / 201-300."""
    ref = numpy_double_q(fast.runs, seed=123)
    for lo, hi in ((1, 20), (21, 100), (101, 300), (201, 300)):
        a, se = fast.window("double-q", lo, hi)
        b = ref[lo - 1:hi].mean()
        assert abs(a - b) < 4 * np.sqrt(2) * se + 0.005, (lo, hi, a, b, se)
    # and both are far from Q-learning's bias early on (0.81): the check can tell them apart
    assert ref[:20].mean() < fast.window("q-learning", 1, 20)[0] - 0.25


@pytest.mark.slow
def test_full_size_10000_runs():
    res = bench.run_experiment(runs=10_000, episodes=300, seed=1)
    s = res["summary"]["algorithms"]
    q, d = s["q-learning"], s["double-q"]
    ref = {"q-learning": numpy_q_learning(10_000, seed=2), "double-q": numpy_double_q(10_000, seed=2)}
    for algo, info in s.items():
        for key, name, lo, hi in (("early", "left_fraction_episodes_1_20", 1, 20),
                                  ("late", "left_fraction_episodes_201_300", 201, 300)):
            se = info[name + "_se"]
            assert abs(info[name] - ref[algo][lo - 1:hi].mean()) < 4 * np.sqrt(2) * se + 0.005, (algo, key, info[name])
            if algo in MEASURED:
                assert abs(info[name] - MEASURED[algo][key]) < 4 * np.sqrt(2) * se + 0.005, (algo, key, info[name])
    assert q["peak_left_fraction"] > 0.9 and 10 <= q["peak_episode"] <= 40
    assert d["peak_left_fraction"] < 0.56 and d["peak_episode"] <= 10
    assert abs(d["left_fraction_at"]["300"] - 0.05) < 0.03
    assert q["left_fraction_at"]["300"] > d["left_fraction_at"]["300"] + 0.02
