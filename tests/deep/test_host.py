"""The Gymnasium host loop: autoreset (SAME_STEP), terminated vs truncated, same agent functions."""

import gymnasium as gym
import jax
import numpy as np
import pytest

from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import DeepTrainer, train_deep


class Counter(gym.Env):
    """obs = [t]; reward = t after the step; terminates when t reaches ``end``."""

    observation_space = gym.spaces.Box(-1e3, 1e3, (1,), np.float32)
    action_space = gym.spaces.Discrete(2)

    def __init__(self, end=3, nan_after=None):
        self.end, self.nan_after, self.t, self.total = end, nan_after, 0, 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        self.total += 1
        reward = float(self.t)
        if self.nan_after is not None and self.total > self.nan_after:
            reward = float("nan")
        return np.array([self.t], np.float32), reward, self.t >= self.end, False, {}


HOST = dict(net_arch=(8,), buffer_size=64, learning_starts=10**6, chunk_steps=10, gamma=0.5, n_step=1)


def _storage(trainer):
    return jax.tree.map(lambda x: np.asarray(x[0]), trainer.carry.agent.replay.storage)


def test_termination_stores_final_obs_and_no_bootstrap():
    tr = DeepTrainer(Counter(end=3), "dqn", steps=10, **HOST)
    tr.run_chunk()
    st = _storage(tr)
    np.testing.assert_array_equal(st.obs[:7, 0], [0, 1, 2, 0, 1, 2, 0])
    np.testing.assert_array_equal(st.next_obs[:7, 0], [1, 2, 3, 1, 2, 3, 1])  # 3 = the true final obs
    np.testing.assert_allclose(st.discount[:7], [0.5, 0.5, 0.0, 0.5, 0.5, 0.0, 0.5])
    np.testing.assert_array_equal(st.reward[:7], [1, 2, 3, 1, 2, 3, 1])
    np.testing.assert_array_equal(tr.result().episode_returns[0, :3], [6, 6, 6])


def test_truncation_bootstraps():
    env = gym.wrappers.TimeLimit(Counter(end=100), max_episode_steps=2)
    tr = DeepTrainer(env, "dqn", steps=6, **HOST)
    tr.run_chunk()
    st = _storage(tr)
    np.testing.assert_array_equal(st.next_obs[:6, 0], [1, 2, 1, 2, 1, 2])
    np.testing.assert_allclose(st.discount[:6], 0.5)  # a time limit is not a terminal state


def test_n_step_window_in_host_loop():
    tr = DeepTrainer(Counter(end=3), "dqn", steps=10, **{**HOST, "n_step": 2})
    tr.run_chunk()
    st = _storage(tr)
    # windows start at t=0: (r1 + .5 r2, γ²), (r2 + .5 r3 terminal -> 0), (r3 only, terminal), ...
    np.testing.assert_allclose(st.reward[:4], [2.0, 3.5, 3.0, 2.0])
    np.testing.assert_allclose(st.discount[:4], [0.25, 0.0, 0.0, 0.25])
    np.testing.assert_array_equal(st.next_obs[:4, 0], [2, 3, 3, 2])


def test_host_nan_stops_with_step():
    with pytest.raises(QLearnError, match="diverged between env steps 0 and 10"):
        train_deep(Counter(end=5, nan_after=3), "dqn", steps=20, **{**HOST, "learning_starts": 2, "batch_size": 2, "train_freq": 1})


def test_gymnasium_by_name_trains_and_evaluates():
    run = train_deep(
        "gymnasium:CartPole-v1", "dqn", steps=300, seeds=2, chunk_steps=150, net_arch=(16,), learning_starts=100,
        batch_size=16, train_freq=4, gradient_steps=1,
    )
    assert run.env == "gymnasium:CartPole-v1" and run.metrics[-1]["loss"] is not None
    assert run.evaluate_episodes(2).shape == (2, 2)
    assert run.predict(np.zeros(4, np.float32)) in (0, 1)


HOST_RESUME = dict(
    steps=360, seeds=2, seed=3, chunk_steps=120, net_arch=(16,), learning_starts=60, batch_size=16,
    train_freq=4, gradient_steps=1, buffer_size=500,
)


def test_host_resume_replays_the_envs_and_is_bit_identical(tmp_path):
    """The envs come back by replaying their logged actions from the seeded reset: the resumed run
    matches an uninterrupted one bit for bit (params, replay buffer, episodes)."""
    full = DeepTrainer("gymnasium:CartPole-v1", "dqn", **HOST_RESUME)
    full.train()
    part = DeepTrainer("gymnasium:CartPole-v1", "dqn", **HOST_RESUME)
    part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    resumed = DeepTrainer.restore(tmp_path / "ck")
    assert resumed.step == 120 and resumed.host.action_log().shape == (120, 2)
    resumed.train()
    for a, b in zip(jax.tree.leaves(full.carry.agent), jax.tree.leaves(resumed.carry.agent)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(full.carry.obs, resumed.carry.obs)
    np.testing.assert_array_equal(resumed.result().episode_returns, full.result().episode_returns)
    np.testing.assert_array_equal(resumed.host.action_log(), full.host.action_log())


class Unseeded(Counter):
    """Observations offset by a draw from the global NumPy RNG, which reset(seed=...) does not touch."""

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.offset = float(np.random.rand())
        return np.array([self.offset], np.float32), {}

    def step(self, action):
        obs, *rest = super().step(action)
        return obs + np.float32(self.offset), *rest


def test_host_resume_warns_when_the_env_is_not_deterministic(tmp_path):
    kw = dict(HOST, steps=60)
    part = DeepTrainer(Unseeded(), "dqn", **kw)
    for _ in range(3):
        part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    np.random.seed(12345)
    with pytest.warns(UserWarning, match="not deterministic"):
        resumed = DeepTrainer.restore(tmp_path / "ck", env=Unseeded())
    assert resumed.step == 30
    resumed.train()  # and it goes on
    assert resumed.step == 60
