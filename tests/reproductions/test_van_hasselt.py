"""van Hasselt (2010), Figures 1 and 2, reproduced with ``benchmarks/van_hasselt.py``.

The paper's claims, in numbers (grid: γ 0.95, ε(s) = 1/√n(s), α = 1/n(s, a), 10,000 steps; the
exact max_a Q*(start) = 5γ⁴ − Σ_{k<4} γ^k = 0.3627):
- Q-learning overestimates max_a Q(start) by an order of magnitude and earns about −1 per step;
- Double Q-learning underestimates it and earns more per step;
- roulette: Q-learning values the bets far above their worth (the paper: above $20 after 100,000
  trials with α = 1/n), Double Q close to it.
Measured (benchmarks/results/van_hasselt.json, 10,000 grid runs): Q-learning 14.60 and −0.99 per
step over the last 1,000 steps, Double Q −4.97 and −0.17. The fast test uses 50 runs (standard
error of the mean max_a Q(start) about 0.8 for Q, 0.65 for Double Q: the margins below are 8 or
more of those) and 300 roulette trials; the slow one uses 10,000 grid runs, as the paper.
"""

from __future__ import annotations


import numpy as np
import pytest

import benchmark_scripts

EXACT = 5 * 0.95 ** 4 - sum(0.95 ** k for k in range(4))


def _bench():
    return benchmark_scripts.load("van_hasselt")


bench = _bench()


def _check_grid_claims(runs):
    q = bench.grid_curves("q-learning", bench.LINEAR, runs)
    dq = bench.grid_curves("double-q", bench.LINEAR, runs)
    q_start, dq_start = q["max_q_start"][-1], dq["max_q_start"][-1]
    q_reward, dq_reward = (float(np.mean(c["reward_per_step"][-10:])) for c in (q, dq))
    assert q_start > 10 * EXACT  # an order of magnitude above 0.36 (measured 14.60)
    assert -1.3 < q_reward < -0.7  # "about −1 per step" (measured −0.99)
    assert dq_start < EXACT  # Double Q underestimates (measured −4.97)
    assert dq_reward > q_reward + 0.3  # and earns more (measured −0.17)
    return q, dq


def test_grid_claims_fast():
    _check_grid_claims(50)


def test_roulette_q_overestimates_double_q_does_not_fast():
    exact = (160 * -2 / 38 - 3 / 38) / 161
    q, dq = (bench.roulette_curve(algo, bench.LINEAR, runs=1, trials=300, points=2, per_chunk=300)["mean_q_bets"][-1]
             for algo in ("q-learning", "double-q"))
    assert q > 20.0  # far above −0.053
    assert abs(dq - exact) < 3.0 and abs(dq - exact) < abs(q - exact) / 10


@pytest.mark.slow
def test_grid_claims_paper_size():
    q, dq = _check_grid_claims(10_000)
    assert q["final_max_q_start_sd"] / 100 < 0.1  # the mean is known to ±0.1 at 10,000 runs
