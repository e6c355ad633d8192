"""Learning checks on CartPole-v1 (slow; run with ``pytest -m slow tests/deep``).

Target from the issue: with the default DQN config, the greedy mean return over 20 episodes is
≥ 475 in ≥ 9 of 10 seeds within 50k env steps (docs/algorithms/dqn.md records what we measured).
"""

import numpy as np
import pytest

from qlearn.train.deep import evaluate_deep, train_deep

pytestmark = pytest.mark.slow


def test_dqn_default_solves_cartpole_in_50k_steps_9_of_10_seeds():
    run = train_deep("CartPole-v1", "dqn", steps=50_000, seeds=10, seed=0)
    returns = evaluate_deep(run, 20).mean(axis=1)
    assert (returns >= 475).sum() >= 9, returns


def test_dqn_host_loop_learns_cartpole():
    """The same agent through the Gymnasium host loop (its own env randomness, so other runs
    than the jitted seeds): at least 2 of 3 seeds reach 475."""
    run = train_deep("gymnasium:CartPole-v1", "dqn", steps=50_000, seeds=3, seed=0)
    returns = run.evaluate(20).mean(axis=1)
    assert (returns >= 475).sum() >= 2, returns


def test_pqn_learns_cartpole():
    run = train_deep("CartPole-v1", "pqn", steps=500_000, seeds=4, seed=0)
    returns = evaluate_deep(run, 20).mean(axis=1)
    assert (returns >= 475).sum() >= 3, returns


def test_dqn_options_learn_cartpole():
    run = train_deep(
        "CartPole-v1", "dqn", steps=50_000, seeds=2, double=True, dueling=True, n_step=3, prioritized=True
    )
    returns = evaluate_deep(run, 20).mean(axis=1)
    assert np.max(returns) >= 475, returns
