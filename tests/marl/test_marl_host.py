"""The host loop on PettingZoo parallel envs: the built-in games' own PettingZoo exports."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError

pytest.importorskip("pettingzoo")

HP = dict(net_arch=(16,), batch_size=16, learning_starts=50, target_update_interval=50, exploration_final_eps=1.0,
          learning_rate=5e-3)


def test_host_loop_on_the_two_step_export(tmp_path):
    run = ql.train("pettingzoo:two-step", algo="vdn", steps=300, seeds=2, **HP)
    assert run.kind == "marl" and run.env == "pettingzoo:two-step"
    assert list(run.num_episodes) == [150, 150] and np.all(run.episode_lengths == 2)
    assert set(np.unique(run.episode_returns)) <= {0.0, 1.0, 7.0, 8.0}
    assert run.metrics[-1]["loss"] is not None and run.metrics[-1]["loss"] > 0
    # only the second step pays, so the largest |reward| is the largest episode return
    assert max(m["reward_abs_max"] for m in run.metrics) == np.nanmax(run.episode_returns)
    ev = run.evaluate_episodes(2)
    assert ev.shape == (2, 2) and set(np.unique(ev)) <= {0.0, 1.0, 7.0, 8.0}
    run.save(tmp_path / "r")
    loaded = ql.load(tmp_path / "r")
    np.testing.assert_array_equal(loaded.evaluate_episodes(2), ev)
    np.testing.assert_array_equal(loaded.predict(np.eye(3)[[0, 0]]), run.predict(np.eye(3)[[0, 0]]))


def test_host_checkpoint_restores_the_learner(tmp_path):
    from qlearn.train.marl.trainer import MarlTrainer

    t = MarlTrainer("pettingzoo:two-step", "vdn", steps=300, seeds=2, chunk_steps=150, **HP)
    t.run_chunk()
    t.checkpoint(tmp_path / "ck")
    back = MarlTrainer.restore(tmp_path / "ck")
    assert back.step == 150
    import jax

    for a, b in zip(jax.tree.leaves(t.carry.agent), jax.tree.leaves(back.carry.agent)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert back.train().steps == 300


@pytest.mark.heavy
def test_host_resume_mid_episode_is_bit_identical(tmp_path):
    """An odd chunk stops inside a two-step episode: the resumed run replays the logged actions,
    continues that episode and ends bit for bit as the uninterrupted run."""
    import jax

    from qlearn.train.marl.trainer import MarlTrainer

    kw = dict(steps=301, seeds=2, chunk_steps=151, **HP)
    whole = MarlTrainer("pettingzoo:two-step", "qmix", **kw).train()
    t = MarlTrainer("pettingzoo:two-step", "qmix", **kw)
    t.run_chunk()
    assert np.all(t.carry.episode_length == 1)  # mid-episode at the checkpoint
    t.checkpoint(tmp_path / "ck")
    back = MarlTrainer.restore(tmp_path / "ck")
    np.testing.assert_array_equal(back.carry.obs, t.carry.obs)
    np.testing.assert_array_equal(back.carry.episode_length, t.carry.episode_length)
    run = back.train()
    for a, b in zip(jax.tree.leaves(whole.params), jax.tree.leaves(run.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(run.num_episodes, whole.num_episodes)
    np.testing.assert_array_equal(run.episode_returns, whole.episode_returns)


def test_third_party_env_mpe2_simple_spread_resumes_bit_identical(tmp_path):
    """A PettingZoo env qlearn did not write (MPE's simple_spread, 3 agents, 18-dim observations,
    25-step episodes): made by name, trained, checkpointed mid-episode and resumed bit for bit."""
    pytest.importorskip("mpe2")
    import jax

    from qlearn.train.marl.trainer import MarlTrainer

    env = ql.make("pettingzoo:mpe2.simple_spread_v4")
    assert env.possible_agents == ["agent_0", "agent_1", "agent_2"]
    kw = dict(steps=40, seeds=1, chunk_steps=20, net_arch=(16,), batch_size=8, learning_starts=10,
              target_update_interval=10)
    whole = MarlTrainer(env, "vdn", **kw).train()
    assert whole.env == "pettingzoo:mpe2.simple_spread_v4" and whole.problem.n_agents == 3
    assert list(whole.num_episodes) == [1] and whole.episode_lengths[0, 0] == 25
    assert whole.episode_returns[0, 0] < 0  # simple_spread pays minus the distances to the landmarks
    t = MarlTrainer(env, "vdn", **kw)
    t.run_chunk()
    t.checkpoint(tmp_path / "ck")
    run = MarlTrainer.restore(tmp_path / "ck").train()  # by name: no env= needed
    for a, b in zip(jax.tree.leaves(whole.params), jax.tree.leaves(run.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(run.episode_returns, whole.episode_returns)


def test_host_bad_envs():
    with pytest.raises(QLearnError, match="cannot import PettingZoo module 'no_such_module'"):
        ql.train("pettingzoo:no_such_module", algo="qmix", steps=10, seeds=1)
    with pytest.raises(QLearnError, match="pays its agents differently"):
        ql.train(ql.make("chicken"), algo="qmix", steps=10, seeds=1)
    one = ql.make("gridworld")
    with pytest.raises(QLearnError, match="single-agent env"):
        ql.train(one, algo="vdn", steps=10, seeds=1)


@pytest.mark.heavy
def test_host_loop_reuses_its_programs_across_run_time_values():
    """A second PettingZoo run that changes only the run-time values (learning rate, γ, the ε
    schedule) compiles nothing and gives the numbers of a run whose programs were compiled for
    it alone (so it learns and acts with its own values, not the first run's)."""
    import jax

    from qlearn.train.marl import host as marl_host

    hp = dict(HP, exploration_final_eps=0.5)
    other = dict(hp, learning_rate=1e-3, gamma=0.9, exploration_initial_eps=0.0, exploration_final_eps=0.0)

    def train(kw):
        return ql.train("pettingzoo:two-step", algo="qmix", steps=300, seeds=2, **kw)

    saved = dict(marl_host._PROGRAMS)
    marl_host._PROGRAMS.clear()
    try:
        alone = train(other)
        marl_host._PROGRAMS.clear()
        first = train(hp)
        (programs,) = marl_host._PROGRAMS.values()
        second = train(other)
        assert len(marl_host._PROGRAMS) == 1
        assert programs.act._cache_size() == 1 and programs.learn._cache_size() == 1
    finally:
        marl_host._PROGRAMS.clear()
        marl_host._PROGRAMS.update(saved)
    for a, b in zip(jax.tree.leaves(second.params), jax.tree.leaves(alone.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(second.episode_returns, alone.episode_returns)
    assert not np.array_equal(second.episode_returns, first.episode_returns)


RNN = dict(HP, agent="rnn", rnn_hidden_dim=16)


@pytest.mark.heavy
def test_host_loop_rnn_agents_learn_the_two_step_export_and_resume_mid_episode(tmp_path):
    """Recurrent agents on the host loop: 2-step episodes (the export's bound) in the episode
    ring, QMIX at the optimum 8 from ε = 1 data, and a resume inside an episode (the GRUs'
    memory and the episode in progress in the checkpoint) bit for bit."""
    import jax

    from qlearn.train.marl.trainer import MarlTrainer

    kw = dict(steps=1501, seeds=2, chunk_steps=751, **RNN)
    whole = MarlTrainer("pettingzoo:two-step", "qmix", **kw)
    assert whole.episode_len == 2
    whole_run = whole.train()
    np.testing.assert_array_equal(whole_run.evaluate_episodes(3), np.full((2, 3), 8.0))
    ring = whole.carry.agent.buffer
    assert int(np.asarray(ring.size)[0]) == 751  # two chunks of 751 steps: 751 episodes of 2 steps
    np.testing.assert_array_equal(np.asarray(ring.storage.mask[0, :751]), 1.0)
    np.testing.assert_array_equal(np.asarray(ring.storage.state[0, :751, 0]).argmax(-1), 0)  # each starts in 1
    # the run ends with an episode: the next one starts from zero memory and an empty episode
    np.testing.assert_array_equal(np.asarray(whole.carry.agent.memory.hidden), 0.0)
    np.testing.assert_array_equal(np.asarray(whole.carry.agent.episode.mask), 0.0)
    t = MarlTrainer("pettingzoo:two-step", "qmix", **kw)
    t.run_chunk()
    assert np.all(t.carry.episode_length == 1) and np.all(np.asarray(t.carry.agent.length) == 1)
    assert np.any(np.asarray(t.carry.agent.memory.hidden) != 0)
    t.checkpoint(tmp_path / "ck")
    run = MarlTrainer.restore(tmp_path / "ck").train()
    for a, b in zip(jax.tree.leaves(whole_run.params), jax.tree.leaves(run.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(run.episode_returns, whole_run.episode_returns)


def test_host_loop_rnn_needs_a_bound_on_the_episodes():
    from qlearn.envs.games import MarkovGame

    loop = MarkovGame(np.ones((1, 2, 2, 1)), np.ones((2, 1, 2, 2)), name="loop").as_pettingzoo()
    with pytest.raises(QLearnError, match="states no bound on their length .* set episode_limit"):
        ql.train(loop, algo="vdn", steps=10, agent="rnn", seeds=1)
    run = ql.train(loop, algo="vdn", steps=30, agent="rnn", episode_limit=3, batch_size=2, learning_starts=5, seeds=1)
    np.testing.assert_array_equal(run.episode_lengths[0], [3] * 10)  # cut at episode_limit by the loop
    with pytest.raises(QLearnError, match="leave episode_limit at 0"):
        ql.train("pettingzoo:two-step", algo="vdn", steps=10, agent="rnn", episode_limit=4, seeds=1)
