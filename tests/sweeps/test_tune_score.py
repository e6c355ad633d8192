"""Ray Tune's ``score`` (``qlearn.sweeps.tune.chunk_score``) reads the metrics schema every family
emits, so ASHA prunes deep and multi-agent trials on a number, not NaN (it read ``mean_return``,
which only the tabular trainer wrote). No Ray needed: the score is computed from trainers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from qlearn.sweeps.tune import chunk_score
from qlearn.train.deep.trainer import DeepTrainer
from qlearn.train.marl.trainer import MarlTrainer
from qlearn.train.tabular.trainer import TabularTrainer


@pytest.mark.parametrize("make", [
    lambda: TabularTrainer("gridworld", "q-learning", episodes=50, seeds=2),
    lambda: DeepTrainer("CartPole-v1", "dqn", steps=300, seeds=2, net_arch=(16,), batch_size=16, learning_starts=50),
    lambda: MarlTrainer("two-step", "vdn", steps=200, seeds=2, net_arch=(16,), batch_size=16, learning_starts=50),
], ids=["tabular", "deep", "marl"])
def test_every_family_gives_tune_a_score(make):
    trainer = make()
    record = trainer.run_chunk()
    score = chunk_score([trainer, None])
    assert not math.isnan(score) and score == pytest.approx(record["return_mean"])
    per_seed = [r for r in record["return_per_seed"] if r is not None] if "return_per_seed" in record else None
    if per_seed:
        assert min(per_seed) - 1e-9 <= score <= max(per_seed) + 1e-9
    assert np.isnan(chunk_score([]))
