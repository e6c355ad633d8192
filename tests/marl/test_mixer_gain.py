"""The mechanism of QMIX's divergence on MPE spread, in seconds: with the paper's |hypernet|
weights nothing bounds the mixer's gain ∂Q_tot/∂Q_a, and fitted Q iteration on negative rewards
climbs to large positive Q_tot; with ``mixer_weights="softmax"`` the gain is at most n in total
and the same iteration stays bounded (docs/algorithms/qmix.md)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.marl.learner import Batch, MarlLearner, Problem, QMIXConfig, VDNConfig
from qlearn.agents.marl.networks import QMixer
from qlearn.errors import QLearnError


def _gains(mixer, params, key, n=3, state_dim=5, scale=1.0):
    k1, k2 = jax.random.split(key)
    qs = 5 * jax.random.normal(k1, (64, n))
    s = scale * jax.random.normal(k2, (64, state_dim))
    return np.asarray(jax.vmap(jax.grad(lambda q, s: mixer.apply(params, q, s)))(qs, s))  # (64, n)


@pytest.mark.parametrize("layers", [1, 2])
def test_softmax_mixer_is_monotonic_with_total_gain_at_most_n(layers):
    mixer = QMixer(n_agents=3, embed_dim=8, hypernet_layers=layers, weights="softmax")
    params = mixer.init(jax.random.PRNGKey(0), jnp.zeros(3), jnp.zeros(5))
    for k, scale in enumerate([1.0, 100.0]):  # large states: the hypernetworks' outputs are large
        g = _gains(mixer, params, jax.random.PRNGKey(k), scale=scale)
        assert g.min() >= 0.0 and g.max() > 0.0
        assert g.sum(-1).max() <= 3 + 1e-4


def test_abs_mixer_gain_is_unbounded():
    """The paper's mixer: the same large states give a total gain far above n (the free direction
    the TD iteration runs along on MPE)."""
    mixer = QMixer(n_agents=3, embed_dim=8)
    params = mixer.init(jax.random.PRNGKey(0), jnp.zeros(3), jnp.zeros(5))
    g = _gains(mixer, params, jax.random.PRNGKey(1), scale=100.0)
    assert g.min() >= 0.0 and g.sum(-1).max() > 100.0


def test_softmax_mixer_weights_by_hand():
    mixer = QMixer(n_agents=2, embed_dim=3, weights="softmax")
    params = mixer.init(jax.random.PRNGKey(4), jnp.zeros(2), jnp.zeros(4))["params"]
    q = np.array([1.5, -0.5])
    s = np.array([0.2, -1.0, 0.3, 0.7])
    lin = lambda name, x: x @ np.asarray(params[name]["kernel"]) + np.asarray(params[name]["bias"])  # noqa: E731

    def softmax(z, axis):
        e = np.exp(z - z.max(axis, keepdims=True))
        return e / e.sum(axis, keepdims=True)

    w1 = 2 * softmax(lin("hyper_w1", s).reshape(2, 3), 0)
    h = q @ w1 + lin("hyper_b1", s)
    h = np.where(h > 0, h, np.expm1(h))
    w2 = softmax(lin("hyper_w2", s), 0)
    v = lin("v_out", np.maximum(lin("v_hidden", s), 0))[0]
    got = float(mixer.apply({"params": params}, jnp.asarray(q), jnp.asarray(s)))
    assert got == pytest.approx(float(h @ w2 + v), rel=1e-5)


def test_mixer_weights_is_checked():
    assert QMIXConfig().mixer_weights == "abs"  # the paper's mixer stays the default
    with pytest.raises(QLearnError, match="mixer_weights"):
        QMIXConfig(mixer_weights="relu")


PROBLEM = Problem(n_agents=3, num_actions=5, obs_dim=6, state_dim=18)


def _fitted_q_iteration(config, steps=2000, B=512):
    """Q_tot of replayed actions over ``steps`` minibatch updates (batch 32, target copy every
    200) on one fixed set of transitions: rewards about −1, γ 0.99, never terminal (true values
    about −100), uniformly random joint actions."""
    ks = jax.random.split(jax.random.PRNGKey(1), 4)
    obs = jax.random.normal(ks[0], (B, 3, 6))
    nobs = obs + 0.3 * jax.random.normal(ks[1], (B, 3, 6))
    data = Batch(obs, obs.reshape(B, -1), jax.random.randint(ks[2], (B, 3), 0, 5),
                 -1.0 - 0.2 * jax.random.normal(ks[3], (B,)), jnp.full((B,), 0.99), nobs, nobs.reshape(B, -1))
    learner = MarlLearner(config, PROBLEM, steps)

    @jax.jit
    def go(key):
        def body(st, x):
            k, i = x
            idx = jax.random.randint(k, (32,), 0, B)
            st, m = learner.update(st, jax.tree.map(lambda a: a[idx], data))
            return learner.sync_target(st, i), m["q_tot_mean"]

        _, q = jax.lax.scan(body, learner.init(key), (jax.random.split(key, steps), jnp.arange(steps)))
        return q

    return np.asarray(go(jax.random.PRNGKey(0)))


def test_abs_mixer_climbs_to_positive_values_on_negative_rewards_and_softmax_does_not():
    q_abs = _fitted_q_iteration(QMIXConfig())
    q_soft = _fitted_q_iteration(QMIXConfig(mixer_weights="softmax"))
    q_vdn = _fitted_q_iteration(VDNConfig())
    assert q_abs[-200:].mean() > 50.0  # every reward is negative: this is the divergence
    assert abs(q_soft[-200:].mean()) < 10.0 and abs(q_vdn[-200:].mean()) < 10.0
