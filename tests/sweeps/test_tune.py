"""The Ray Tune backend: the same table as the one-program sweep, trials as planned, clear errors."""

from __future__ import annotations

import builtins
import os
import socket
import time

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError

GRID = {"alpha": [0.1, 0.5], "epsilon": [0.1, "linear:1,0.05,0.5"]}


def test_without_ray_one_sentence(monkeypatch):
    real = builtins.__import__

    def no_ray(name, *args, **kwargs):
        if name == "ray" or name.startswith("ray."):
            raise ImportError(name)
        return real(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_ray)
    with pytest.raises(QLearnError, match=r'pip install "qlearn\[distributed\]"'):
        ql.sweep("gridworld", grid={"alpha": [0.1]}, episodes=5, backend="ray")


def test_a_dead_address_fails_fast():
    pytest.importorskip("ray")
    with socket.socket() as s:  # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    t = time.monotonic()
    with pytest.raises(QLearnError, match="no Ray cluster answered"):
        ql.sweep("gridworld", grid={"alpha": [0.1]}, episodes=5, backend="ray", address=f"127.0.0.1:{port}",
                 ray_options={"connect_timeout": 5})
    assert time.monotonic() - t < 30
    with pytest.raises(QLearnError, match="need backend='ray'"):
        ql.sweep("gridworld", grid={"alpha": [0.1]}, episodes=5, address="127.0.0.1:1")


@pytest.mark.skipif(not os.environ.get("QLEARN_TEST_RAY"),
                    reason="starts a local Ray: runs in the Ray job (QLEARN_TEST_RAY=1, docs/design.md)")
def test_tune_table_equals_the_one_program_table():
    pytest.importorskip("ray.tune")
    local = ql.sweep("cliffwalking", steps=6000, seeds=3, seed=7, grid=GRID)
    remote = ql.sweep("cliffwalking", steps=6000, seeds=3, seed=7, grid=GRID, backend="ray",
                      ray_options={"configs_per_trial": 2, "num_cpus": 2})
    assert remote.trials == [[0, 1], [2, 3]] and remote.stopped == []
    for a, b in zip(local.runs, remote.runs):
        np.testing.assert_array_equal(a.q, b.q)
        np.testing.assert_array_equal(a.episode_returns, b.episode_returns)
    assert [r["mean"] for r in remote.table()] == [r["mean"] for r in local.table()]
    assert remote.best().config == local.best().config


@pytest.mark.skipif(not os.environ.get("QLEARN_TEST_RAY"),
                    reason="starts a local Ray: runs in the Ray job (QLEARN_TEST_RAY=1, docs/design.md)")
@pytest.mark.parametrize("env, algo, grid, budget", [
    ("CartPole-v1", "dqn", {"learning_rate": [1e-3, 3e-3]},
     dict(steps=600, net_arch=(16,), batch_size=16, learning_starts=100, chunk_steps=200)),
    ("two-step", "vdn", {"learning_rate": [1e-3, 5e-3]},
     dict(steps=600, net_arch=(16,), batch_size=16, learning_starts=100, chunk_steps=200)),
], ids=["deep", "marl"])
def test_tune_scores_deep_and_multi_agent_trials(env, algo, grid, budget):
    """ASHA ranks trials on ``score``: a number for every family (it was NaN for all but tabular)."""
    pytest.importorskip("ray.tune")
    sweep = ql.sweep(env, algo=algo, grid=grid, seeds=2, backend="ray", **budget,
                     ray_options={"configs_per_trial": 1, "num_cpus": 2, "asha": True, "grace": 1})
    assert len(sweep.trial_scores) == 2 and all(np.isfinite(sweep.trial_scores)), sweep.trial_scores
