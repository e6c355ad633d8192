"""The marl trainer: seeds, determinism, checkpoints, save/load, the replayed items, the run.

Every test uses the same algo, config and length, so one compiled program serves them all."""

from __future__ import annotations

import warnings

import jax
import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError
from qlearn.train.marl.trainer import MarlTrainer

HP = dict(net_arch=(16,), batch_size=16, learning_starts=50, target_update_interval=50, exploration_final_eps=1.0,
          learning_rate=5e-3)
STEPS, CHUNK = 600, 200


def _trainer(seeds=3, seed=0, **kw):
    return MarlTrainer("two-step", "qmix", steps=STEPS, seeds=seeds, seed=seed, chunk_steps=CHUNK, **HP, **kw)


def _leaves(params):
    return [np.asarray(x) for x in jax.tree.leaves(params)]


@pytest.fixture(scope="module")
def finished():
    return _trainer().train()


def test_same_seed_same_run_different_seeds_differ(finished):
    again = _trainer().train()
    for a, b in zip(_leaves(finished.params), _leaves(again.params)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(finished.episode_returns, again.episode_returns)
    first = _leaves(finished.params)[0]
    assert not np.allclose(first[0], first[1]) and not np.allclose(first[1], first[2])
    other = _trainer(seed=1).train()
    assert not np.allclose(_leaves(other.params)[0], first)


def test_run_shape_and_exact_greedy_return(finished):
    run = finished
    assert run.kind == "marl" and run.seeds == 3 and run.steps == STEPS
    # each episode is 2 steps: 300 per seed, returns of the payoffs only
    assert list(run.num_episodes) == [300, 300, 300]
    assert set(np.unique(run.episode_returns)) <= {0.0, 1.0, 7.0, 8.0}
    assert np.all(run.episode_lengths == 2)
    values = run.greedy_return()
    assert values.shape == (3,) and set(values) <= {0.0, 1.0, 7.0, 8.0}
    assert run.optimal_return() == 8.0
    np.testing.assert_array_equal(run.evaluate(exact=True, gamma=1.0), values)
    assert run.greedy_policy().shape == (3, 3, 2)
    assert run.q_tot().shape == (3, 2, 2)
    assert run.predict(0).shape == (2,)
    assert [m["step"] for m in run.metrics] == [200, 400, 600]
    assert run.metrics[-1]["greedy_return_per_seed"] == values.tolist()


def test_checkpoint_resume_is_bit_identical(finished, tmp_path):
    t = _trainer()
    t.run_chunk()
    t.checkpoint(tmp_path / "ck")
    resumed = MarlTrainer.restore(tmp_path / "ck")
    assert resumed.step == CHUNK
    run = resumed.train()
    for a, b in zip(_leaves(finished.params), _leaves(run.params)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(finished.episode_returns, run.episode_returns)


def test_save_and_load(finished, tmp_path):
    finished.save(tmp_path / "run")
    loaded = ql.load(tmp_path / "run")
    assert loaded.algo == "qmix" and loaded.env == "two-step"
    np.testing.assert_array_equal(loaded.greedy_return(), finished.greedy_return())
    np.testing.assert_allclose(loaded.q_tot(1), finished.q_tot(1))


def test_replayed_items_stop_bootstrapping_at_the_end_of_an_episode():
    t = _trainer()
    t.run_chunk()
    store = t.carry.buffer.storage  # seed axis first
    first = np.asarray(store.state[0, :CHUNK]).argmax(-1)  # states 0 (first step) and 1, 2 (second)
    discount = np.asarray(store.discount[0, :CHUNK])
    np.testing.assert_allclose(discount[first == 0], 0.99)
    np.testing.assert_array_equal(discount[first > 0], 0.0)
    nxt = np.asarray(store.next_state[0, :CHUNK]).argmax(-1)
    acts = np.asarray(store.actions[0, :CHUNK])
    np.testing.assert_array_equal(nxt[first == 0], 1 + acts[first == 0, 0])  # agent 0 picks 2A / 2B
    # the true next state of a last step (not the next episode's first): what a truncated
    # transition bootstraps from
    np.testing.assert_array_equal(nxt[first > 0], first[first > 0])
    rewards = np.asarray(store.reward[0, :CHUNK])
    in_2b = first == 2
    np.testing.assert_array_equal(rewards[in_2b], np.array([[0, 1], [1, 8]])[acts[in_2b, 0], acts[in_2b, 1]])


def test_bad_hyperparameters_are_one_sentence():
    with pytest.raises(QLearnError, match="mixing_embed_dim"):
        ql.train("two-step", algo="qmix", steps=10, mixing_embed_dim=0, seeds=1)
    with pytest.raises(QLearnError, match="Unknown hyperparameter of vdn 'mixing_embed_dim'"):
        ql.train("two-step", algo="vdn", steps=10, mixing_embed_dim=8, seeds=1)
    with pytest.raises(QLearnError, match="takes a steps budget"):
        ql.train("two-step", algo="qmix", episodes=10, seeds=1)
    with pytest.raises(QLearnError, match="exploration_final_eps must be a number in"):
        ql.train("two-step", algo="idqn", steps=10, exploration_final_eps=1.5, seeds=1)


def test_run_time_values_share_the_program_and_give_the_run_own_compile_gives(finished):
    """learning_rate, γ and the ε schedule are inputs of the compiled chunk (MarlConfig.run_time):
    a run with other values compiles nothing new, and its numbers are those of a program
    compiled for it alone."""
    from qlearn.train.marl import trainer as marl

    other = dict(HP, learning_rate=2e-3, gamma=0.9, exploration_final_eps=0.2, exploration_fraction=0.3)
    programs = len(marl._PROGRAMS)
    shared = MarlTrainer("two-step", "qmix", steps=STEPS, seeds=3, chunk_steps=CHUNK, **other).train()
    assert len(marl._PROGRAMS) == programs  # the cached program of `finished` served
    assert shared.metrics[-1]["epsilon"] == pytest.approx(0.2)
    saved = dict(marl._PROGRAMS)
    marl._PROGRAMS.clear()
    try:
        alone = MarlTrainer("two-step", "qmix", steps=STEPS, seeds=3, chunk_steps=CHUNK, **other).train()
    finally:
        marl._PROGRAMS.update(saved)
    for a, b in zip(_leaves(shared.params), _leaves(alone.params)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(shared.episode_returns, alone.episode_returns)
    assert not np.array_equal(_leaves(shared.params)[0], _leaves(finished.params)[0])


class _MPEClock:
    """A stand-in JAX env with MPE's clock (the step count is tested before it is incremented,
    so an episode lasts max_steps + 1 steps), paying -1 per step, observed as two-step's state 0."""

    max_steps = 5

    def reset(self, key):
        import jax.numpy as jnp

        return jnp.zeros((), jnp.int32), jnp.zeros((2, 3)).at[:, 0].set(1.0), jnp.zeros((3,))

    def step(self, key, t, actions):
        import jax.numpy as jnp

        obs = jnp.zeros((2, 3)).at[:, 0].set(1.0)
        return t + 1, obs, jnp.zeros((3,)), jnp.float32(-1.0), jnp.zeros((), bool), t >= self.max_steps, obs, jnp.zeros(3)


def test_jax_env_evaluation_plays_the_envs_last_step(finished):
    """evaluate on a JaxMARL env plays all max_steps + 1 steps of an MPE episode (it once stopped
    one short, leaving out the last step's reward) and nothing after the episode's end."""
    from types import SimpleNamespace

    from qlearn.train.marl.run import evaluate_jax

    run = SimpleNamespace(jax_env=_MPEClock(), learner=finished.learner, params=finished.params)
    np.testing.assert_array_equal(evaluate_jax(run, 2), np.full((3, 2), -6.0))
    np.testing.assert_array_equal(evaluate_jax(run, 2, max_steps=4), np.full((3, 2), -4.0))


def test_value_bound_warning_by_hand():
    """|Q| ≤ R / (1 − γ) for rewards within ±R (R times the longest episode at γ = 1); a mean
    Q_tot more than ten times that, or NaN, is a diverged TD iteration."""
    from qlearn.agents.marl.learner import QMIXConfig, VDNConfig
    from qlearn.train.marl.trainer import value_bound_warning

    qmix, other = QMIXConfig.divergence_hint, VDNConfig.divergence_hint

    message = value_bound_warning("qmix", qmix, [-5.0, 1.2e12], 1.53, 0.99, 26, 30000)
    assert "1.2e+12 on seed 1 by env step 30000" in message and "|Q| ≤ 153 at gamma 0.99" in message
    assert "mixer_weights='softmax'" in message
    assert value_bound_warning("qmix", qmix, [-5.0, -1500.0], 1.53, 0.99, 26, 1000) is None  # within 10 × 153
    assert value_bound_warning("vdn", other, [-1600.0], 1.53, 0.99, 26, 1000) is not None
    assert value_bound_warning("vdn", other, [200.0, 5.0], 1.0, [1.0, 0.5], 26, 10) is None  # 10 × 26; 10 × 2
    message = value_bound_warning("vdn", other, [5.0, 200.0], 1.0, [1.0, 0.5], 26, 10)
    assert "on seed 1" in message and "|Q| ≤ 2 at gamma 0.5" in message and "learning_rate" in message
    assert value_bound_warning("idqn", other, [float("nan")], 1.0, 0.9, 5, 10) is not None
    # no reward seen yet (a sparse task's first chunks): no scale, no warning, whatever the values
    assert value_bound_warning("vdn", other, [0.3, 50.0], 0.0, 0.99, 26, 2000) is None
    # tiny rewards: freshly initialised values (|Q| ~ 1) are not a divergence; the limit is ≥ 10
    assert value_bound_warning("vdn", other, [0.8], 1e-3, 0.9, 26, 2000) is None
    assert value_bound_warning("vdn", other, [11.0], 1e-3, 0.9, 26, 2000) is not None


def test_trainer_reports_its_largest_reward_and_warns_once_when_values_run_away(finished):
    from qlearn.errors import QLearnWarning

    # two-step pays only at its second step: the largest |reward| is the largest episode return
    assert max(m["reward_abs_max"] for m in finished.metrics) == np.nanmax(finished.episode_returns) == 8.0
    t = _trainer()
    run = t._run

    def inflated(*args):  # the same program, its Q_tot reported a million times larger
        carry, summary = run(*args)
        return carry, dict(summary, q_tot_mean=summary["q_tot_mean"] * 1e6)

    with warnings.catch_warnings():
        warnings.simplefilter("error", QLearnWarning)
        t.run_chunk()  # the real values: no warning
    t._run = inflated
    with pytest.warns(QLearnWarning, match="its TD iteration has diverged"):
        t.run_chunk()
    with warnings.catch_warnings():
        warnings.simplefilter("error", QLearnWarning)
        t.run_chunk()  # once per run
