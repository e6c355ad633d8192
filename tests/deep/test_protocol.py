"""The deep agent protocol (qlearn.agents.deep.protocol) piece by piece: DQN's actor step
against a hand computation of its n-step items, greedy actions, and an agent defined in this
file with a Box action space and its own metrics, trained through the Gymnasium host loop by the
same driver code as DQN (its action log in the spec's dtype and shape; a resume replays it)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents import registry
from qlearn.agents.deep import DEEP
from qlearn.agents.deep.dqn import DQNConfig, make_dqn
from qlearn.agents.deep.protocol import Actor, DeepAgent, Learner, Transition
from qlearn.envs.spec import Box, Discrete, EnvSpec
from qlearn.replay import uniform
from qlearn.train.deep.trainer import DeepTrainer

GAMMA = 0.5
T, E = 6, 2
REWARDS = np.array([[1, 10], [2, 20], [3, 30], [4, 40], [5, 50], [6, 60]], np.float32)  # (T, E)
TERMINATED = np.zeros((T, E), bool)
TRUNCATED = np.zeros((T, E), bool)
TERMINATED[1, 0] = True  # env 0's episode ends in a terminal state after step 1
TRUNCATED[2, 1] = True  # env 1's is cut by a time limit after step 2
OBS = (100.0 * np.arange(E)[None, :] + np.arange(T)[:, None])[..., None].astype(np.float32)  # (T, E, 1)
NEXT_OBS = OBS + 0.5  # the true next observation (an autoreset would put another one in OBS)
ACTIONS = np.array([[t % 2, (t + 1) % 2] for t in range(T)], np.int32)


def nstep_by_hand(start: int, env: int, n: int):
    """The n-step item of the window starting at ``start``: rewards summed with γ^k until the
    first step that ends the episode; no bootstrap after a termination."""
    g = 0.0
    for k in range(n):
        t = start + k
        g += GAMMA**k * REWARDS[t, env]
        if TERMINATED[t, env]:
            return g, 0.0, NEXT_OBS[t, env]
        if TRUNCATED[t, env]:
            return g, GAMMA ** (k + 1), NEXT_OBS[t, env]
    return g, GAMMA**n, NEXT_OBS[start + n - 1, env]


@pytest.mark.parametrize("n", [1, 3])
def test_actor_items_by_hand(n):
    agent = make_dqn(DQNConfig(n_step=n, num_envs=E, gamma=GAMMA, net_arch=(4,)), EnvSpec((1,), "float32", Discrete(2)), 100)
    state = agent.actor.init(jax.random.PRNGKey(0))
    observe = jax.jit(agent.actor.observe)
    for t in range(T):
        tr = Transition(OBS[t], ACTIONS[t], REWARDS[t], TERMINATED[t], TRUNCATED[t], NEXT_OBS[t])
        state, item, valid = observe(state, jax.tree.map(jnp.asarray, tr), jnp.int32(t))
        assert bool(valid) == (t >= n - 1), t
        if t < n - 1:
            continue
        start = t - n + 1
        for e in range(E):
            g, discount, boot = nstep_by_hand(start, e, n)
            assert float(item.reward[e]) == pytest.approx(g) and float(item.discount[e]) == pytest.approx(discount), (t, e)
            np.testing.assert_array_equal(item.next_obs[e], boot)
            np.testing.assert_array_equal(item.obs[e], OBS[start, e])
            assert int(item.action[e]) == ACTIONS[start, e]
    if n == 3:  # the cases above include a termination, a truncation and plain windows
        assert {nstep_by_hand(s, 0, 3)[1] for s in range(T - 2)} >= {0.0, GAMMA**3}
        assert GAMMA**2 in {nstep_by_hand(s, 1, 3)[1] for s in range(T - 2)}


def test_greedy_action_is_the_first_maximum_of_q():
    agent = make_dqn(DQNConfig(net_arch=(8,), distributional=True, num_atoms=5), EnvSpec((3,), "float32", Discrete(4)), 100)
    params = agent.learner.actor_params(agent.learner.init(jax.random.PRNGKey(1)))
    obs = jnp.asarray(np.random.default_rng(0).normal(size=(32, 3)), jnp.float32)
    q = np.asarray(agent.q_values(params, obs))
    actions = np.asarray(agent.greedy_action(params, obs))
    np.testing.assert_array_equal(actions, q.argmax(-1))
    assert actions.dtype == np.int32 and len(set(actions.tolist())) > 1


# -- an agent defined here: Box actions, its own metric --------------------------------------


@dataclass(frozen=True)
class MeanActionConfig:
    num_envs: int = field(default=1, metadata={"help": "Parallel environments per seed."})
    rate: float = field(default=0.5, metadata={"help": "How far each round moves the mean towards the batch's."})


class MeanState(NamedTuple):
    mean: jax.Array  # the greedy action


def make_mean_action(config: MeanActionConfig, spec: EnvSpec, total_steps: int) -> DeepAgent:
    """Acts uniformly at random within the Box; its 'learning' moves the greedy action towards
    the mean action of a replayed batch, and it reports that mean as its metric."""
    space = spec.action_space
    assert isinstance(space, Box)
    low, high = (jnp.asarray(b) for b in space.bounds())
    item = {"action": jnp.zeros(space.shape), "reward": jnp.zeros(())}

    def act(params, actor_state, obs, key, step):
        u = jax.random.uniform(key, (obs.shape[0],) + space.shape)
        return low + u * (high - low), actor_state

    def update(state, batch, weights, key, step):
        batch_mean = jnp.mean(batch["action"].reshape((-1,) + space.shape), 0)
        new = MeanState(state.mean + config.rate * (batch_mean - state.mean))
        return new, jnp.zeros(weights.shape), {"batch_action_mean": jnp.mean(batch_mean)}

    return DeepAgent(
        actor=Actor(lambda key: (), act, lambda s, tr, step: (s, {"action": tr.action, "reward": tr.reward}, True),
                    lambda step: {}),
        learner=Learner(lambda key: MeanState(jnp.zeros(space.shape)), update, lambda state: state.mean),
        replay=uniform.make(item, 64, (2, 8)),
        train_now=lambda step: step % 4 == 3,
        greedy_action=lambda mean, obs: jnp.broadcast_to(mean, (obs.shape[0],) + space.shape),
        q_values=None,
    )


@pytest.fixture
def mean_action_algo():
    registry.register_algo("mean-action", MeanActionConfig, "test agent", DEEP, make_mean_action)
    yield "mean-action"
    registry._ALGOS.pop("mean-action")


def test_a_box_action_agent_runs_in_the_host_loop_and_resumes(mean_action_algo, tmp_path):
    kw = dict(steps=40, seeds=2, seed=4, chunk_steps=20, num_envs=2)
    full = DeepTrainer("gymnasium:Pendulum-v1", mean_action_algo, **kw)
    run = full.train()
    log = full.host.action_log()
    assert log.dtype == np.float32 and log.shape == (20, 4, 1)  # (vector steps, seeds·envs, *action shape)
    assert np.all(np.abs(log) <= 2.0) and np.unique(log).size == log.size  # sampled within the bounds
    m = run.metrics[-1]
    assert set(m) >= {"batch_action_mean", "batch_action_mean_per_seed"} and "loss" not in m
    assert -2.0 <= m["batch_action_mean"] <= 2.0
    assert run.predict(np.zeros(3, np.float32)).shape == (1,)
    with pytest.raises(Exception, match="no Q-values"):
        run.q_values(np.zeros(3, np.float32))
    assert run.evaluate_episodes(2).shape == (2, 2)

    part = DeepTrainer("gymnasium:Pendulum-v1", mean_action_algo, **kw)
    part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    resumed = DeepTrainer.restore(tmp_path / "ck")  # replays the float actions through fresh envs
    resumed.train()
    np.testing.assert_array_equal(resumed.host.action_log(), log)
    np.testing.assert_array_equal(resumed.carry.obs, full.carry.obs)
    for a, b in zip(jax.tree.leaves(resumed.carry.agent), jax.tree.leaves(full.carry.agent)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
