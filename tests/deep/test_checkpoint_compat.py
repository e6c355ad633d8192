"""Checkpoints written before the actor/learner split still load and resume.

``fixtures/deep_v1`` holds checkpoints written by commit 9f3a1e6, the deep layout before the
split (one agent state holding params, target params, optimizer state, replay buffer and n-step
window; ``env_info`` in the metadata; a uint8 action log for Gymnasium envs). Each is
``DeepTrainer(env, algo, seed=3, **config).run_chunk()`` then ``checkpoint(dir)`` of a two-chunk
run (env, algo and config are in its checkpoint.json): DQN with 3-step prioritized replay and
Polyak targets on gymnax CartPole, PQN on chain-jax, and 2-seed 2-step DQN on Gymnasium's
CartPole through the host loop, at the fast tests' XLA level 0. ``expected.npz`` holds the final
params and episode returns of the same runs uninterrupted, and the Q-values of the DQN run saved
with ``run.save``. Resuming must give those numbers, and so must the same runs trained
afresh by today's code: the actor/learner split changed no number.

The fixtures were written on one machine, and XLA's CPU code differs from one processor to
another (vector widths, fused multiply-adds), so on another machine the same program's floats
may differ in the last bits (seen: an AMD EPYC against the fixtures' machine, up to a relative
6e-7): the params and Q-values are compared to a relative 1e-5 (``CROSS_MACHINE``), far below
any change of a learning rule, and the episode returns exactly. Bit-for-bit resumption on one
machine is tested by the other checkpoint tests.

PQN's numbers also moved in the last bits on purpose: since its λ became a run-time value (an
input of the compiled program, ``qlearn.train.deep.setup``), its Q(λ) targets mix with 1 − λ
computed in float32 instead of a constant folded in float64 (measured: within a relative 1e-6
of the pre-split numbers, inside the same tolerance).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import jax
import numpy as np
import pytest

from qlearn.train.deep.trainer import DeepTrainer, load_deep

FIXTURES = Path(__file__).parent / "fixtures" / "deep_v1"


@pytest.fixture(scope="module")
def expected():
    with np.load(FIXTURES / "expected.npz") as data:
        return {k: data[k] for k in data.files}


@pytest.mark.parametrize("name", ["dqn_jax", "pqn_jax", "dqn_host"])
def test_format_1_trainer_checkpoint_resumes_as_the_uninterrupted_run(name, expected, tmp_path):
    shutil.copytree(FIXTURES / f"{name}_trainer", tmp_path / "ck")
    trainer = DeepTrainer.restore(tmp_path / "ck")
    assert trainer.chunk_index == 1
    run = trainer.train()
    _check(run, name, expected)
    # the chunk record written before the metrics schema reads back in it (contract.upgrade_metrics):
    # episodes a running count per seed, this chunk's over all seeds as chunk_episodes
    assert all("chunk_episodes" in m and "return_mean" in m and "sps" in m or m["chunk"] == 1 for m in run.metrics)
    assert run.metrics[-1]["episodes"] == run.num_episodes.mean()
    assert sum(m["chunk_episodes"] for m in run.metrics) == run.num_episodes.sum()


CROSS_MACHINE = dict(rtol=1e-5, atol=1e-6)  # floats from another processor (the module docstring)


def _fresh(name):
    meta = json.loads((FIXTURES / f"{name}_trainer" / "checkpoint.json").read_text())["meta"]
    trainer = DeepTrainer(meta["env"], meta["algo"], steps=meta["steps"], seeds=meta["seeds"], seed=meta["seed"],
                          chunk_steps=meta["chunk_steps"], **meta["config"])
    return trainer.train()


def _check(run, name, expected):
    leaves = jax.tree.leaves(run.params)
    assert len(leaves) == len([k for k in expected if k.startswith(f"{name}/params/")])
    for i, leaf in enumerate(leaves):
        np.testing.assert_allclose(np.asarray(leaf), expected[f"{name}/params/{i}"], **CROSS_MACHINE,
                                   err_msg=f"{name} leaf {i}")
    np.testing.assert_array_equal(run.episode_returns, expected[f"{name}/returns"])


@pytest.mark.parametrize("name", ["dqn_jax", "pqn_jax", "dqn_host"])
def test_fresh_runs_equal_the_runs_before_the_split(name, expected):
    _check(_fresh(name), name, expected)


def test_format_1_saved_run_loads(expected):
    run = load_deep(FIXTURES / "dqn_run")
    obs = expected["dqn_run/obs"]
    np.testing.assert_allclose(run.q_values(obs), expected["dqn_run/q"], **CROSS_MACHINE)
    np.testing.assert_array_equal(run.predict(obs), expected["dqn_run/q"].argmax(-1))
    assert run.steps == 400 and run.algo == "dqn"


def test_goal_features_round_trip_and_older_specs_are_completed_from_their_env(monkeypatch):
    """A spec records its env's goal features, as null where the env names none; a spec written
    before specs carried them (no key) is completed from the JAX env it names, and only then."""
    from qlearn.envs import jax_envs
    from qlearn.envs.spec import EnvSpec
    from qlearn.train.deep.run import spec_from_meta

    env, params = jax_envs.make_jax_env("key-door-jax")
    spec = EnvSpec.from_gymnax(env, params, "key-door-jax")
    assert spec.goal_features == (0, 8, 72, 80, 40) and EnvSpec.from_json(spec.to_json()) == spec
    old = {k: v for k, v in spec.to_json().items() if k != "goal_features"}
    assert spec_from_meta({"env_spec": old}).goal_features == (0, 8, 72, 80, 40)
    cart = EnvSpec.from_gymnax(*jax_envs.make_jax_env("CartPole-v1"), "CartPole-v1")
    assert cart.to_json()["goal_features"] is None
    monkeypatch.setattr(jax_envs, "make_jax_env", lambda *a, **k: pytest.fail("rebuilt an env it did not need"))
    assert spec_from_meta({"env_spec": cart.to_json()}) == cart
