"""The TD targets of the continuous learners (TD3, DDPG, NAF), by hand in NumPy, from raw
transitions.

Each test feeds a few vector steps of five envs (a plain step, a terminal, a truncation, and with
n_step = 2 a terminal and a truncation at the window's 2nd step) through the agent's own actor
(``actor.observe``, which forms the items' returns and discounts) and one call of its own
``learner.update``, and checks the target the learner regressed toward against one computed here
from the networks' parameters and the raw transitions alone:

- TD3:  y = G + γ^m(1 − terminated)·min(Q′₁, Q′₂)(s′, clip(μ′(s′) + clip(ε, −c, c), −1, 1));
- DDPG: y = G + γ^m(1 − terminated)·Q′(s′, μ′(s′));
- NAF:  y = G + γ^m(1 − terminated)·V′(s′).

The learner's target is read back from its TD errors (``update`` returns y − Q₁(s, a) with the
online critic before the step) and from the critic loss. The target networks are moved away from
the online ones, so reading the wrong one shows; TD3's second target critic is offset so that the
minimum picks critic 1 on some items and critic 2 on others (asserted), so neither critic alone,
nor the max, nor the mean gives the target (in ``test_td3_update.py`` the minimum happens to be
critic 1 on every item, so the first critic alone passes there). Mutants these kill: TD3's min
replaced by either critic alone, the max or the mean; the online actor, critic or NAF net in place
of the target one; no noise clip or no action clip in the smoothing; the terminal mask dropped
from the items; γ in place of the item's discount; γ in place of γ^m. Multi-step learner updates
(Adam, the delayed actor, Polyak): ``test_td3_update.py``.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.deep.ddpg import DDPGConfig, make_ddpg
from qlearn.agents.deep.naf import NAFConfig, make_naf
from qlearn.agents.deep.protocol import Transition
from qlearn.agents.deep.td3 import TD3Config, make_td3
from qlearn.envs.spec import Box, EnvSpec

LOW, HIGH = np.array([-1.0, -2.0]), np.array([1.0, 3.0])
SPEC = EnvSpec((3,), "float32", Box(LOW.tolist(), HIGH.tolist(), (2,)))
GAMMA, HIDDEN, E = 0.9, 6, 5
TOL = dict(rtol=1e-4, atol=1e-5)

# Two vector steps of five envs. Env 0: no end; env 1 terminates at step 0, env 2 is truncated at
# step 0; env 3 terminates at step 1, env 4 is truncated at step 1 (a new episode follows any end).
_rng = np.random.default_rng(31)
OBS = _rng.normal(size=(2, E, 3)).astype(np.float32)
NEXT = _rng.normal(size=(2, E, 3)).astype(np.float32)  # the true next observations (before any reset)
ACT = _rng.uniform(LOW, HIGH, (2, E, 2)).astype(np.float32)  # env actions, in the Box
REW = _rng.normal(size=(2, E)).astype(np.float32)
TERM = np.array([[0, 1, 0, 0, 0], [0, 0, 0, 1, 0]], bool)
TRUNC = np.array([[0, 0, 1, 0, 0], [0, 0, 0, 0, 1]], bool)


def items_by_hand(n):
    """Per env, the n-step item that starts at vector step 0: (G, γ^m·(1 − terminated), s′)."""
    g, disc, boot = np.zeros(E), np.zeros(E), np.zeros((E, 3))
    for e in range(E):
        for j in range(n):
            g[e] += GAMMA**j * REW[j, e]
            if TERM[j, e] or TRUNC[j, e] or j == n - 1:
                disc[e] = 0.0 if TERM[j, e] else GAMMA ** (j + 1)
                boot[e] = NEXT[j, e]
                break
    return g, disc, boot


def items_from_actor(agent, n):
    """The agent's own actor turns the raw vector steps into its replay items."""
    state = agent.actor.init(jax.random.PRNGKey(0))
    for k in range(n):
        tr = Transition(*map(jnp.asarray, (OBS[k], ACT[k], REW[k], TERM[k], TRUNC[k], NEXT[k])))
        state, item, valid = agent.actor.observe(state, tr, jnp.int32(k))
    assert bool(valid)
    return item


def normalised(a):  # env action -> the networks' [-1, 1] action space
    return 2 * (a.astype(np.float64) - LOW) / (HIGH - LOW) - 1


def config_of(cls, n, **extra):
    return cls(net_arch=(HIDDEN,), gamma=GAMMA, batch_size=E, num_envs=E, n_step=n, learning_starts=0, tau=0.1,
               learning_rate=1e-3, **extra)


def prepared(make, config, n):
    """An agent built from ``config``, the items its own actor stores from the transitions, the
    same items worked out by hand (their discounts checked against the actor's), and a fresh
    learner state: what every target test starts from."""
    agent = make(config, SPEC, 100)
    item = items_from_actor(agent, n)
    g, disc, boot = items_by_hand(n)
    np.testing.assert_allclose(np.asarray(item.discount), disc, rtol=1e-6)
    return agent, item, (g, disc, boot), agent.learner.init(jax.random.PRNGKey(7))


# -- NumPy nets: one hidden ReLU layer --------------------------------------------------------


def layer(p):
    return np.asarray(p["kernel"], np.float64), np.asarray(p["bias"], np.float64)


def hidden(torso, x):
    w, b = layer(torso["TorchDense_0"])
    return np.maximum(x @ w + b, 0)


def policy_np(params, s):  # μ(s), (B, 2) in [-1, 1]
    p = params["params"]
    w, b = layer(p["TorchDense_0"])
    return np.tanh(hidden(p["MLPTorso_0"], s) @ w + b)


def critic_np(params, i, s, u):  # Q_i(s, u), (B,)
    p = params["params"]
    w, b = layer(p[f"TorchDense_{i}"])
    return (hidden(p[f"MLPTorso_{i}"], np.concatenate([s, u], -1)) @ w + b)[:, 0]


def naf_np(params, s):  # (V (B,), μ (B, 2), L (B, 2, 2))
    p = params["params"]
    x = hidden(p["MLPTorso_0"], s)
    (wv, bv), (wm, bm), (wl, bl) = (layer(p[f"TorchDense_{i}"]) for i in range(3))
    entries = x @ wl + bl  # the lower triangle, row-major: L00, L10, L11; the diagonal exponentiated
    chol = np.zeros((len(s), 2, 2))
    chol[:, 0, 0], chol[:, 1, 0], chol[:, 1, 1] = np.exp(entries[:, 0]), entries[:, 1], np.exp(entries[:, 2])
    return (x @ wv + bv)[:, 0], np.tanh(x @ wm + bm), chol


def naf_q_np(params, s, u):
    v, mu, chol = naf_np(params, s)
    z = np.einsum("bji,bj->bi", chol, u - mu)  # Lᵀ(u − μ)
    return v - 0.5 * np.sum(z**2, -1)


def shifted(tree, seed, scale=0.3):
    leaves, treedef = jax.tree.flatten(tree)
    keys = jax.random.split(jax.random.PRNGKey(seed), len(leaves))
    return jax.tree.unflatten(treedef, [x + scale * jax.random.normal(k, x.shape) for x, k in zip(leaves, keys)])


def with_bias_offset(critic_params, i, offset):
    p = dict(critic_params["params"])
    p[f"TorchDense_{i}"] = {**p[f"TorchDense_{i}"], "bias": p[f"TorchDense_{i}"]["bias"] + offset}
    return {"params": p}


def actor_critic_targets(state, boot, eps=None, clip=0.0, n_critics=2):
    """Per target critic i: Q′_i(s′, ã′), with ã′ = μ′(s′) (eps None) or TD3's smoothed action."""
    a2 = policy_np(state.target_actor, boot)
    if eps is not None:
        a2 = np.clip(a2 + np.clip(eps, -clip, clip), -1, 1)
    return np.stack([critic_np(state.target_critic, i, boot, a2) for i in range(n_critics)])


# -- TD3 -------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2])
def test_td3_target_is_the_min_of_the_twin_target_critics(n):
    """No smoothing noise (target_policy_noise 0): y = G + γ^m(1 − term)·min_i Q′_i(s′, μ′(s′)),
    with the minimum on critic 1 for some items and on critic 2 for others."""
    agent, item, (g, disc, boot), state = prepared(
        make_td3, config_of(TD3Config, n, target_policy_noise=0.0, policy_delay=1), n)
    np.testing.assert_allclose(np.asarray(item.reward), g, rtol=1e-6, atol=1e-6)
    state = state._replace(target_actor=shifted(state.actor, 1), target_critic=shifted(state.critic, 2))
    # offset Q′₂ so that Q′₂ − Q′₁ changes sign among the items that bootstrap
    live = disc > 0
    diff = np.sort((lambda q: q[1] - q[0])(actor_critic_targets(state, boot))[live])
    k = len(diff) // 2
    state = state._replace(target_critic=with_bias_offset(state.target_critic, 1, -(diff[k - 1] + diff[k]) / 2))
    q_next = actor_critic_targets(state, boot)
    assert np.any(q_next[1, live] < q_next[0, live] - 0.02) and np.any(q_next[0, live] < q_next[1, live] - 0.02)
    want = g + disc * np.min(q_next, 0)

    new, td, metrics = jax.jit(agent.learner.update)(state, item, jnp.ones(E), jax.random.PRNGKey(3), jnp.int32(0))
    s, u = OBS[0].astype(np.float64), normalised(ACT[0])
    q = np.stack([critic_np(state.critic, i, s, u) for i in range(2)])
    np.testing.assert_allclose(np.asarray(td) + q[0], want, **TOL)  # the target the learner regressed toward
    assert float(metrics["critic_loss"]) == pytest.approx(np.sum(np.mean((want - q) ** 2, 1)), rel=1e-4)
    assert int(new.updates) == 1


def test_td3_target_policy_smoothing_and_both_clips_by_hand():
    """With noise: ã′ = clip(μ′(s′) + clip(ε, −c, c), −1, 1), ε the learner's own draw
    (σ·normal(split(fold_in(key, 1), 1)[0])). The target actor is pushed toward the bounds so that
    both clips act on some entries (asserted)."""
    sigma, c = 0.4, 0.3
    agent, item, (g, disc, boot), state = prepared(
        make_td3, config_of(TD3Config, 1, target_policy_noise=sigma, target_noise_clip=c), 1)
    target_actor = shifted(state.actor, 1)
    p = dict(target_actor["params"])
    p["TorchDense_0"] = {**p["TorchDense_0"], "bias": p["TorchDense_0"]["bias"] + jnp.array([1.2, -1.2])}
    state = state._replace(target_actor={"params": p}, target_critic=shifted(state.critic, 2))

    key = jax.random.PRNGKey(5)
    eps = sigma * np.asarray(jax.random.normal(jax.random.split(jax.random.fold_in(key, 1), 1)[0], (E, 2)), np.float64)
    mu2 = policy_np(state.target_actor, boot)
    assert np.sum(np.abs(eps) > c) >= 2  # the noise clip acts
    assert np.sum(np.abs(mu2 + np.clip(eps, -c, c)) > 1) >= 2  # the action clip acts
    q_next = actor_critic_targets(state, boot, eps, c)
    want = g + disc * np.min(q_next, 0)

    _, td, _ = jax.jit(agent.learner.update)(state, item, jnp.ones(E), key, jnp.int32(0))
    q1 = critic_np(state.critic, 0, OBS[0].astype(np.float64), normalised(ACT[0]))
    np.testing.assert_allclose(np.asarray(td) + q1, want, **TOL)
    # and it is not the unsmoothed target
    assert np.max(np.abs(want - (g + disc * np.min(actor_critic_targets(state, boot), 0)))) > 1e-3


# -- DDPG ------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2])
def test_ddpg_target_is_the_target_critic_at_the_target_actor(n):
    """y = G + γ^m(1 − term)·Q′(s′, μ′(s′)); the online actor or critic would give another y."""
    agent, item, (g, disc, boot), state = prepared(make_ddpg, config_of(DDPGConfig, n), n)
    state = state._replace(target_actor=shifted(state.actor, 3, 0.6), target_critic=shifted(state.critic, 2))
    q_next = actor_critic_targets(state, boot, n_critics=1)[0]
    want = g + disc * q_next
    live = disc > 0
    online_actor = critic_np(state.target_critic, 0, boot, policy_np(state.actor, boot))
    online_critic = critic_np(state.critic, 0, boot, policy_np(state.target_actor, boot))
    assert np.min(np.abs(q_next - online_actor)[live]) > 1e-2 and np.min(np.abs(q_next - online_critic)[live]) > 1e-2
    assert np.min(np.abs(q_next[~live])) > 1e-2  # the terminal items would see a bootstrap

    _, td, metrics = jax.jit(agent.learner.update)(state, item, jnp.ones(E), jax.random.PRNGKey(3), jnp.int32(0))
    q = critic_np(state.critic, 0, OBS[0].astype(np.float64), normalised(ACT[0]))
    np.testing.assert_allclose(np.asarray(td) + q, want, **TOL)
    assert float(metrics["critic_loss"]) == pytest.approx(np.mean((want - q) ** 2), rel=1e-4)


# -- NAF -------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [1, 2])
def test_naf_target_is_the_target_nets_value(n):
    """y = G + γ^m(1 − term)·V′(s′) (max_u Q′(s′, u) = V′(s′)); the online V would give another y."""
    agent, item, (g, disc, boot), state = prepared(make_naf, config_of(NAFConfig, n), n)
    state = state._replace(target_params=shifted(state.params, 2))
    v_next = naf_np(state.target_params, boot)[0]
    live = disc > 0
    assert np.min(np.abs(v_next - naf_np(state.params, boot)[0])[live]) > 1e-2
    assert np.min(np.abs(v_next[~live])) > 1e-2
    want = g + disc * v_next

    _, td, metrics = jax.jit(agent.learner.update)(state, item, jnp.ones(E), jax.random.PRNGKey(3), jnp.int32(0))
    q = naf_q_np(state.params, OBS[0].astype(np.float64), normalised(ACT[0]))
    np.testing.assert_allclose(np.asarray(td) + q, want, **TOL)
    assert float(metrics["loss"]) == pytest.approx(np.mean((want - q) ** 2), rel=1e-4)
