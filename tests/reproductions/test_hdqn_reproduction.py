"""Kulkarni et al. (2016) at full size (slow): tabular h-DQN on the §4.1 process (Fig. 3) and deep
h-DQN against DQN on key-door-jax — the numbers of docs/reproductions.md."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql

import benchmark_scripts

pytestmark = pytest.mark.slow


def test_h_q_on_the_decision_process_reaches_the_optimum_flat_q_stays_at_001():
    """16 seeds, 20,000 episodes (the issue's call): every seed's greedy policy exactly optimal
    (0.208), the online return of the last 1,000 episodes above the paper's 0.13; flat Q-learning's
    at 0.01 and its greedy policies the left walk."""
    run = ql.train("hdqn-chain", algo="h-q", episodes=20_000, seeds=16)
    np.testing.assert_allclose(run.evaluate(exact=True, gamma=1.0), 0.208, atol=1e-9)
    assert np.nanmean(run.episode_returns[:, 19_000:20_000]) > 0.13
    flat = ql.train("hdqn-chain", algo="q-learning", episodes=20_000, seeds=16)
    np.testing.assert_allclose(flat.evaluate(exact=True, gamma=1.0), 0.01, atol=1e-9)
    assert np.nanmean(flat.episode_returns[:, 19_000:20_000]) < 0.011


def test_deep_h_dqn_opens_the_door_dqn_takes_the_exit():
    """2 seeds, 100k steps, the benchmark's shared settings (benchmarks/hdqn_keydoor.py)."""
    bench = benchmark_scripts.load("hdqn_keydoor")
    env = bench.KeyDoorJax()
    optimum = ql.solve(env.to_mdp(), gamma=bench.GAMMA).value
    h = bench.curve("h-dqn", 100_000, 2, 10_000, env)
    np.testing.assert_allclose(h["exact_values"], optimum, atol=1e-9)
    assert np.nanmean(h["return_per_seed"][-1]) > 0.8
    flat = bench.curve("dqn", 100_000, 2, 10_000, env)
    np.testing.assert_allclose(flat["exact_values"], 0.009, atol=1e-9)
    assert np.nanmean(flat["return_per_seed"][-1]) < 0.02
