"""A cold start compiles the init program on a worker thread while the first chunk's program is
traced and lowered (``DeepTrainer.run_chunk``): the same programs, compiled once each, the same
numbers as compiling them one after the other; and the cheaper pieces of the chunk program
(declared metrics, one finiteness check) mean what they meant."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.deep.dqn import DQNConfig, make_dqn
from qlearn.backend import seed_devices
from qlearn.envs.spec import Discrete, EnvSpec
from qlearn.train.deep import trainer as deep
from qlearn.train.deep import driver as deep_driver
from qlearn.train.deep import step as deep_step
from qlearn.train.deep.trainer import DeepTrainer

SMALL = dict(net_arch=(16,), buffer_size=600, learning_starts=64, batch_size=16, train_freq=4, gradient_steps=2,
             target_update_interval=32)


def _train(ahead: bool, seeds: int = 1):
    saved = deep.COMPILE_AHEAD
    deep.COMPILE_AHEAD = ahead
    try:
        deep_driver._PROGRAMS.clear()  # a cold start in this process
        t = DeepTrainer("CartPole-v1", "dqn", steps=400, seeds=seeds, seed=3, chunk_steps=200, **SMALL)
        pending = t._pending_init is not None
        t.train()
        return t, pending
    finally:
        deep.COMPILE_AHEAD = saved


@pytest.mark.parametrize("seeds", [1, 3])
def test_a_cold_start_compiles_each_program_once_and_gives_the_same_numbers(seeds):
    ahead, pending = _train(True, seeds)
    before, pending_before = _train(False, seeds)
    # seeds split over several devices keep the old path (the carry's placement is not the default)
    assert pending == (seeds == 1 or len(seed_devices(seeds)) == 1)
    assert not pending_before
    assert ahead._init._cache_size() == 1 and ahead._run._cache_size() == 1
    for x, y in zip(jax.tree.leaves(ahead.result().params), jax.tree.leaves(before.result().params)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    np.testing.assert_array_equal(ahead.episode_arrays()[0], before.episode_arrays()[0])
    assert [m["loss"] for m in ahead.metrics] == [m["loss"] for m in before.metrics]


def test_the_carry_is_ready_before_any_chunk_when_asked_for():
    deep_driver._PROGRAMS.clear()
    t = DeepTrainer("CartPole-v1", "dqn", steps=200, seed=0, chunk_steps=200, **SMALL)
    assert t._pending_init is not None
    r = t.result()  # waits for the init program and runs it
    assert t._pending_init is None and r.steps == 0
    t.run_chunk()
    assert t._init._cache_size() == 1 and t._run._cache_size() == 1


SPEC = EnvSpec((4,), "float32", Discrete(2), "test")


@pytest.mark.parametrize("options", [{}, {"double": False, "n_step": 1}, {"distributional": True, "num_atoms": 5},
                                     {"prioritized": True}, {"dueling": True, "max_grad_norm": 0.0}])
def test_dqns_declared_metrics_are_the_ones_a_training_round_returns(options):
    agent = make_dqn(DQNConfig(**{**SMALL, **options}), SPEC, 1000)
    declared = deep_step.metric_shapes(agent)
    traced = deep_step.metric_shapes(agent._replace(learner=agent.learner._replace(metrics=None)))
    assert declared == traced


def test_all_finite_looks_at_every_float_leaf():
    tree = {"a": jnp.ones((3, 2)), "b": jnp.zeros(4, jnp.int32), "c": [jnp.ones(()), jnp.ones(5, jnp.float16)]}
    assert bool(deep_step.all_finite(tree))
    for path, bad in [(("a",), jnp.inf), (("c", 0), jnp.nan), (("c", 1), -jnp.inf)]:
        t = jax.tree.map(lambda x: x, tree)
        leaf = t[path[0]] if len(path) == 1 else t[path[0]][path[1]]
        leaf = leaf.reshape(-1).at[0].set(bad).reshape(leaf.shape)
        if len(path) == 1:
            t[path[0]] = leaf
        else:
            t[path[0]][path[1]] = leaf
        assert not bool(deep_step.all_finite(t))
    assert bool(deep_step.all_finite({"n": jnp.arange(3)}))
