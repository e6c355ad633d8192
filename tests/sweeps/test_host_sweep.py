"""Deep sweeps on the Gymnasium host loop: DQN configs that differ only in run-time
hyperparameters step in one vector env with one jitted call per step (``sweeps.host_group``),
and each config is still exactly its own ``ql.train`` run, also after an interrupted sweep resumes."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import qlearn as ql

pytest.importorskip("gymnasium")

ENV = "gymnasium:CartPole-v1"
SMALL = dict(net_arch=(16,), buffer_size=400, learning_starts=48, batch_size=16, train_freq=4, gradient_steps=1,
             target_update_interval=32, n_step=1, chunk_steps=100)
GRID = {"learning_rate": [1e-3, 4e-3], "exploration_final_eps": [0.05, 0.5]}


pytestmark = pytest.mark.usefixtures("fast_deep_compiles")


def _params(run):
    return [np.asarray(x) for x in jax.tree.leaves(run.params)]


def _same(a, b, rtol=0.0):
    for x, y in zip(_params(a), _params(b)):
        np.testing.assert_allclose(x, y, rtol=rtol, atol=0)
    np.testing.assert_array_equal(a.num_episodes, b.num_episodes)
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)


@pytest.mark.heavy
@pytest.mark.parametrize("seeds", [1, 2])
def test_host_configs_step_together_and_each_is_exactly_its_own_run(seeds):
    sw = ql.sweep(ENV, "dqn", steps=300, seeds=seeds, seed=5, grid=GRID, **SMALL)
    assert sw.programs == 1 and len(sw.runs) == 4
    # one seed per config: the group's program (a batch of 4) against a lone run's (a batch of 1);
    # bit for bit on some processors, in the last bits on others (an AMD EPYC: 3e-7 relative)
    for config, run in zip(sw.configs, sw.runs):
        _same(run, ql.train(ENV, "dqn", steps=300, seeds=seeds, seed=5, **SMALL, **config),
              rtol=1e-5 if seeds == 1 else 0.0)
        assert run.metrics[-1]["epsilon"] == pytest.approx(config["exploration_final_eps"])
    assert not np.array_equal(_params(sw.runs[0])[0], _params(sw.runs[3])[0])  # they did train differently


def test_interrupted_host_sweep_resumes_bit_for_bit(tmp_path):
    grid = {"learning_rate": [1e-3, 4e-3]}
    full = ql.sweep(ENV, "dqn", steps=300, seeds=2, grid=grid, **SMALL)
    calls = []

    def stop_after_first(done, total):
        calls.append((done, total))
        if len(calls) == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ql.sweep(ENV, "dqn", steps=300, seeds=2, grid=grid, directory=tmp_path, progress=stop_after_first, **SMALL)
    assert calls[0] == (2 * 2 * 100, 2 * 2 * 300)
    resumed = ql.sweep(resume=tmp_path)  # each config replays its own log, then the group replays both
    assert resumed.programs == 1
    for a, b in zip(full.runs, resumed.runs):
        _same(a, b)
