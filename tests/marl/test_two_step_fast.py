"""The two-step game (Rashid et al. 2018, §6.1) learned from its exact uniform-exploration data.

Under ε = 1 (the paper's protocol) the first state is half of the data and each second-step
state a quarter; every joint action is equally likely. Full-batch training of the learner on
that distribution (no sampling noise, a few seconds) reaches the paper's result: QMIX's greedy
joint policy gets 8, VDN's 7 (its additive fit of state 2B, [[0, 1], [1, 8]], peaks at 6.5 < 7),
and IQL's 7 (agent 0 values 2B at max_u E_partner = 4.5 < 7). The slow test trains the same
through ``qlearn.train``."""

from __future__ import annotations

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.marl.learner import Batch, IQLConfig, MarlLearner, Problem, QMIXConfig, VDNConfig
from qlearn.envs.coop import CoopJaxEnv, two_step_game
from qlearn.planning.coop import joint_policy_value

GAMMA = 0.99


def uniform_data(game):
    """Every (state, joint action) with its one transition, weighted as ε = 1 visits them."""
    env = CoopJaxEnv(game)
    obs, gs = (np.asarray(x) for x in env.all_observations())
    rows = []
    for s, weight in ((0, 2), (1, 1), (2, 1)):
        for a in itertools.product(range(2), repeat=2):
            s2 = int(np.argmax(game.transitions[(s, *a)]))
            term = bool(game.terminates[(s, *a, s2)])
            r = float(game.rewards[(0, s, *a, s2)])
            rows += [(obs[s], gs[s], np.array(a), r, 0.0 if term else GAMMA, obs[s2], gs[s2])] * weight
    cols = list(zip(*rows))
    return Batch(*(jnp.asarray(np.stack(c)) for c in cols)), env


def fit(config, steps=1500, seed=0):
    game = two_step_game()
    batch, env = uniform_data(game)
    p = Problem(2, 2, env.obs_dim, env.state_dim)
    learner = MarlLearner(config, p, steps)

    @jax.jit
    def train(key):
        def body(state, step):
            state, metrics = learner.update(state, batch)
            return learner.sync_target(state, step), metrics["loss"]

        return jax.lax.scan(body, learner.init(key), jnp.arange(steps))

    state, losses = train(jax.random.PRNGKey(seed))
    obs, _ = env.all_observations()
    actions = np.asarray(learner.greedy(state.params, obs))
    return joint_policy_value(game, actions, 1.0), learner, state, np.asarray(losses)


CONFIG = dict(learning_rate=5e-3, target_update_interval=50, net_arch=(32,))


@pytest.mark.parametrize("config_cls, expected, share", [
    (QMIXConfig, 8.0, True), (VDNConfig, 7.0, True), (IQLConfig, 7.0, True), (QMIXConfig, 8.0, False)])
def test_two_step_greedy_return_from_uniform_data(config_cls, expected, share):
    value, learner, state, losses = fit(config_cls(share_parameters=share, **CONFIG))
    assert value == expected
    assert losses[-1] < losses[0]


def test_qmix_q_tot_matches_the_payoffs():
    """QMIX represents this game's Q* (every payoff table is monotonic), so Q_tot(2B) ≈ [[0,1],[1,8]]
    and Q_tot(1, B, ·) ≈ 8γ, as the paper's Table 1(b)."""
    _, learner, state, _ = fit(QMIXConfig(**CONFIG))
    env = CoopJaxEnv(two_step_game())
    obs, gs = env.all_observations()
    q = learner.q_values(state.params, obs)  # (S, n, A)
    tot = np.zeros((3, 2, 2))
    for a0, a1 in itertools.product(range(2), repeat=2):
        tot[:, a0, a1] = np.asarray(learner.mix(state.params, jnp.stack([q[:, 0, a0], q[:, 1, a1]], -1), gs))
    np.testing.assert_allclose(tot[2], [[0, 1], [1, 8]], atol=0.15)
    np.testing.assert_allclose(tot[1], 7.0, atol=0.15)
    np.testing.assert_allclose(tot[0, 1], 8 * GAMMA, atol=0.15)
