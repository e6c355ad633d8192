"""The whole Run contract (``qlearn.train.contract``) checked on a finished run of any family:
``tests/train/test_contract.py`` runs it on every registered algorithm, the Ray job on Ape-X."""

from __future__ import annotations

import json

import numpy as np
import pytest

import qlearn as ql
from qlearn.train import contract

SCHEMA = ("chunk", "step", "episodes", "chunk_episodes", "return_mean", "return_std", "sps", "wall_seconds")


def _obs(run) -> object:
    """One observation the run's env can produce: a state index for finite envs, zeros otherwise."""
    spec = getattr(run, "env_spec", None)
    if spec is not None:
        return np.zeros(spec.obs_shape, spec.obs_dtype)
    return 0


def _sentence(error: ql.QLearnError) -> None:
    text = str(error)
    assert text and "\n" not in text and text.endswith("."), text


def check_run_contract(run, algo: str, tmp_path) -> None:
    """Everything the contract promises, on a finished run (also used by the Ray job's Ape-X run)."""
    seeds = run.seeds
    assert isinstance(run, contract.Run)
    assert run.steps > 0 and len(run.metrics) >= 1

    # evaluation: (seeds,) sampled and exact (or one sentence), reproducible from its seed
    sampled = run.evaluate(3)
    assert sampled.shape == (seeds,) and np.all(np.isfinite(sampled))
    episodes = run.evaluate_episodes(3)
    assert episodes.shape == (seeds, 3)
    np.testing.assert_array_equal(sampled, episodes.mean(axis=1))
    np.testing.assert_array_equal(run.evaluate_episodes(3, seed=7), run.evaluate_episodes(3, seed=7))
    try:
        exact = run.evaluate(exact=True)
    except ql.QLearnError as e:
        _sentence(e)
        assert getattr(run, "mdp", None) is None and getattr(run, "game", None) is None  # only without a model
    else:
        assert exact.shape == (seeds,) and np.all(np.isfinite(exact))
    with pytest.raises(ql.QLearnError, match="episodes"):
        run.evaluate(0)

    # the policy: a table with a seed axis, or one sentence for a network
    try:
        policy = run.greedy_policy()
    except ql.QLearnError as e:
        _sentence(e)
        assert getattr(run, "env_spec", None) is not None  # a network's policy
    else:
        assert policy.shape[0] == seeds and np.issubdtype(policy.dtype, np.integer)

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
    assert summary["algo"] == run.algo and summary["seeds"] == seeds and summary["family"] == run.kind

    # save and load: the same policy and the same evaluation
    run.save(tmp_path / "run")
    back = ql.load(tmp_path / "run")
    assert type(back) is type(run)
    np.testing.assert_array_equal(back.evaluate_episodes(3), episodes)
    np.testing.assert_array_equal(np.asarray(back.predict(obs)), np.asarray(action))
