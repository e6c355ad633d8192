"""Deep sweeps in one program: DQN configs that differ only in run-time hyperparameters (learning
rate, γ, τ, ε) train as seeds of one compiled chunk, and each is exactly its own run."""

from __future__ import annotations

import jax
import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError
from qlearn.train.deep import trainer as deep

SMALL = dict(net_arch=(16,), buffer_size=600, learning_starts=64, batch_size=16, train_freq=4, gradient_steps=1,
             target_update_interval=32, n_step=1, chunk_steps=256)
GRID = {"learning_rate": [1e-3, 4e-3], "exploration_final_eps": [0.05, 0.3]}


pytestmark = pytest.mark.usefixtures("fast_deep_compiles")


def _params(run):
    return [np.asarray(x) for x in jax.tree.leaves(run.params)]


@pytest.fixture(scope="module")
def dqn_sweep():
    saved = dict(deep.COMPILER_OPTIONS)
    deep.COMPILER_OPTIONS["xla_backend_optimization_level"] = 0
    try:
        return ql.sweep("chain-jax", "dqn", steps=768, seeds=2, seed=3, grid=GRID, **SMALL)
    finally:
        deep.COMPILER_OPTIONS.clear()
        deep.COMPILER_OPTIONS.update(saved)


def test_the_configs_share_one_program_and_each_is_exactly_its_own_run(dqn_sweep):
    assert dqn_sweep.programs == 1 and len(dqn_sweep.runs) == 4
    for config, run in zip(dqn_sweep.configs, dqn_sweep.runs):
        alone = ql.train("chain-jax", "dqn", steps=768, seeds=2, seed=3, **SMALL, **config)
        for a, b in zip(_params(run), _params(alone)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(run.episode_returns, alone.episode_returns)
        assert run.config["learning_rate"] == config["learning_rate"]
        assert run.metrics[-1]["epsilon"] == pytest.approx(config["exploration_final_eps"])
    # the configs did train differently
    assert not np.array_equal(_params(dqn_sweep.runs[0])[0], _params(dqn_sweep.runs[3])[0])


def test_the_table_ranks_the_configs(dqn_sweep):
    rows = dqn_sweep.table("final_return")
    assert len(rows) == 4
    for row, run in zip(rows, dqn_sweep.runs):  # the seed's last 10 % of episodes (at least one), then seeds
        per_seed = []
        for s in range(2):
            r = run.episode_returns[s][: run.num_episodes[s]]
            per_seed.append(r[-max(1, int(np.ceil(0.1 * r.size))):].mean() if r.size else np.nan)
        assert row["mean"] == pytest.approx(np.mean(per_seed))
    best = dqn_sweep.best("final_return")
    assert best.row["mean"] == max(r["mean"] for r in rows)


def test_a_shape_in_the_grid_splits_the_programs():
    sw = ql.sweep("chain-jax", "dqn", steps=512, seeds=2, grid={"batch_size": [8, 16], "gamma": [0.9, 0.99]},
                  **{k: v for k, v in SMALL.items() if k != "batch_size"})
    assert sw.programs == 2
    assert [c["batch_size"] for c in sw.configs] == [8, 8, 16, 16]


def test_interrupted_deep_sweep_resumes_bit_for_bit(tmp_path):
    grid = {"learning_rate": [1e-3, 4e-3]}
    full = ql.sweep("chain-jax", "dqn", steps=768, seeds=2, grid=grid, **SMALL)
    calls = []

    def stop_after_first(done, total):
        calls.append((done, total))
        if len(calls) == 1:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        ql.sweep("chain-jax", "dqn", steps=768, seeds=2, grid=grid, directory=tmp_path, progress=stop_after_first,
                 **SMALL)
    assert calls[0] == (2 * 2 * 256, 2 * 2 * 768)
    resumed = ql.sweep(resume=tmp_path)
    assert resumed.programs == 1
    for a, b in zip(full.runs, resumed.runs):
        for x, y in zip(_params(a), _params(b)):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(a.episode_returns, b.episode_returns)


def test_a_diverging_config_names_itself():
    with pytest.raises(QLearnError, match=r"sweep config 1 \(learning_rate=1e\+30\): training diverged"):
        ql.sweep("chain-jax", "dqn", steps=512, seeds=2, grid={"learning_rate": [1e-3, 1e30]},
                 max_grad_norm=0.0, **SMALL)
