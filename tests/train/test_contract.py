"""Every registered algorithm, at a tiny budget, through the whole Run contract
(``qlearn.train.contract``): evaluate and evaluate_episodes with their shapes, exact evaluation
or one sentence, greedy_policy, predict's return type, q_values, the metrics schema, save and
load, summary. A new algorithm without a row here fails ``test_every_algorithm_has_a_case``.
(Ape-X needs Ray: its run is checked in tests/distributed.)"""

from __future__ import annotations

import json

import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.registry import list_algos
from qlearn.train import contract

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
SCHEMA = ("chunk", "step", "episodes", "chunk_episodes", "return_mean", "return_std", "sps", "wall_seconds")


def test_every_algorithm_has_a_case():
    names = {e.name for e in list_algos() if e.__class__.__module__.startswith("qlearn")}
    assert names - NEEDS_RAY == set(CASES)


def _obs(run) -> object:
    """One observation the run's env can produce: a state index for finite envs, zeros otherwise."""
    spec = getattr(run, "env_spec", None)
    if spec is not None:
        return np.zeros(spec.obs_shape, spec.obs_dtype)
    return 0


def _sentence(error: ql.QLearnError) -> None:
    text = str(error)
    assert text and "\n" not in text and text.endswith("."), text


@pytest.mark.parametrize("algo", sorted(CASES))
def test_the_run_contract(algo, tmp_path):
    env, kwargs = CASES[algo]
    run = ql.train(env, algo=algo, seeds=2, seed=1, **kwargs)
    assert isinstance(run, contract.Run)
    assert run.seeds == 2 and run.steps > 0 and len(run.metrics) >= 1

    # evaluation: (seeds,) sampled and exact (or one sentence), reproducible from its seed
    sampled = run.evaluate(3)
    assert sampled.shape == (2,) and np.all(np.isfinite(sampled))
    episodes = run.evaluate_episodes(3)
    assert episodes.shape == (2, 3)
    np.testing.assert_array_equal(sampled, episodes.mean(axis=1))
    np.testing.assert_array_equal(run.evaluate_episodes(3, seed=7), run.evaluate_episodes(3, seed=7))
    try:
        exact = run.evaluate(exact=True)
    except ql.QLearnError as e:
        _sentence(e)
        assert run.kind in ("deep",) or getattr(run, "game", 0) is None  # only where there is no model
    else:
        assert exact.shape == (2,) and np.all(np.isfinite(exact))
    with pytest.raises(ql.QLearnError, match="episodes"):
        run.evaluate(0)

    # the policy: a table with a seed axis, or one sentence for a network
    try:
        policy = run.greedy_policy()
    except ql.QLearnError as e:
        _sentence(e)
        assert run.kind == "deep"
    else:
        assert policy.shape[0] == 2 and np.issubdtype(policy.dtype, np.integer)

    # predict: one documented type per action space
    obs = _obs(run)
    try:
        action = run.predict(obs)
    except ql.QLearnError as e:  # recurrent agents only (none here)
        pytest.fail(str(e))
    agents = getattr(getattr(run, "game", None), "n_agents", None) or getattr(getattr(run, "problem", None),
                                                                               "n_agents", None)
    spec = getattr(run, "env_spec", None)
    if agents:
        assert isinstance(action, np.ndarray) and action.shape == (agents,) and action.dtype.kind in "iu"
    elif spec is not None and spec.action_shape:
        assert isinstance(action, np.ndarray) and action.shape == spec.action_shape and action.dtype.kind == "f"
    else:
        assert type(action) is int
    try:
        q = np.asarray(run.q_values(obs))
    except ql.QLearnError as e:  # an actor-critic's actor has no Q-values over actions
        _sentence(e)
    else:
        assert q.ndim >= 1 and not np.any(np.isnan(q))  # -inf: a choice unavailable there (options)

    # metrics: the schema in every chunk, episodes a running count
    for record in run.metrics:
        missing = [k for k in SCHEMA if k not in record]
        assert not missing, (algo, missing)
        for key in SCHEMA:
            assert record[key] is None or isinstance(record[key], (int, float)), (algo, key, record[key])
        assert record["chunk_episodes"] == 0 or record["return_mean"] is not None
    counts = [r["episodes"] for r in run.metrics]
    assert counts == sorted(counts)

    # summary: JSON, the common keys
    summary = run.summary()
    json.dumps(summary)
    assert summary["algo"] == algo and summary["seeds"] == 2 and summary["family"] == run.kind

    # save and load: the same policy and the same evaluation
    run.save(tmp_path / "run")
    back = ql.load(tmp_path / "run")
    assert type(back) is type(run)
    np.testing.assert_array_equal(back.evaluate_episodes(3), episodes)
    np.testing.assert_array_equal(np.asarray(back.predict(obs)), np.asarray(action))
