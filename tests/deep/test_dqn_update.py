"""DQN's gradient step computed by hand: a 2-2-2 ReLU network with known weights, a separate
target net, known transitions, and two gradient steps on batches of 3, compared with a NumPy
re-derivation of the target, the Huber/MSE loss, the back-propagated gradient, global-norm
clipping, Adam's first two steps and, for prioritized replay, the importance weights and the
new priorities.

``test_learner_step_by_hand`` gives DQN's learner step (``learner.update``) hand-made batches
and weights. ``test_two_gradient_steps_by_hand`` goes through the driver's composition
(``deep.step.observe``: the actor's item into the buffer, then sample → update → new
priorities): the batch is drawn at random (uniformly, or stratified by priority) and we do not
rely on how the driver derives its sampling keys: every multiset of buffer slots the batch could
be is worked out, the one whose loss equals the reported loss is the batch (the candidates'
losses are checked to be distinct), and the new parameters must then equal that batch's by-hand
update. A wrong target, loss, gradient sign or weighting matches no candidate, or matches one
whose parameters differ.
"""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.deep.protocol import Transition
from qlearn.agents.deep.dqn import DQNConfig, ReplayItem, make_dqn
from qlearn.envs.spec import Discrete, EnvSpec
from qlearn.replay import prioritized as per
from qlearn.replay import uniform
from qlearn.train.deep import step as deep_step

GAMMA = 0.9
LR = 0.01
TOTAL_STEPS = 1000
BETA0 = 0.4
ALPHA = 0.6
PER_EPS = 1e-6

ONLINE = {
    "W1": np.array([[0.5, -1.0], [0.3, 0.8]]), "b1": np.array([-0.25, -0.2]),
    "W2": np.array([[1.0, -0.5], [0.4, 0.6]]), "b2": np.array([0.0, 0.2]),
}
TARGET = {
    "W1": np.array([[0.2, 0.4], [-0.6, 0.9]]), "b1": np.array([0.0, 0.1]),
    "W2": np.array([[0.7, 0.1], [-0.3, 0.9]]), "b2": np.array([0.1, -0.1]),
}
# (obs, action, reward, terminated, next_obs): three prefilled, then one stored per round
TRANSITIONS = [
    ([1.0, 0.0], 0, 1.0, True, [0.0, 0.0]),  # terminal: target = r
    ([0.0, 1.0], 1, 0.5, False, [1.0, 1.0]),
    ([1.0, -1.0], 1, -2.0, False, [0.5, 1.0]),  # |TD| > 1: Huber's linear part
    ([-0.5, 1.0], 0, 0.3, False, [1.0, -0.5]),  # stored by round 1
    ([0.8, 0.6], 1, 1.5, False, [0.0, 1.0]),  # stored by round 2
]
PREFILL = 3
PRIORITIES = [0.5, 0.8, 0.25]  # |δ| given to the prefilled items (prioritized replay)


# -- the NumPy reference -----------------------------------------------------------------------


def forward(p, x):
    pre = x @ p["W1"] + p["b1"]
    h = np.maximum(pre, 0.0)
    return pre, h, h @ p["W2"] + p["b2"]


def by_hand(online, target, items, batch, weights, double, loss):
    """Loss, gradient (a dict like the params) and TD errors of one batch (slot indices)."""
    obs = np.array([items[i][0] for i in batch])
    act = np.array([items[i][1] for i in batch])
    rew = np.array([items[i][2] for i in batch])
    disc = np.array([0.0 if items[i][3] else GAMMA for i in batch])
    nxt = np.array([items[i][4] for i in batch])
    q_next_target = forward(target, nxt)[2]
    if double:  # the online net picks, the target net evaluates
        a_star = forward(online, nxt)[2].argmax(1)
        boot = q_next_target[np.arange(len(batch)), a_star]
    else:
        boot = q_next_target.max(1)
    y = rew + disc * boot
    pre, h, q = forward(online, obs)
    td = y - q[np.arange(len(batch)), act]
    if loss == "huber":
        per_item = np.where(np.abs(td) <= 1, 0.5 * td**2, np.abs(td) - 0.5)
        dl_dtd = np.clip(td, -1.0, 1.0)
    else:
        per_item, dl_dtd = 0.5 * td**2, td
    value = np.mean(weights * per_item)
    # d value / d q[b, a_b] = -w_b · l'(td_b) / B; zero for the other action
    dq = np.zeros_like(q)
    dq[np.arange(len(batch)), act] = -weights * dl_dtd / len(batch)
    dh = dq @ online["W2"].T
    dpre = dh * (pre > 0)
    grads = {"W2": h.T @ dq, "b2": dq.sum(0), "W1": obs.T @ dpre, "b1": dpre.sum(0)}
    return value, grads, td


def clip_by_global_norm(g, max_norm):
    if max_norm <= 0:
        return g
    norm = np.sqrt(sum(np.sum(x**2) for x in g.values()))
    scale = min(1.0, max_norm / norm)
    return {k: x * scale for k, x in g.items()}


def adam(p, g, m, v, t, b1=0.9, b2=0.999, eps=1e-8):
    m = {k: b1 * m[k] + (1 - b1) * g[k] for k in p}
    v = {k: b2 * v[k] + (1 - b2) * g[k] ** 2 for k in p}
    new = {k: p[k] - LR * (m[k] / (1 - b1**t)) / (np.sqrt(v[k] / (1 - b2**t)) + eps) for k in p}
    return new, m, v


def is_weights(priorities, batch, beta):
    """(N·P(i))^-β normalised by the batch's largest, P(i) = p_i^α / Σ p^α."""
    mass = np.asarray(priorities) ** ALPHA
    prob = mass[list(batch)] / mass.sum()
    w = (len(priorities) * prob) ** (-beta)
    return w / w.max()


# -- helpers to talk to the agent ----------------------------------------------------------------


def to_flax(p):
    return {"params": {"Dense_0": {"kernel": jnp.asarray(p["W1"], jnp.float32), "bias": jnp.asarray(p["b1"], jnp.float32)},
                       "Dense_1": {"kernel": jnp.asarray(p["W2"], jnp.float32), "bias": jnp.asarray(p["b2"], jnp.float32)}}}


def from_flax(params):
    d = params["params"]
    return {"W1": np.asarray(d["Dense_0"]["kernel"], np.float64), "b1": np.asarray(d["Dense_0"]["bias"], np.float64),
            "W2": np.asarray(d["Dense_1"]["kernel"], np.float64), "b2": np.asarray(d["Dense_1"]["bias"], np.float64)}


def item_batch(items):
    return ReplayItem(
        jnp.asarray([i[0] for i in items], jnp.float32), jnp.asarray([i[1] for i in items], jnp.int32),
        jnp.asarray([i[2] for i in items], jnp.float32),
        jnp.asarray([0.0 if i[3] else GAMMA for i in items], jnp.float32), jnp.asarray([i[4] for i in items], jnp.float32),
    )


def transition(item):
    obs, a, r, term, nxt = item
    return Transition(jnp.asarray([obs], jnp.float32), jnp.asarray([a], jnp.int32), jnp.asarray([r], jnp.float32),
                      jnp.asarray([term]), jnp.asarray([False]), jnp.asarray([nxt], jnp.float32))


CASES = {
    "dqn": dict(double=False, loss="huber", max_grad_norm=0.0, prioritized=False),
    "double": dict(double=True, loss="huber", max_grad_norm=0.0, prioritized=False),
    "double-mse-clipped": dict(double=True, loss="mse", max_grad_norm=0.3, prioritized=False),
    "prioritized": dict(double=False, loss="huber", max_grad_norm=0.0, prioritized=True),
}


def make_agent(opts):
    config = DQNConfig(
        learning_rate=LR, buffer_size=8, learning_starts=0, batch_size=3, train_freq=1, gradient_steps=1,
        target_update_interval=1000, gamma=GAMMA, net_arch=(2,), layer_norm=False, n_step=1, lr_linear_decay=False,
        prioritized_alpha=ALPHA, prioritized_beta0=BETA0, prioritized_eps=PER_EPS, **opts,
    )
    return make_dqn(config, EnvSpec((2,), "float32", Discrete(2)), TOTAL_STEPS)


def known_learner(agent):
    state = agent.learner.init(jax.random.PRNGKey(0))
    assert jax.tree.structure(state.params) == jax.tree.structure(to_flax(ONLINE))
    return state._replace(params=to_flax(ONLINE), target_params=to_flax(TARGET))


def check_learner(state, online, t):
    got = from_flax(state.params)
    for k in online:
        np.testing.assert_allclose(got[k], online[k], rtol=1e-5, atol=1e-6, err_msg=f"step {t} {k}")
    # the target net did not move (no sync at these steps), the optimiser counted one step
    for k, x in from_flax(state.target_params).items():
        np.testing.assert_array_equal(x, np.asarray(TARGET[k], np.float32))
    counts = [x for x in jax.tree.leaves(state.opt_state) if jnp.issubdtype(x.dtype, jnp.integer)]
    assert counts and all(int(c) == t for c in counts)


# two hand-made batches (slot indices into TRANSITIONS, with a repeat) and their IS weights
BATCHES = [((0, 1, 2), (1.0, 0.5, 0.8)), ((3, 2, 2), (0.3, 1.0, 1.0))]


@pytest.mark.parametrize("case", list(CASES))
def test_learner_step_by_hand(case):
    """Two calls of the learner step on given batches and weights (weights 1 without
    prioritized replay, whose weights the learner takes as given): new params, Adam's state and
    the returned TD errors (the new priorities) equal the NumPy update."""
    opts = CASES[case]
    agent = make_agent(opts)
    state = known_learner(agent)
    update = jax.jit(agent.learner.update)
    online = {k: v.copy() for k, v in ONLINE.items()}
    m = {k: np.zeros_like(v) for k, v in online.items()}
    v = {k: np.zeros_like(x) for k, x in online.items()}
    for t, (batch, weights) in enumerate(BATCHES, start=1):
        w = np.asarray(weights) if opts["prioritized"] else np.ones(3)
        state, td, metrics = update(state, item_batch([TRANSITIONS[i] for i in batch]), jnp.asarray(w, jnp.float32),
                                    jax.random.PRNGKey(t), jnp.int32(5))
        value, grads, td_hand = by_hand(online, TARGET, TRANSITIONS, batch, w, opts["double"], opts["loss"])
        np.testing.assert_allclose(float(metrics["loss"]), value, rtol=1e-5)
        np.testing.assert_allclose(np.asarray(td), td_hand, rtol=1e-5, atol=1e-6)
        _, _, q = forward(online, np.array([TRANSITIONS[i][0] for i in batch]))
        np.testing.assert_allclose(float(metrics["q_mean"]), q.mean(), rtol=1e-5)
        if opts["max_grad_norm"] > 0:  # the clip is active
            assert np.sqrt(sum(np.sum(x**2) for x in grads.values())) > opts["max_grad_norm"]
        online, m, v = adam(online, clip_by_global_norm(grads, opts["max_grad_norm"]), m, v, t)
        check_learner(state, online, t)


@pytest.mark.parametrize("case", list(CASES))
def test_two_gradient_steps_by_hand(case):
    opts = CASES[case]
    agent = make_agent(opts)
    state = deep_step.init_state(agent, jax.random.PRNGKey(0))._replace(learner=known_learner(agent))
    prefill = item_batch(TRANSITIONS[:PREFILL])
    priorities = None
    if opts["prioritized"]:
        buf = per.add(state.replay, prefill, ALPHA)
        buf = per.update_priorities(buf, jnp.arange(PREFILL), jnp.asarray(PRIORITIES), ALPHA, PER_EPS)
        state = state._replace(replay=buf)
        priorities = [p + PER_EPS for p in PRIORITIES]
        max_priority = max(1.0, max(priorities))
    else:
        state = state._replace(replay=uniform.add(state.replay, prefill))
    observe = jax.jit(lambda s, tr, key, step: deep_step.observe(agent, s, tr, key, step))

    online = {k: v.copy() for k, v in ONLINE.items()}
    m = {k: np.zeros_like(v) for k, v in online.items()}
    v = {k: np.zeros_like(x) for k, x in online.items()}
    for t, step in ((1, 5), (2, 6)):
        n_items = PREFILL + t  # observe stores its transition first, then trains
        items = TRANSITIONS[:n_items]
        if priorities is not None:
            priorities = priorities + [max_priority]  # a new item gets the largest priority so far
            beta = BETA0 + (1 - BETA0) * step / TOTAL_STEPS
        state, metrics = observe(state, transition(TRANSITIONS[n_items - 1]), jax.random.PRNGKey(10 + t), jnp.int32(step))
        assert float(metrics["trained"]) == 1.0
        loss = float(metrics["loss"])

        candidates = []
        for batch in itertools.combinations_with_replacement(range(n_items), 3):
            w = np.ones(3) if priorities is None else is_weights(priorities, batch, beta)
            value, grads, td = by_hand(online, TARGET, items, batch, w, opts["double"], opts["loss"])
            candidates.append((value, batch, grads, td, w))
        values = np.array([c[0] for c in candidates])
        gaps = np.abs(values[:, None] - values[None, :])[np.triu_indices(len(values), 1)]
        assert gaps.min() > 1e-4  # the loss tells the batches apart
        match = [c for c in candidates if abs(c[0] - loss) < 1e-5 * max(1.0, abs(c[0]))]
        assert len(match) == 1, (case, t, loss, np.sort(values)[:6])
        value, batch, grads, td, w = match[0]
        if priorities is not None:  # stratified sampling: the batch spans several priorities
            assert len(set(batch)) > 1 and np.ptp(w) > 0.05, (batch, w)

        if opts["max_grad_norm"] > 0:  # the clip is active (and, in round 2, changes Adam's step)
            assert np.sqrt(sum(np.sum(x**2) for x in grads.values())) > opts["max_grad_norm"]
        online, m, v = adam(online, clip_by_global_norm(grads, opts["max_grad_norm"]), m, v, t)
        check_learner(state.learner, online, t)
        if priorities is not None:  # the batch's items get |δ| + ε, the others keep theirs
            for i, d in zip(batch, td):
                priorities[i] = abs(d) + PER_EPS
            max_priority = max(max_priority, max(abs(td) + PER_EPS))
            leaves = np.asarray(state.replay.tree)[state.replay.tree.shape[0] // 2:][:n_items]
            np.testing.assert_allclose(leaves, np.asarray(priorities) ** ALPHA, rtol=1e-5)
            np.testing.assert_allclose(float(state.replay.max_priority), max_priority, rtol=1e-6)


def test_the_cases_exercise_what_they_claim():
    """The hand-picked numbers make each option matter: the Double DQN target differs from
    both the max over the target net and the max over the online net on the buffer's
    non-terminal items, some TD errors exceed 1 (Huber) and every ReLU is on for some input
    and off for another."""
    items = TRANSITIONS
    nxt = np.array([i[4] for i in items if not i[3]])
    q_t, q_o = forward(TARGET, nxt)[2], forward(ONLINE, nxt)[2]
    double = q_t[np.arange(len(nxt)), q_o.argmax(1)]
    assert np.any(np.abs(double - q_t.max(1)) > 0.05) and np.any(np.abs(double - q_o.max(1)) > 0.05)
    _, _, td = by_hand(ONLINE, TARGET, items, range(len(items)), np.ones(len(items)), True, "huber")
    assert np.any(np.abs(td) > 1) and np.any(np.abs(td) < 1)
    pre = forward(ONLINE, np.array([i[0] for i in items]))[0]
    assert np.all((pre > 0).any(0)) and np.all((pre < 0).any(0)) and np.all(np.abs(pre) > 1e-3)


@pytest.mark.parametrize("tau,train_freq,interval", [(1.0, 1, 4), (0.25, 1, 4), (0.25, 3, 2)])
def test_target_net_follows_the_online_net_every_interval(tau, train_freq, interval):
    """Every ``target_update_interval`` env steps the target moves to τ·online + (1-τ)·target
    (τ = 1: a copy), before that step's training round; between those steps it stays put. The
    learner applies the updates that are due at the start of each round (the online net does not
    move between rounds), so at every round its target is exactly that schedule's; with
    ``train_freq`` 3 and an interval of 2 most updates fall between rounds (after env steps 2, 4,
    8; rounds after 3, 6, 9)."""
    config = DQNConfig(
        learning_rate=LR, buffer_size=8, learning_starts=0, batch_size=3, train_freq=train_freq, gradient_steps=1,
        target_update_interval=interval, tau=tau, gamma=GAMMA, net_arch=(2,), layer_norm=False, n_step=1,
        lr_linear_decay=False,
    )
    agent = make_dqn(config, EnvSpec((2,), "float32", Discrete(2)), TOTAL_STEPS)
    state = deep_step.init_state(agent, jax.random.PRNGKey(0))
    state = state._replace(learner=known_learner(agent), replay=uniform.add(state.replay, item_batch(TRANSITIONS[:PREFILL])))
    observe = jax.jit(lambda s, tr, key, step: deep_step.observe(agent, s, tr, key, step))
    target = {k: np.asarray(x, np.float32).astype(np.float64) for k, x in TARGET.items()}
    rounds = 0
    for step in range(9):
        before = from_flax(state.learner.params)
        if (step + 1) % interval == 0:  # the schedule: an update after env steps interval, 2·interval, ...
            target = {k: tau * before[k] + (1 - tau) * target[k] for k in target}
        state, metrics = observe(state, transition(TRANSITIONS[3 + step % 2]), jax.random.PRNGKey(step), jnp.int32(step))
        trained = (step + 1) % train_freq == 0
        assert float(metrics["trained"]) == trained
        assert np.allclose(from_flax(state.learner.params)["W2"], before["W2"]) != trained
        if trained:
            rounds += 1
            got = from_flax(state.learner.target_params)
            for k in target:
                np.testing.assert_allclose(got[k], target[k], rtol=1e-6, atol=1e-7, err_msg=f"step {step} {k}")
    assert rounds == 9 // train_freq and not np.allclose(target["W1"], TARGET["W1"])  # it did move
