"""Recurrent agents (``agent="rnn"``): the GRU, the episode replay, the cue-memory task, the run.

The learning tests share one compiled program (VDN, the same config and length): on
``cue-memory`` the recurrent agents reach the optimum 1 on every seed and the feed-forward ones
stay at the memoryless bound 0.5."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.marl.learner import AgentMemory, EpisodeBatch, MarlLearner, Problem, QMIXConfig, VDNConfig
from qlearn.envs.coop import CoopJaxEnv, cue_memory, longest_episode
from qlearn.planning.coop import joint_optimum, joint_policy_value
from qlearn.envs.games import MarkovGame
from qlearn.errors import QLearnError
from qlearn.train.marl.trainer import MarlTrainer
from qlearn.train.marl.episodes import greedy_evaluator

HP = dict(learning_starts=150, batch_size=16, target_update_interval=100, learning_rate=5e-3, net_arch=(16,),
          rnn_hidden_dim=16)
STEPS, CHUNK, SEEDS = 1500, 500, 6  # 500 is not a multiple of the 3-step episodes: chunks end mid-episode


def _trainer(agent="rnn", seed=0, **kw):
    return MarlTrainer("cue-memory", "vdn", steps=STEPS, seeds=SEEDS, seed=seed, chunk_steps=CHUNK, agent=agent,
                       **HP, **kw)


def _leaves(params):
    return [np.asarray(x) for x in jax.tree.leaves(params)]


@pytest.fixture(scope="module")
def rnn_run():
    return _trainer().train()


# -- the task --------------------------------------------------------------------------------
def test_cue_memory_optimum_and_memoryless_bound():
    """Optimum 1; the best of all 256 deterministic memoryless joint policies (each agent's
    action a function of its current observation) is 0.5, as the docs' argument says."""
    game = cue_memory()
    assert game.num_states == 6 and longest_episode(game) == 3
    assert joint_optimum(game, 1.0) == pytest.approx(1.0)
    obs = CoopJaxEnv(game).all_observations()[0]  # (S, n, obs_dim), the same for both agents
    classes = np.unique(np.asarray(obs[:, 0]), axis=0, return_inverse=True)[1].ravel()  # 4 observations
    assert classes.max() == 3
    best = max(joint_policy_value(game, np.stack([np.array(a)[classes], np.array(b)[classes]], 1), 1.0)
               for a in itertools.product(range(2), repeat=4) for b in itertools.product(range(2), repeat=4))
    assert best == pytest.approx(0.5)
    # the cue is seen at step 0 only: the last step's observations do not depend on it
    np.testing.assert_array_equal(np.asarray(obs[4]), np.asarray(obs[5]))
    assert not np.array_equal(np.asarray(obs[0]), np.asarray(obs[1]))


def test_longest_episode_of_the_built_in_tasks():
    assert longest_episode(ql.make("two-step")) == 2
    assert longest_episode(ql.make("coop-corridor")) == 5
    assert longest_episode(ql.make("climbing")) == 1
    loop = MarkovGame(np.ones((1, 2, 2, 1)), np.ones((2, 1, 2, 2)), name="loop")
    assert longest_episode(loop) is None
    assert longest_episode(MarkovGame(np.ones((1, 2, 2, 1)), np.ones((2, 1, 2, 2)), time_limit=7)) == 7


# -- the learner -----------------------------------------------------------------------------
def _learner(config_cls=VDNConfig, **kw):
    return MarlLearner(config_cls(agent="rnn", rnn_hidden_dim=8, **kw), Problem(2, 2, 5, 6), 100)


def _episodes(key, T=4, lengths=(4, 2)):
    """Two random episodes of T steps, of the given lengths (the rest padding)."""
    k = jax.random.split(key, 5)
    B = len(lengths)
    mask = (np.arange(T)[None] < np.array(lengths)[:, None]).astype(np.float32)
    return EpisodeBatch(jax.random.normal(k[0], (B, T + 1, 2, 5)), jax.random.normal(k[1], (B, T + 1, 6)),
                        jax.random.randint(k[2], (B, T, 2), 0, 2), jax.random.normal(k[3], (B, T)),
                        jnp.full((B, T), 0.9), jnp.asarray(mask))


def test_unroll_is_the_step_by_step_gru_from_a_zero_hidden_state():
    learner = _learner()
    params = learner.init(jax.random.PRNGKey(0)).params
    batch = _episodes(jax.random.PRNGKey(1))
    q = learner.unroll(params, batch.obs, batch.actions)  # (B, T + 1, n, A)
    for b in range(2):
        memory = learner.start_memory()
        for t in range(5):
            hidden, q_t = learner.recurrent_q(params, memory, batch.obs[b, t])
            np.testing.assert_allclose(q[b, t], q_t, rtol=1e-5, atol=1e-6)
            if t < 4:
                memory = AgentMemory(hidden, jax.nn.one_hot(batch.actions[b, t], 2))
    # the Q-values of a step depend on what came before it (the recurrence carries it)
    other = batch._replace(obs=batch.obs.at[:, 0].add(1.0))
    assert not np.allclose(learner.unroll(params, other.obs, other.actions)[:, 2], q[:, 2], atol=1e-4)


@pytest.mark.heavy
@pytest.mark.parametrize("config_cls", [VDNConfig, QMIXConfig])
def test_masked_loss_ignores_padding(config_cls):
    learner = _learner(config_cls)
    state = learner.init(jax.random.PRNGKey(0))
    batch = _episodes(jax.random.PRNGKey(1))  # episode 1 lasts 2 of 4 steps

    def loss_and_grads(b):
        (loss, _), grads = jax.value_and_grad(learner.episode_loss_fn, has_aux=True)(state.params, state.target, b)
        return float(loss), _leaves(grads)

    loss, grads = loss_and_grads(batch)
    k = jax.random.split(jax.random.PRNGKey(2), 5)
    padded = batch._replace(  # everything after episode 1's second step (its obs[2] is what it reached)
        obs=batch.obs.at[1, 3:].set(jax.random.normal(k[0], (2, 2, 5))),
        state=batch.state.at[1, 3:].set(jax.random.normal(k[1], (2, 6))),
        actions=batch.actions.at[1, 2:].set(1 - batch.actions[1, 2:]),
        reward=batch.reward.at[1, 2:].set(100.0), discount=batch.discount.at[1, 2:].set(0.0))
    loss2, grads2 = loss_and_grads(padded)
    assert loss2 == loss
    for a, b in zip(grads, grads2):
        np.testing.assert_array_equal(a, b)
    # the loss is the mean over the 6 valid steps: a valid step's reward changes it
    valid = batch._replace(reward=batch.reward.at[1, 1].add(1.0))
    assert loss_and_grads(valid)[0] != pytest.approx(loss)
    reached = batch._replace(obs=batch.obs.at[1, 2].add(1.0))  # episode 1's last next observation bootstraps
    assert loss_and_grads(reached)[0] != pytest.approx(loss)


def test_lambda_returns_by_hand():
    from qlearn.agents.marl.learner import lambda_returns

    r = jnp.array([[1.0, 2.0, 9.0]])
    v = jnp.array([[10.0, 20.0, 99.0]])
    mask = jnp.array([[1.0, 1.0, 0.0]])  # two steps, then padding
    truncated, terminated = jnp.array([[0.5, 0.5, 0.5]]), jnp.array([[0.5, 0.0, 0.5]])
    # the last valid step bootstraps on V: G_1 = 2 + 0.5·20 = 12, G_0 = 1 + 0.5(0.5·10 + 0.5·12) = 6.5
    np.testing.assert_allclose(lambda_returns(r, truncated, v, mask, 0.5)[0, :2], [6.5, 12.0])
    np.testing.assert_allclose(lambda_returns(r, terminated, v, mask, 0.5)[0, :2], [4.0, 2.0])
    np.testing.assert_allclose(lambda_returns(r, truncated, v, mask, 1.0)[0, :2], [7.0, 12.0])
    np.testing.assert_allclose(lambda_returns(r, truncated, v, mask, 0.0), r + truncated * v)
    # per agent (IQL): (B, T, n) values against (B, T, 1) rewards
    per_agent = lambda_returns(r[..., None], truncated[..., None], jnp.stack([v, 2 * v], -1), mask, 0.5)
    np.testing.assert_allclose(per_agent[0, :2, 1], [11.5, 22.0])  # 2v: G_1 = 2 + 0.5·40, G_0 = 1 + 0.5(10 + 11)
    learner = _learner(td_lambda=0.5)
    state = learner.init(jax.random.PRNGKey(0))
    batch = _episodes(jax.random.PRNGKey(1))
    one_step = _learner().episode_loss_fn(state.params, state.target, batch)[0]
    assert float(learner.episode_loss_fn(state.params, state.target, batch)[0]) != pytest.approx(float(one_step))


# -- the driver ------------------------------------------------------------------------------
def test_acting_memory_and_episode_arrays_restart_with_each_episode():
    """A chunk of 4 steps on cue-memory (3-step episodes): the first episode is in the ring, and
    the carry holds one step of the second, with the hidden state of one GRU step from zero on
    that episode's first observation (not the first episode's state carried on)."""
    t = MarlTrainer("cue-memory", "vdn", steps=4, seeds=2, chunk_steps=4, agent="rnn", exploration_initial_eps=0.0,
                    exploration_final_eps=0.0, learning_starts=100, rnn_hidden_dim=8)
    t.run_chunk()
    carry = jax.tree.map(lambda x: np.asarray(x[0]), t.carry)  # seed 0
    assert int(carry.buffer.size) == 1 and int(carry.episode_length) == 1
    first = jax.tree.map(lambda x: x[0], carry.buffer.storage)
    np.testing.assert_array_equal(first.mask, [1, 1, 1])
    assert first.obs[0, 0, 3 + first.state[0].argmax()] == 1.0  # the cue of the episode's first step
    np.testing.assert_array_equal(carry.episode.mask, [1, 0, 0])
    np.testing.assert_array_equal(carry.episode.obs[2:], 0.0)
    params = jax.tree.map(lambda x: x[0], t.carry.learner.params)
    hidden, q = t.learner.recurrent_q(params, t.learner.start_memory(), jnp.asarray(carry.episode.obs[0]))
    np.testing.assert_allclose(carry.memory.hidden, hidden, rtol=1e-6)
    np.testing.assert_array_equal(carry.memory.last_action, np.eye(2)[np.asarray(q).argmax(-1)])
    np.testing.assert_array_equal(carry.episode.actions[0], np.asarray(q).argmax(-1))


@pytest.mark.heavy
def test_rnn_agents_solve_cue_memory_and_mlp_agents_stay_at_the_memoryless_bound(rnn_run):
    assert rnn_run.optimal_return() == 1.0
    np.testing.assert_array_equal(rnn_run.greedy_return(), np.ones(SEEDS))  # 6 of 6 seeds
    assert rnn_run.metrics[-1]["greedy_return_per_seed"] == [1.0] * SEEDS
    assert "exact" in rnn_run.greedy_return_method
    assert np.all(rnn_run.episode_lengths[rnn_run.episode_lengths >= 0] == 3)
    assert [m["reward_abs_max"] for m in rnn_run.metrics] == [1.0] * (STEPS // CHUNK)  # the episode driver's too
    mlp = _trainer(agent="mlp").train().greedy_return()
    assert np.all(mlp <= 0.5) and np.sum(mlp == 0.5) >= SEEDS - 1  # 0 if the agents disagree


@pytest.mark.heavy
def test_same_seed_same_run_different_seeds_differ_and_resume_is_bit_identical(rnn_run, tmp_path):
    t = _trainer()
    t.run_chunk()
    assert int(np.asarray(t.carry.episode_length)[0]) == CHUNK % 3  # the checkpoint is mid-episode
    after_one = _leaves(t.carry.learner.params)
    t.checkpoint(tmp_path / "ck")
    resumed = MarlTrainer.restore(tmp_path / "ck").train()
    t.train()
    for run in (resumed, t.result()):
        for a, b in zip(_leaves(rnn_run.params), _leaves(run.params)):
            np.testing.assert_array_equal(a, b)
        np.testing.assert_array_equal(run.episode_returns, rnn_run.episode_returns)
    first = _leaves(rnn_run.params)[0]
    assert not np.allclose(first[0], first[1])
    other = _trainer(seed=1)
    other.run_chunk()
    assert not np.allclose(_leaves(other.carry.learner.params)[0], after_one[0])


def test_run_time_values_share_the_rnn_program(rnn_run):
    """learning_rate, γ and the ε schedule stay inputs of the rnn program: other values compile
    nothing new and give another run."""
    from qlearn.train.marl import trainer as marl

    programs = len(marl._PROGRAMS)
    hp = dict(HP, learning_rate=2e-3, gamma=0.9)
    t = MarlTrainer("cue-memory", "vdn", steps=STEPS, seeds=SEEDS, chunk_steps=CHUNK, agent="rnn",
                    exploration_final_eps=0.2, **hp)
    metrics = t.run_chunk()
    assert len(marl._PROGRAMS) == programs
    assert metrics["epsilon"] == pytest.approx(1 - 0.8 * CHUNK / (0.5 * STEPS))  # 1 -> 0.2 over 750 steps
    fresh = _trainer()
    fresh.run_chunk()
    assert not np.allclose(_leaves(t.carry.learner.params)[0], _leaves(fresh.carry.learner.params)[0])


def test_played_greedy_return_equals_policy_evaluation_for_mlp_agents():
    """The rnn agents' evaluator (playing the policy out from every start state) against the
    exact policy evaluation, on mlp agents where both apply."""
    run = ql.train("coop-corridor", algo="qmix", steps=600, seeds=3, learning_starts=50, batch_size=16,
                   net_arch=(16,), chunk_steps=600)
    played = greedy_evaluator(run.learner, run.jax_env, run.game, 0.9, 5)(run.params)
    np.testing.assert_allclose(played, run.greedy_return(0.9), rtol=1e-5)


# -- the run ---------------------------------------------------------------------------------
def test_run_methods_of_a_state_policy_refuse_recurrent_agents(rnn_run, tmp_path):
    for call in (rnn_run.greedy_policy, rnn_run.q_tot, lambda: rnn_run.predict(0), lambda: rnn_run.q_values(0)):
        with pytest.raises(QLearnError, match="recurrent .* use run.greedy_return"):
            call()
    np.testing.assert_array_equal(rnn_run.evaluate(exact=True, gamma=1.0), rnn_run.greedy_return())
    assert rnn_run.summary_extra()[0]["seeds_optimal"] == SEEDS
    rnn_run.save(tmp_path / "run")
    loaded = ql.load(tmp_path / "run")
    assert loaded.config["agent"] == "rnn"
    np.testing.assert_array_equal(loaded.greedy_return(), rnn_run.greedy_return())
    np.testing.assert_allclose(loaded.greedy_return(0.5), 0.25 * np.ones(SEEDS))  # the payoff at step 2


def test_episode_limit_cuts_a_game_without_a_bound():
    loop = MarkovGame(np.ones((1, 2, 2, 1)), np.ones((2, 1, 2, 2)), name="loop")
    with pytest.raises(QLearnError, match="no time limit and no bound on its episodes; set episode_limit"):
        ql.train(loop, algo="vdn", steps=10, agent="rnn", seeds=1)
    run = ql.train(loop, algo="vdn", steps=40, agent="rnn", episode_limit=5, learning_starts=10, batch_size=2,
                   chunk_steps=40, seeds=1)
    np.testing.assert_array_equal(run.episode_lengths[0], [5] * 8)
    np.testing.assert_array_equal(run.greedy_return(), [5.0])


@pytest.mark.parametrize("kwargs, words", [
    (dict(agent="gru"), "agent must be one of mlp, rnn, got 'gru'"),
    (dict(agent="rnn", rnn_hidden_dim=0), "rnn_hidden_dim must be an integer in"),
    (dict(agent="rnn", episode_limit=-1), "episode_limit must be an integer in"),
    (dict(episode_limit=5), "episode_limit is read only with agent='rnn'"),
    (dict(td_lambda=0.8), "td_lambda is read only with agent='rnn'"),
    (dict(agent="rnn", td_lambda=1.5), "td_lambda must be a number in"),
    (dict(agent="rnn", episode_limit=5), "'two-step' ends within 2 steps, so leave episode_limit at 0"),
])
def test_bad_options_are_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        ql.train("two-step", algo="qmix", steps=10, **kwargs)


def test_cli_flags(cli):
    r = cli("train", "cue-memory", "--algo", "qmix", "--agent", "gru", "--steps", "10")
    assert r.code == 2 and "agent must be one of mlp, rnn" in r.err
    helped = cli("train", "--algo", "qmix", "--help")
    assert "--agent" in helped.out and "--rnn-hidden-dim" in helped.out and "--episode-limit" in helped.out

