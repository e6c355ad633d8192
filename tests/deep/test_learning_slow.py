"""Learning checks on CartPole-v1 (slow; run with ``pytest -m slow tests/deep``).

Target from the issue: with the default DQN config, the greedy mean return over 20 episodes is
≥ 475 in ≥ 9 of 10 seeds within 50k env steps (docs/algorithms/dqn.md records what we measured).
"""

import numpy as np
import pytest

from qlearn.train.deep.trainer import evaluate_deep, train_deep

pytestmark = pytest.mark.slow


def test_dqn_default_solves_cartpole_in_50k_steps_9_of_10_seeds():
    run = train_deep("CartPole-v1", "dqn", steps=50_000, seeds=10, seed=0)
    returns = evaluate_deep(run, 20).mean(axis=1)
    assert (returns >= 475).sum() >= 9, returns


def test_dqn_host_loop_learns_cartpole():
    """The same agent through the Gymnasium host loop (its own env randomness, so other runs
    than the jitted seeds): at least 2 of 3 seeds reach 475."""
    run = train_deep("gymnasium:CartPole-v1", "dqn", steps=50_000, seeds=3, seed=0)
    returns = run.evaluate(20)
    assert (returns >= 475).sum() >= 2, returns


def _best_greedy_returns(env, algo, steps, seeds, chunk_steps, **hp):
    """Greedy mean return (20 episodes) of each seed after every chunk; the best per seed."""
    best = np.full(seeds, -np.inf)

    def callback(trainer, metrics):
        best[:] = np.maximum(best, evaluate_deep(trainer.result(), 20).mean(axis=1))

    train_deep(env, algo, steps=steps, seeds=seeds, seed=0, chunk_steps=chunk_steps, callback=callback, **hp)
    return best


def test_pqn_solves_cartpole():
    """PQN's default reaches 475 within 500k steps in at least 3 of 4 seeds (final policies
    measured 171 / 449 / 500 / 489 at 500k: PQN is solved early but not always stable)."""
    best = _best_greedy_returns("CartPole-v1", "pqn", 500_000, 4, 100_000)
    assert (best >= 475).sum() >= 3, best


def test_dqn_options_together_solve_cartpole():
    """Double + dueling + 3-step + prioritized replay reach 475 within 50k steps in a seed
    (final policies measured 463 / 347 at 50k)."""
    best = _best_greedy_returns(
        "CartPole-v1", "dqn", 50_000, 2, 10_000, double=True, dueling=True, n_step=3, prioritized=True
    )
    assert best.max() >= 475, best
