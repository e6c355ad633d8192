"""Sutton & Barto Ex. 6.6 (cliff walking) reproduced with ``benchmarks/cliff_walking.py``.

Reference ([M], shared/REFERENCES.md): with ε 0.1, α 0.5, γ 1, 500 episodes and ≥ 50 runs the
mean online return (rewards collected while learning) over episodes 101–500 is about −50 for
Q-learning (it learns the 13-step edge path and keeps falling off while exploring), −27 for Sarsa
and −21 for Expected Sarsa; V*(start) = −13 [C].

Tolerances. Each run's mean over episodes 101–500 is one sample; the run-to-run standard
deviation measured here is ≈ 3.5 (Q-learning), 4–4.8 (Sarsa), ≈ 1 (Expected Sarsa), so with 50
runs the standard error of the mean is ≈ 0.5 / 0.6 / 0.14 (500 runs: 0.15 / 0.18 / 0.05). We
allow 4 standard errors (computed from the sample itself) plus 1.5 for the reference: it is
read off the book's figure and rounded; our 500-run value for Sarsa is −27.8 ± 0.2 and an
independent NumPy re-implementation gives −28.05 ± 0.19, i.e. the book's "≈ −27" is ≈ 1 off.
The fast test trains 50 runs of Q-learning and Sarsa (the book's protocol, a few seconds each);
the slow one trains 500 runs of all three algorithms.
"""

from __future__ import annotations


import numpy as np
import pytest

import qlearn as ql

import benchmark_scripts

REFERENCE_SLACK = 1.5  # the book's values are read off a figure and rounded (see above)
SE_FACTOR = 4.0


def _bench():
    return benchmark_scripts.load("cliff_walking")


bench = _bench()

# The 13-step edge path: up from the start, right along row 2 (just above the cliff), down into G.
EDGE_PATH = [36, 24, *range(25, 36), 47]


@pytest.fixture(scope="module")
def fast():
    return bench.run_experiment(runs=50, episodes=500, seed=0, algos=("q-learning", "sarsa"))


def _check_mean(info, algo):
    tol = SE_FACTOR * info["standard_error"] + REFERENCE_SLACK
    assert abs(info["mean_online_return"] - bench.BOOK[algo]) <= tol, (algo, info["mean_online_return"], tol)


def test_optimal_value_is_minus_13():
    env = ql.make("cliffwalking")
    assert ql.solve(env, gamma=1.0).value == -13.0
    # The edge path is optimal: its policy's exact value is V*(start).
    policy = np.zeros(env.num_states, dtype=int)
    policy[36] = 0
    policy[24:35] = 3
    policy[35] = 1
    assert ql.evaluate_policy(env, policy, gamma=1.0) == -13.0
    assert bench.greedy_path(env.to_mdp(), policy)[0] == EDGE_PATH


def test_online_returns_match_the_book(fast):
    s = fast["summary"]["algorithms"]
    q, sarsa = s["q-learning"], s["sarsa"]
    _check_mean(q, "q-learning")
    _check_mean(sarsa, "sarsa")
    # Q-learning's online performance is clearly worse than Sarsa's (book: −50 vs −27). The
    # difference is ≈ −22 with a standard error of ≈ 0.9; require at least 15 below.
    assert q["mean_online_return"] < sarsa["mean_online_return"] - 15.0
    # Every episode of every run was completed (no NaN padding).
    for arr in fast["arrays"].values():
        assert arr["returns"].shape == (50, 500) and np.isfinite(arr["returns"]).all()


def test_q_learning_learns_the_edge_path(fast):
    arr = fast["arrays"]["q-learning"]
    info = fast["summary"]["algorithms"]["q-learning"]
    # 50 of 50 runs measured; allow one run in 50 to differ.
    assert info["fraction_13_step_path"] >= 0.98
    assert list(arr["modal"]) == EDGE_PATH
    values = np.array([np.nan if v is None else v for v in arr["values"]])
    assert np.mean(values == -13.0) >= 0.98  # exact γ = 1 value of the greedy policy = V*(start)
    assert info["fraction_greedy_value_optimal"] >= 0.98


def test_sarsa_learns_a_safer_longer_path(fast):
    arr = fast["arrays"]["sarsa"]
    lengths = [n for n in arr["lengths"] if n is not None]
    # Sarsa's greedy policy after 500 episodes of α = 0.5 is noisy: in ≈ 15% of runs it loops
    # somewhere before the goal (14.4% of 500 runs; an independent NumPy implementation: 17.4%),
    # and where it reaches the goal it keeps away from the cliff (17 steps: along the top row).
    assert len(lengths) >= 0.6 * len(arr["lengths"])
    assert min(lengths) > 13
    assert np.median(lengths) >= 15
    assert len(arr["modal"]) - 1 > 13
    # Never the edge row: no Sarsa path goes through row 2's cells next to the cliff (25..34).
    assert not set(arr["modal"]) & set(range(25, 35))


@pytest.mark.slow
def test_full_size_500_runs_all_three():
    res = bench.run_experiment(runs=500, episodes=500, seed=1)
    s = res["summary"]["algorithms"]
    for algo in bench.ALGOS:
        _check_mean(s[algo], algo)
    # Expected Sarsa is the best of the three online (book: −21 > −27 > −50), with a margin of
    # many standard errors (≈ 0.2 for the differences at 500 runs).
    assert s["expected-sarsa"]["mean_online_return"] > s["sarsa"]["mean_online_return"] + 3.0
    assert s["sarsa"]["mean_online_return"] > s["q-learning"]["mean_online_return"] + 15.0
    assert s["q-learning"]["fraction_13_step_path"] >= 0.98
    assert s["q-learning"]["fraction_greedy_value_optimal"] >= 0.98
    # Expected Sarsa's greedy path: the middle row, 15 steps, in (nearly) every run.
    assert s["expected-sarsa"]["modal_path_length"] == 15
    assert s["expected-sarsa"]["modal_path_runs"] >= 0.95 * 500
