"""n-step returns for the continuous agents (NAF, DDPG, TD3): the actor's items by hand, with a
termination and a truncation inside the window; the same items out of a whole jitted Pendulum
run, checked against the 1-step run of the same seed; the schedule; determinism and resume.

The learner side (TD3's clipped double-Q target with γ^n from these items): ``test_td3_update.py``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.deep.continuous import ContinuousConfig, from_env, make_actor, train_schedule
from qlearn.agents.deep.protocol import Transition
from qlearn.agents.deep.td3 import TD3Config
from qlearn.envs.spec import Box, EnvSpec
from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import DeepTrainer, train_deep

SPEC = EnvSpec((2,), "float32", Box([-1.0, 0.0], [3.0, 0.5], (2,)))
LOW, HIGH = np.array([-1.0, 0.0], np.float32), np.array([3.0, 0.5], np.float32)
GAMMA = 0.9

# Five vector steps of two envs. Env 0 terminates at step 1 (a new episode from step 2); env 1
# is truncated at step 3 (bootstraps from its true next observation there).
REWARDS = np.array([[1.0, 0.5], [2.0, -1.0], [3.0, 2.0], [4.0, 1.0], [5.0, 3.0]], np.float32)
TERMINATED = np.array([[0, 0], [1, 0], [0, 0], [0, 0], [0, 0]], bool)
TRUNCATED = np.array([[0, 0], [0, 0], [0, 0], [0, 1], [0, 0]], bool)
ACTIONS = np.array([[[-1.0, 0.5], [3.0, 0.0]], [[1.0, 0.25], [0.0, 0.1]], [[2.0, 0.4], [-0.5, 0.3]],
                    [[0.5, 0.05], [2.5, 0.45]], [[1.5, 0.2], [-1.0, 0.5]]], np.float32)


def obs_at(k):  # (2 envs, 2): the observation of vector step k
    return np.array([[k, 0.0], [k, 1.0]], np.float32)


def next_obs_at(k):  # the true next observation of step k (before any reset)
    return obs_at(k) + np.float32(0.5)


# By hand, per item (vector step 2, 3, 4 → starts 0, 1, 2), per env: (G, discount, bootstrap obs row).
WANT = {
    2: [(1 + 0.9 * 2, 0.0, next_obs_at(1)[0]),                     # env 0: terminal at step 1, m = 2
        (0.5 + 0.9 * -1 + 0.81 * 2, 0.729, next_obs_at(2)[1])],    # env 1: the full 3 steps
    3: [(2.0, 0.0, next_obs_at(1)[0]),                             # env 0: starts on the terminal step, m = 1
        (-1 + 0.9 * 2 + 0.81 * 1, 0.729, next_obs_at(3)[1])],      # env 1: truncated at step 3, m = 3, bootstraps
    4: [(3 + 0.9 * 4 + 0.81 * 5, 0.729, next_obs_at(4)[0]),        # env 0: a new episode, full window
        (2 + 0.9 * 1, 0.81, next_obs_at(3)[1])],                   # env 1: truncated at its 2nd step, m = 2
}


def _observe_all(n):
    config = ContinuousConfig(gamma=GAMMA, num_envs=2, n_step=n)
    actor = make_actor(config, SPEC, "td3", None)
    state = actor.init(jax.random.PRNGKey(0))
    out = []
    for k in range(5):
        tr = Transition(jnp.asarray(obs_at(k)), jnp.asarray(ACTIONS[k]), jnp.asarray(REWARDS[k]),
                        jnp.asarray(TERMINATED[k]), jnp.asarray(TRUNCATED[k]), jnp.asarray(next_obs_at(k)))
        state, item, valid = jax.jit(actor.observe)(state, tr, jnp.int32(k))
        out.append((jax.tree.map(np.asarray, item), bool(valid)))
    return out


def test_three_step_items_by_hand_with_a_terminal_and_a_truncation_inside():
    out = _observe_all(3)
    assert [valid for _, valid in out] == [False, False, True, True, True]  # the window is full from step 2 on
    for k, want in WANT.items():
        item, _ = out[k]
        start = k - 2
        np.testing.assert_array_equal(item.obs, obs_at(start))
        np.testing.assert_allclose(item.action, np.asarray(from_env(jnp.asarray(ACTIONS[start]), LOW, HIGH)), atol=1e-6)
        for e, (g, disc, boot) in enumerate(want):
            assert item.reward[e] == pytest.approx(g, rel=1e-6), (k, e)
            assert item.discount[e] == pytest.approx(disc, rel=1e-6), (k, e)
            np.testing.assert_array_equal(item.next_obs[e], boot, err_msg=f"step {k}, env {e}")


def test_one_step_items_are_the_transitions():
    out = _observe_all(1)
    assert all(valid for _, valid in out)
    for k, (item, _) in enumerate(out):
        np.testing.assert_array_equal(item.reward, REWARDS[k])
        np.testing.assert_allclose(item.discount, GAMMA * (1 - TERMINATED[k]), rtol=1e-6)
        np.testing.assert_array_equal(item.next_obs, next_obs_at(k))


def test_no_training_round_before_the_window_is_full():
    config = ContinuousConfig(n_step=4, learning_starts=0)
    train_now = train_schedule(config)
    assert [bool(train_now(jnp.int32(s))) for s in range(6)] == [False, False, False, True, True, True]
    assert bool(train_schedule(ContinuousConfig(learning_starts=0))(jnp.int32(0)))


@pytest.mark.parametrize("value", [0, -2, 1.5, "3"])
def test_n_step_must_be_a_positive_integer(value):
    with pytest.raises(QLearnError, match=r"^n_step must be an integer in \[1, inf\], got "):
        TD3Config(n_step=value)


# -- through the jitted driver on gymnax Pendulum-v1 -------------------------------------------
# No training (learning_starts beyond the run): the actions are the uniform warm-up draws,
# which do not depend on n, so the 1-step run of the same seed gives every reward. 210 steps
# cross Pendulum's 200-step time limit, so the items starting at steps 198 and 199 are cut by
# the truncation (m = 2 and 1) and bootstrap from the observation at the limit.
GAMMA_PENDULUM = 0.98  # the zoo's (qlearn's default)
STORE = dict(steps=210, seeds=1, seed=5, chunk_steps=210, learning_starts=10_000, buffer_size=512, net_arch=(8,),
             batch_size=8)


def _buffer(n):
    trainer = DeepTrainer("Pendulum-v1", "td3", n_step=n, **STORE)
    trainer.train()
    replay = trainer.carry.agent.replay
    return jax.tree.map(lambda x: np.asarray(x[0]), replay.storage), int(replay.size[0])


def test_jitted_pendulum_items_are_the_n_step_returns_of_the_one_step_run():
    one, size1 = _buffer(1)
    three, size3 = _buffer(3)
    assert (size1, size3) == (210, 208)
    r, nxt = one.reward[:210], one.next_obs[:210]
    np.testing.assert_allclose(one.discount[:210], GAMMA_PENDULUM, rtol=1e-6)  # no terminal in Pendulum
    for t in range(208):
        m = min(3, 200 - t) if t < 200 else 3  # the time limit ends the first episode after step 199
        g = sum(GAMMA_PENDULUM**k * r[t + k] for k in range(m))
        assert three.reward[t] == pytest.approx(g, rel=1e-5, abs=1e-5), t
        assert three.discount[t] == pytest.approx(GAMMA_PENDULUM**m, rel=1e-6), t
        np.testing.assert_array_equal(three.next_obs[t], nxt[t + m - 1], err_msg=str(t))
        np.testing.assert_array_equal(three.obs[t], one.obs[t])
        np.testing.assert_array_equal(three.action[t], one.action[t])
    assert [min(3, 200 - t) for t in (197, 198, 199)] == [3, 2, 1]


# -- training with n-step: determinism, seeds, resume ------------------------------------------
RUN = dict(steps=240, seeds=2, chunk_steps=120, n_step=3, learning_starts=60, buffer_size=500, net_arch=(16,),
           batch_size=16)


@pytest.mark.parametrize("algo", ["td3", "naf"])
def test_n_step_runs_are_deterministic_and_seeds_differ(algo):
    run = train_deep("Pendulum-v1", algo, seed=2, **RUN)
    again = train_deep("Pendulum-v1", algo, seed=2, **RUN)
    for a, b in zip(jax.tree.leaves(run.params), jax.tree.leaves(again.params)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    assert any(not np.array_equal(np.asarray(a)[0], np.asarray(a)[1]) for a in jax.tree.leaves(run.params))
    assert run.metrics[-1]["step"] == 240 and np.isfinite(run.metrics[-1]["return_mean"])
    assert run.config["n_step"] == 3


@pytest.mark.heavy
def test_n_step_checkpoint_resume_is_bit_identical(tmp_path):
    kw = dict(RUN, seed=4)
    full = DeepTrainer("Pendulum-v1", "td3", **kw)  # the compiled programs of the test above
    full.train()
    part = DeepTrainer("Pendulum-v1", "td3", **kw)
    part.run_chunk()
    window = np.asarray(part.carry.agent.actor.window.reward)
    assert window.shape == (2, 3, 1) and np.all(window != 0)  # the window is part of the checkpoint
    part.checkpoint(tmp_path / "ck")
    resumed = DeepTrainer.restore(tmp_path / "ck")
    resumed.train()
    for a, b in zip(jax.tree.leaves(full.carry), jax.tree.leaves(resumed.carry)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
