"""Greenwald & Hall (2003), Figure 3, on a shortened budget, with ``benchmarks/greenwald_soccer.py``.

The paper's claims at state s (A in cell 2, B in cell 1 with the ball), for player A's
Q(s, S, stick), in numbers:
- Foe-Q's ERR vanishes and its value of s approaches the minimax value (Shapley, γ 0.9: -26.91);
- Q-learning's ERR does not vanish: late in the run it is far above Foe-Q's;
- Friend-Q converges to a deterministic policy and a wrong value (100: it counts on B scoring
  into A's goal);
- CE-Q in a zero-sum game: the correlated equilibrium it backs up has the minimax value of its
  Q-table in every state (uCE-Q's values are Foe-Q's).
Full budget (1M steps, every learner): ``benchmarks/results/greenwald_soccer.json``.
"""

from __future__ import annotations


import numpy as np
import pytest

import qlearn as ql
from qlearn.planning.equilibria import minimax

import benchmark_scripts

SHAPLEY_VALUE_S = -26.9103


def _bench():
    return benchmark_scripts.load("greenwald_soccer")


@pytest.fixture(scope="module")
def bench():
    return _bench()


def test_shapley_reference(bench):
    ref = bench.shapley_reference()
    assert ref["value_s"] == pytest.approx(SHAPLEY_VALUE_S, abs=1e-3)
    assert ref["q_s_south_stick"] == pytest.approx(-29.6, abs=0.05)


@pytest.mark.heavy
def test_foe_q_converges_and_q_learning_does_not(bench):
    # 40k steps, α from 1 to 0.01 (the paper's 0.001 over 1M steps learns too little in 40k).
    # Measured (seed 0): Foe-Q's V(s) -22.06, late ERR mean 0.0036 and max 0.031; Q-learning's
    # late ERR mean 0.233, 65 times Foe-Q's.
    ref = bench.shapley_reference()
    alpha = bench.decay_to(0.01, 40_000)
    foe = bench.summarize(bench.track("foe-q", 40_000, 1, snapshots=400, epsilon=1.0, alpha=alpha), ref)
    q = bench.summarize(bench.track("iql", 40_000, 1, snapshots=400, alpha=alpha), ref)
    assert foe["err_max_last_10pct"][0] < 0.1
    assert foe["value_s_error"][0] < 8.0  # a shortened run (the 1M-step run: 1.2)
    assert q["err_mean_last_10pct"][0] > 10 * foe["err_mean_last_10pct"][0]


def test_friend_q_is_deterministic_and_wrong(bench):
    curve = bench.track("friend-q", 10_000, 1, snapshots=200, epsilon=1.0)
    assert curve["value_s"][0] == 100.0  # A counts on B carrying the ball into A's goal
    assert np.all(curve["policy_b"].max(axis=-1) == 1.0)
    assert curve["err"][0, -len(curve["err"][0]) // 10:].max() < 1e-3


def test_ce_q_values_are_minimax_values_in_a_zero_sum_game(bench):
    run = ql.train("greenwald-soccer", algo="ce-q", steps=3000, seeds=1, epsilon=1.0, alpha=0.5, gamma=0.9)
    q0, q1, v0 = (np.asarray(run.tables[k])[0] for k in ("q0", "q1", "v0"))
    np.testing.assert_array_equal(q1, -q0)
    live = range(56)
    values = np.array([minimax(q0[s]).value if np.ptp(q0[s]) else q0[s, 0, 0] for s in live])
    np.testing.assert_allclose(v0[:56], values, atol=2e-3 * max(1.0, np.abs(q0).max()))
    assert np.abs(values).max() > 1.0  # something was learned


def test_same_seed_same_curve(bench):
    a, b, c = (bench.track("foe-q", 5000, 1, seed=seed, snapshots=50, epsilon=1.0, alpha=0.5) for seed in (5, 5, 6))
    np.testing.assert_array_equal(a["q"], b["q"])
    np.testing.assert_array_equal(a["value_s"], b["value_s"])
    np.testing.assert_array_equal(a["policy_a"], b["policy_a"])
    assert a["value_s"][0] != c["value_s"][0]
