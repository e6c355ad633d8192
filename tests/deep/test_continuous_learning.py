"""Fast learning checks of NAF, DDPG and TD3 on ``"target-jax"``, whose optimum is known.

The env (``qlearn.envs.jax_target``) shows a target x ~ U(-1, 1)^d, the action a ∈ [-2, 2]^d earns
−|a − x|²/d and ends the episode, so μ*(x) = x, V* = 0 and Q*(x, a) = −|a − x|²/d. Each test is
one run of two seeds through the public API (``qlearn.train``, ``DeepRun.predict``,
``qlearn.evaluate``) and asserts, for every seed, max |μ(x) − x| over a grid of targets and the
greedy return. A learner that descends Q instead of ascending it, drops the critic's action input
or rescales actions wrongly misses μ* by far more than the tolerance (a constant policy at 0 is
off by up to 0.9 and returns −1/3 on average).

Measured (2,500 steps; seeds 0–3 at the default XLA options, 0–1 at the fast tests' level):
max |μ(x) − x| 0.05–0.11 for TD3 and DDPG (tolerance 0.15), ≤ 0.008 for NAF (0.03), whose
quadratic Q is exactly the shape of this Q*; greedy returns −0.004 to −0.000004 (bound −0.01).
"""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql

SETTINGS = dict(steps=2500, seeds=2, seed=0, learning_starts=500, net_arch=(64, 64), batch_size=64, buffer_size=5000)
TARGETS = np.linspace(-0.9, 0.9, 13, dtype=np.float32)[:, None]


@pytest.mark.parametrize("algo, tol, extra", [("td3", 0.15, {}), ("ddpg", 0.15, {}), ("naf", 0.03, {}),
                                             ("td3", 0.15, {"prioritized": True})])
def test_learns_to_hit_the_target(algo, tol, extra):
    run = ql.train("target-jax", algo=algo, **SETTINGS, **extra)
    for s in range(2):
        err = np.max(np.abs(run.predict(TARGETS, seed_index=s) - TARGETS))
        assert err < tol, (s, err)
    returns = ql.evaluate(run, episodes=50)
    assert np.all(returns > -0.01), returns
