"""Every registered algorithm, at a tiny budget, through the whole Run contract
(``qlearn.train.contract``): evaluate and evaluate_episodes with their shapes, exact evaluation
or one sentence, greedy_policy, predict's return type, q_values, the metrics schema, save and
load, summary. A new algorithm without a row here fails ``test_every_algorithm_has_a_case``.
(Ape-X needs Ray: its run is checked in tests/distributed.)"""

from __future__ import annotations

import pytest
from run_contract import check_run_contract

import qlearn as ql
from qlearn.agents.registry import list_algos

DEEP_TINY = dict(net_arch=(16,), batch_size=16, buffer_size=500, learning_starts=50)
MARL_TINY = dict(net_arch=(16,), batch_size=16, learning_starts=50, target_update_interval=50)
CASES = {
    # algo: (env, budget and hyperparameters)
    "q-learning": ("gridworld", dict(episodes=30)),
    "double-q": ("gridworld", dict(episodes=30)),
    "maxmin-q": ("gridworld", dict(episodes=30)),
    "weighted-q": ("gridworld", dict(episodes=30)),
    "sarsa": ("gridworld", dict(episodes=30)),
    "expected-sarsa": ("gridworld", dict(episodes=30)),
    "ucb-q": ("gridworld", dict(episodes=30, horizon=20)),
    "smdp-q": ("four-rooms", dict(episodes=10, options="hallway", primitives=True)),
    "intra-option-q": ("four-rooms", dict(episodes=10, options="hallway")),
    "maxq-q": ("taxi", dict(episodes=10)),
    "h-q": ("hdqn-chain", dict(episodes=30)),
    "minimax-q": ("rock-paper-scissors", dict(steps=300)),
    "foe-q": ("rock-paper-scissors", dict(steps=300)),
    "friend-q": ("chicken", dict(steps=300)),
    "iql": ("chicken", dict(steps=300)),
    "nash-q": ("chicken", dict(steps=300)),
    "ce-q": ("chicken", dict(steps=300)),
    "dqn": ("CartPole-v1", dict(steps=200, **DEEP_TINY)),
    "pqn": ("CartPole-v1", dict(steps=256, net_arch=(16,), num_envs=4)),
    "h-dqn": ("key-door-jax", dict(steps=200, **DEEP_TINY)),
    "naf": ("Pendulum-v1", dict(steps=200, **DEEP_TINY)),
    "ddpg": ("Pendulum-v1", dict(steps=200, **DEEP_TINY)),
    "td3": ("Pendulum-v1", dict(steps=200, **DEEP_TINY)),
    "idqn": ("two-step", dict(steps=200, **MARL_TINY)),
    "vdn": ("two-step", dict(steps=200, **MARL_TINY)),
    "qmix": ("two-step", dict(steps=200, **MARL_TINY)),
}
NEEDS_RAY = {"apex-dqn"}


def test_every_algorithm_has_a_case():
    names = {e.name for e in list_algos() if getattr(e.learner, "__module__", "").startswith("qlearn.")}  # built in
    assert names - NEEDS_RAY == set(CASES)


# The networks' cases compile a program each (5-13 s here): they run with the heavy tests.
HEAVY = {"dqn", "pqn", "h-dqn", "naf", "ddpg", "td3", "idqn", "vdn", "qmix"}


@pytest.mark.parametrize("algo", [pytest.param(a, marks=pytest.mark.heavy) if a in HEAVY else a for a in sorted(CASES)])
def test_the_run_contract(algo, tmp_path):
    env, kwargs = CASES[algo]
    check_run_contract(ql.train(env, algo=algo, seeds=2, seed=1, **kwargs), algo, tmp_path)
