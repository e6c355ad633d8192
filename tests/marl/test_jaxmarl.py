"""JaxMARL envs in the jitted driver (skipped without the jaxmarl extra)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError

pytest.importorskip("jaxmarl")

NAME = "jaxmarl:MPE_simple_spread_v3"


def test_adapter_keeps_the_true_last_observation_and_truncates_at_max_steps():
    from qlearn.envs.jaxmarl_adapter import JaxMarlEnv

    env = JaxMarlEnv("MPE_simple_spread_v3")
    assert (env.n_agents, env.num_actions, env.obs_dim, env.state_dim) == (3, 5, 18, 54)
    state, obs, gs = env.reset(jax.random.PRNGKey(0))
    step = jax.jit(env.step)
    # JaxMARL's MPE tests the step count before incrementing it: episodes last max_steps + 1 steps
    for t in range(env.max_steps + 1):
        state, obs, gs, r, term, trunc, nobs, ngs = step(jax.random.PRNGKey(t), state, jnp.zeros(3, jnp.int32))
        assert bool(trunc) == (t == env.max_steps) and not bool(term)
    assert float(r) < 0  # simple_spread pays minus the distances to the landmarks
    assert not np.allclose(np.asarray(nobs), np.asarray(obs))  # last observation vs the next episode's first
    np.testing.assert_array_equal(np.asarray(ngs), np.asarray(nobs).reshape(-1))


@pytest.mark.slow  # about 100 s on a loaded two-core machine, nearly all compiling MPE into the chunk
def test_train_save_load_evaluate(tmp_path):
    run = ql.train(NAME, algo="qmix", steps=300, seeds=2, learning_starts=50, batch_size=16, net_arch=(16,))
    assert run.env == NAME and list(run.num_episodes) == [11, 11]  # 26-step episodes
    assert np.all(run.episode_returns < 0) and np.all(run.episode_lengths == 26)
    ev = run.evaluate_episodes(3)
    assert ev.shape == (2, 3) and np.all(ev < 0)
    run.save(tmp_path / "r")
    np.testing.assert_allclose(ql.load(tmp_path / "r").evaluate_episodes(3), ev, rtol=1e-6)
    with pytest.raises(QLearnError, match="no exact oracle"):
        run.greedy_return()


def test_unknown_jaxmarl_env():
    with pytest.raises(QLearnError, match="JaxMARL has no env 'nope'"):
        ql.train("jaxmarl:nope", algo="vdn", steps=10, seeds=1)


@pytest.mark.slow
def test_jaxmarl_checkpoint_resume_is_bit_identical(tmp_path):
    from qlearn.train.marl.trainer import MarlTrainer

    hp = dict(learning_starts=50, batch_size=16, net_arch=(16,))
    whole = MarlTrainer(NAME, "vdn", steps=200, seeds=2, chunk_steps=100, **hp).train()
    t = MarlTrainer(NAME, "vdn", steps=200, seeds=2, chunk_steps=100, **hp)
    t.run_chunk()
    t.checkpoint(tmp_path / "ck")
    run = MarlTrainer.restore(tmp_path / "ck").train()
    for a, b in zip(jax.tree.leaves(whole.params), jax.tree.leaves(run.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(whole.episode_returns, run.episode_returns)


@pytest.mark.slow  # compiling MPE into the episode-replay chunk
def test_rnn_agents_replay_26_step_episodes(tmp_path):
    from qlearn.train.marl.trainer import MarlTrainer

    t = MarlTrainer(NAME, "vdn", steps=260, seeds=2, agent="rnn", train_freq=26, learning_starts=52, batch_size=4,
                    rnn_hidden_dim=16)
    assert t.episode_len == 26  # max_steps + 1
    run = t.train()
    assert list(run.num_episodes) == [10, 10] and np.all(run.episode_lengths == 26)
    store = t.carry.buffer.storage
    np.testing.assert_array_equal(np.asarray(store.mask[:, :10]), 1.0)  # every episode fills all 26 steps
    assert int(np.asarray(t.carry.buffer.size)[0]) == 10
    ev = run.evaluate_episodes(2)
    assert ev.shape == (2, 2) and np.all(ev < 0)
    with pytest.raises(QLearnError, match="recurrent"):
        run.predict(np.zeros((3, 18)))
