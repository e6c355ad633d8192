"""Ape-X's parts without Ray (in the default suite): the actors' ε, the priorities an actor
computes, the replay actor's sum tree and snapshots, and the sentences for bad input and for a
missing Ray."""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.deep.common import config_dict
from qlearn.agents.deep.dqn import make_dqn
from qlearn.cli import main
from qlearn.distributed.apex import ActorWorker, ReplayServer
from qlearn.distributed.cluster import INSTALL
from qlearn.distributed.config import ApexConfig, actor_epsilons, dqn_config
from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import resolve_env

SMALL = dict(rollout_length=10, buffer_size=256, batch_size=8, gradient_steps=2, net_arch=(16,), n_step=3)


def test_actor_epsilons_are_the_papers():
    # ε_i = 0.4^(1 + 7 i / (N - 1)), Horgan et al. 2018: N = 4 gives 0.4, 0.4^(10/3), 0.4^(17/3), 0.4^8
    eps = actor_epsilons(ApexConfig(actors=4))
    np.testing.assert_allclose(eps, [0.4, 0.0471556, 0.0055591, 0.00065536], rtol=1e-4)
    assert actor_epsilons(ApexConfig(actors=1)) == [0.4]
    assert actor_epsilons(ApexConfig(actors=3, actor_epsilon=0.5, epsilon_alpha=2)) == [0.5, 0.25, 0.125]


class _Sink:
    """Stands in for the replay actor: keeps what an actor sends."""

    def __init__(self):
        self.sent = []

    def add(self, items, td):
        self.sent.append((items, td))


def test_actor_priorities_are_the_learners_td_errors():
    config = ApexConfig(actors=2, **SMALL)
    handle = resolve_env("CartPole-v1")
    spec = handle.spec.to_json()
    sink = _Sink()
    actor = ActorWorker(1, 0.05, config_dict(config), "CartPole-v1", spec, 1000, 0, 0, sink)
    learner = make_dqn(dqn_config(config), handle.spec, 1000)
    state = learner.learner.init(jax.random.PRNGKey(3))
    # move the online net away from the target net, so that Double DQN's two nets differ
    state = state._replace(params=jax.tree.map(lambda x: x * 1.5 + 0.01, state.params))
    stats = actor.run(jax.device_get(state), 1)
    items, td = sink.sent[0]
    # 10 vector steps of 1 env; the 3-step window yields items from the 3rd step on
    assert stats["env_steps"] == 10 and td.shape == (8,)
    # the learner's own step on the same batch gives the same TD errors
    _, td_learner, _ = jax.jit(learner.learner.update)(state, jax.tree.map(jnp.asarray, items), jnp.ones(8), jax.random.PRNGKey(0), -1)
    np.testing.assert_allclose(td, td_learner, rtol=1e-6, atol=1e-6)
    # and they are Double DQN's: r + discount · Q_target(s', argmax_a Q_online(s', a)) − Q(s, a)
    net = jax.jit(learner.q_values)
    q, q_next, q_next_target = (np.asarray(net(p, o)) for p, o in (
        (state.params, items.obs), (state.params, items.next_obs), (state.target_params, items.next_obs)))
    a_star = q_next.argmax(1)
    target = items.reward + items.discount * q_next_target[np.arange(8), a_star]
    np.testing.assert_allclose(td, target - q[np.arange(8), items.action], rtol=1e-5, atol=1e-5)
    assert np.all(items.discount <= 0.99**3 + 1e-6) and np.any(np.abs(td) > 1e-3)
    # the actor's ε is the one it was given, for the whole run (DQN's schedule is not used)
    assert actor.agent.actor.exploration(0)["epsilon"] == pytest.approx(0.05)
    assert actor.agent.actor.exploration(10**6)["epsilon"] == pytest.approx(0.05)


def test_replay_server_priorities_and_snapshot(tmp_path):
    config = ApexConfig(snapshot_interval=16, **SMALL)
    spec = resolve_env("CartPole-v1").spec
    server = ReplayServer(config_dict(config), spec.to_json(), 1000, 0, str(tmp_path))
    n = 20
    items = make_dqn(dqn_config(config), spec, 1000).replay.init().storage
    items = jax.tree.map(lambda x: np.asarray(x[:n]) + 1, items)
    td = np.linspace(-2.0, 2.0, n).astype(np.float32)
    server.add(items, td)
    # leaves hold (|δ| + ε)^α, the root their sum
    leaves = np.asarray(server.state.tree)[256:256 + n]
    expected = (np.abs(td) + config.prioritized_eps) ** config.prioritized_alpha
    np.testing.assert_allclose(leaves, expected, rtol=1e-5)
    np.testing.assert_allclose(float(server.state.tree[1]), expected.sum(), rtol=1e-5)
    batch, idx, weights = server.sample(0, 0)
    assert idx.shape == (2, 8) and weights.shape == (2, 8) and float(weights.max()) == pytest.approx(1.0)
    server.update_priorities(idx, np.zeros((2, 8), np.float32))
    assert np.all(np.asarray(server.state.tree)[256 + idx] < 1e-3)
    # 20 items ≥ the snapshot interval of 16: a restarted replay actor starts from the snapshot
    again = ReplayServer(config_dict(config), spec.to_json(), 1000, 0, str(tmp_path))
    assert again.info() == {"size": n, "added": n, "restored_from": n}
    np.testing.assert_allclose(np.asarray(again.state.tree)[256:256 + n], expected, rtol=1e-5)


@pytest.mark.parametrize("kwargs, words", [
    (dict(seeds=2), "seeds must be 1"),
    (dict(actors=0), "actors"),
    (dict(prioritized=False), "prioritized must be true"),
    (dict(actor_epsilon=1.5), "actor_epsilon"),
    (dict(rollout_length=100, buffer_size=50), "buffer_size must hold one rollout"),
    (dict(actorz=2), "actors"),
    (dict(learner_lag=100, train_freq=256), "learner_lag must be 0"),
])
def test_bad_input_is_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        ql.train("CartPole-v1", algo="apex-dqn", steps=100, **kwargs)


def test_without_ray_one_sentence(monkeypatch, capsys, tmp_path):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray now fails
    with pytest.raises(QLearnError) as e:
        ql.train("CartPole-v1", algo="apex-dqn", actors=2, steps=100)
    assert str(e.value) == INSTALL == ('apex-dqn runs on Ray, which is not installed; install it with: '
                                       'pip install "qlearn[distributed]".')
    out = tmp_path / "run"
    assert main(["train", "CartPole-v1", "--algo", "apex-dqn", "--actors", "2", "--out", str(out)]) == 2
    assert capsys.readouterr().err.strip() == f"error: {INSTALL}"
    assert not out.exists()


def test_registered_as_its_own_family():
    entry = ql.agents.registry.get_algo("apex-dqn") if hasattr(ql, "agents") else None
    from qlearn.agents.registry import get_algo, get_family

    entry = get_algo("apex-dqn")
    assert entry.kind == "distributed" and get_family("distributed").trainer.endswith("ApexTrainer")
    assert entry.config_cls is ApexConfig and ApexConfig().prioritized


def test_gymnasium_actor_stores_true_final_observations():
    """An actor on a Gymnasium env (the host loop's kind): a terminated item has discount 0 and
    its next_obs is the observation the episode ended in (past CartPole's limits), not the
    next episode's first."""
    config = ApexConfig(**{**SMALL, "n_step": 1, "rollout_length": 120})
    handle = resolve_env("gymnasium:CartPole-v1")
    sink = _Sink()
    actor = ActorWorker(0, 1.0, config_dict(config), "gymnasium:CartPole-v1", handle.spec.to_json(), 1000, 0, 0, sink)
    learner = make_dqn(dqn_config(config), handle.spec, 1000).learner
    stats = actor.run(jax.device_get(learner.init(jax.random.PRNGKey(0))), 1)
    items, td = sink.sent[0]
    assert stats["env_steps"] == 120 and td.shape == (120,) and len(stats["returns"]) >= 2
    ended = items.discount == 0
    assert ended.sum() == len(stats["returns"])  # random actions: every episode ends by termination
    x, theta = items.next_obs[ended, 0], items.next_obs[ended, 2]
    assert np.all((np.abs(x) > 2.4) | (np.abs(theta) > 12 * 2 * np.pi / 360))
    np.testing.assert_allclose(items.discount[~ended], 0.99, rtol=1e-6)
    assert sum(stats["lengths"]) <= 120 and stats["returns"] == [float(n) for n in stats["lengths"]]


def test_actors_and_learner_compile_one_program_whatever_their_values():
    """ε, γ and the learning rate are inputs of the Ape-X programs, not constants: actors with
    other ε, and a learner with another learning rate, lower to the same program (so the
    persistent compilation cache serves them all), and the ε an actor was given is the one
    its program acts with (ε = 0: every action greedy; ε = 1: uniform)."""
    from qlearn.distributed.trainer import ApexTrainer

    config = ApexConfig(actors=2, **{**SMALL, "n_step": 1, "rollout_length": 40})
    handle = resolve_env("CartPole-v1")
    spec = handle.spec.to_json()
    sinks = [_Sink(), _Sink()]
    greedy, uniform = (ActorWorker(0, eps, config_dict(config), "CartPole-v1", spec, 1000, 0, 0, sink)
                       for eps, sink in zip((0.0, 1.0), sinks))
    agent = make_dqn(dqn_config(config), handle.spec, 1000)
    state = agent.learner.init(jax.random.PRNGKey(1))
    ls = jax.tree.map(jnp.asarray, jax.device_get(state))

    def text(actor):
        return actor._rollout.lower(actor.values, ls, actor.actor_state, actor.env_state, actor.obs,
                                    jax.random.PRNGKey(0), 0).as_text()

    assert float(greedy.values["exploration_final_eps"]) == 0.0 and float(uniform.values["exploration_final_eps"]) == 1.0
    assert text(greedy) == text(uniform)
    agrees = []
    for actor, sink in zip((greedy, uniform), sinks):
        actor.run(jax.device_get(state), 1)
        items, _ = sink.sent[0]
        q = np.asarray(jax.jit(agent.q_values)(state.params, items.obs))
        agrees.append(np.mean(items.action == q.argmax(1)))
    assert agrees[0] == 1.0 and 0.25 < agrees[1] < 0.75  # 40 uniform actions of 2

    server = ReplayServer(config_dict(config), spec, 1000, 0)
    items, td = sinks[0].sent[0]
    server.add(items, td)
    batch, _, weights = server.sample(100, 0)
    lowered = []
    for lr in (1e-3, 5e-4):
        t = ApexTrainer("CartPole-v1", steps=1000, learning_rate=lr, **SMALL)
        assert float(t._values["learning_rate"]) == pytest.approx(lr)
        lowered.append(t._update.lower(t._values, t.learner_state, jax.tree.map(jnp.asarray, batch),
                                       jnp.asarray(weights), jax.random.PRNGKey(0), jnp.int32(100)).as_text())
    assert lowered[0] == lowered[1]
