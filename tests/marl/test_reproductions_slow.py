"""The published and the exact results through ``qlearn.train`` (slow: minutes on two cores).

Two-step game (Rashid et al. 2018, §6.1: ε = 1, 5,000 episodes): QMIX's greedy joint policy
gets 8, VDN's 7; IQL's 7 (its exact fixed point). coop-corridor with the same protocol: IQL 8
(the safe exit; its exact fixed point), VDN and QMIX 10 (the optimum). benchmarks/marl_coop.py
runs the same with curves. cue-memory (ours): recurrent agents reach its optimum 1, feed-forward
ones at most the memoryless 0.5 (benchmarks/marl_memory.py)."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.planning.coop import iql_fixed_point, joint_optimum

pytestmark = pytest.mark.slow

FULL = dict(exploration_initial_eps=1.0, exploration_final_eps=1.0)


@pytest.mark.parametrize("env, steps, expected", [
    ("two-step", 10_000, {"qmix": 8.0, "vdn": 7.0, "idqn": 7.0}),
    ("coop-corridor", 20_000, {"qmix": 10.0, "vdn": 10.0, "idqn": 8.0}),
])
def test_greedy_joint_returns(env, steps, expected):
    game = ql.make(env)
    assert joint_optimum(game, 1.0) == max(expected.values())
    assert iql_fixed_point(game, 0.99, report_gamma=1.0) == expected["idqn"]
    for algo, value in expected.items():
        run = ql.train(env, algo=algo, steps=steps, seeds=4, **FULL)
        np.testing.assert_array_equal(run.greedy_return(), np.full(4, value), err_msg=algo)


def test_host_loop_qmix_gets_8_on_the_two_step_export():
    run = ql.train("pettingzoo:two-step", algo="qmix", steps=3000, seeds=2, learning_rate=5e-3, net_arch=(32,),
                   target_update_interval=50, **FULL)
    np.testing.assert_array_equal(run.evaluate_episodes(3), np.full((2, 3), 8.0))


@pytest.mark.parametrize("algo", ["idqn", "vdn", "qmix"])
def test_cue_memory_rnn_agents_reach_the_optimum_and_mlp_agents_the_memoryless_bound(algo):
    """benchmarks/marl_memory.py's delay-2 rows with the defaults: rnn 8 of 8 seeds at 1, mlp ≤ 0.5."""
    rnn = ql.train("cue-memory", algo=algo, steps=6000, seeds=8, agent="rnn")
    np.testing.assert_array_equal(rnn.greedy_return(), np.ones(8))
    mlp = ql.train("cue-memory", algo=algo, steps=6000, seeds=8)
    assert np.all(mlp.greedy_return() <= 0.5)
