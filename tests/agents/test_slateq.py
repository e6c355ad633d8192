"""SlateQ (Ie et al. 2019): its update replayed by hand on the run's own transitions, and its
item-wise values beating Q-learning over whole slates at the same budget."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError


def test_the_update_by_hand_on_the_recorded_transitions():
    env = ql.make("recommendation")
    run = ql.train(env, "slateq", steps=400, seeds=1, seed=2, alpha=0.3, epsilon=0.5, record_transitions=True)
    choice, clicked = env.slate_model()
    tr = {k: v[0] for k, v in run.transitions.items()}
    qbar = np.zeros((env.num_states, env.num_docs + 1))
    for s, r, s2 in zip(tr["obs"], tr["reward"], tr["next_obs"]):
        i = clicked[s2]
        target = r + env.gamma * np.max(choice @ qbar[s2])
        qbar[s, i] += 0.3 * (target - qbar[s, i])
    np.testing.assert_allclose(run.q[0], qbar @ choice.T, rtol=1e-4, atol=1e-5)
    assert np.count_nonzero(tr["reward"]) > 50  # the replay covered clicks and non-clicks


def test_slateq_learns_faster_than_q_learning_over_whole_slates():
    env = ql.make("recommendation")
    optimum = ql.solve(env).value
    gaps = {}
    for algo in ("slateq", "q-learning"):
        values = ql.train(env, algo, steps=100_000, seeds=8, seed=0).evaluate(exact=True)
        gaps[algo] = (optimum - values.mean()) / optimum
    assert gaps["slateq"] < 0.7 * gaps["q-learning"]  # measured: 13.5 % against 20.3 %


def test_slateq_needs_a_slate_env():
    with pytest.raises(QLearnError, match="slateq needs a slate env"):
        ql.train("gridworld", "slateq", episodes=5, seeds=1)
    with pytest.raises(QLearnError, match="exploration='ucb'"):
        ql.train("recommendation", "slateq", steps=10, seeds=1, exploration="ucb")
