"""The cooperative tasks and their exact oracles."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.coop import CoopJaxEnv, coop_corridor, two_step_game
from qlearn.planning.coop import iql_fixed_point, joint_optimum
from qlearn.errors import QLearnError


def test_two_step_game_is_the_papers():
    g = two_step_game()
    assert g.n_agents == 2 and g.num_actions == (2, 2) and g.num_states == 3
    # agent 0's action picks the second state whatever agent 1 plays
    for a1 in range(2):
        assert g.transitions[0, 0, a1, 1] == 1.0 and g.transitions[0, 1, a1, 2] == 1.0
    np.testing.assert_array_equal(g.mean_rewards[0, 1], np.full((2, 2), 7.0))
    np.testing.assert_array_equal(g.mean_rewards[0, 2], [[0, 1], [1, 8]])
    np.testing.assert_array_equal(g.mean_rewards[0, 0], np.zeros((2, 2)))
    assert joint_optimum(g, 1.0) == pytest.approx(8.0)
    assert joint_optimum(g, 0.99) == pytest.approx(7.92)
    # independent learners on uniform data price 2B at max_u E_partner = 4.5 < 7: they take 2A
    assert iql_fixed_point(g, 0.99) == pytest.approx(7 * 0.99)


def test_coop_corridor_oracles():
    g = coop_corridor()  # length 4, penalty 2, safe 8, goal 10
    assert joint_optimum(g, 1.0) == pytest.approx(10.0)
    assert joint_optimum(g, 0.99) == pytest.approx(10 * 0.99**4)
    # the partner's exploration costs 2·ε/2 per cell: IQL's fixed point takes the safe exit for
    # ε above (10γ⁴ − 8) / (γ + γ² + γ³ + γ⁴) ≈ 0.41, and enters below
    assert iql_fixed_point(g, 0.99, epsilon=1.0) == pytest.approx(8.0)
    assert iql_fixed_point(g, 0.99, epsilon=0.5) == pytest.approx(8.0)
    assert iql_fixed_point(g, 0.99, epsilon=0.3) == pytest.approx(10 * 0.99**4)
    assert ql.make("coop-corridor", length=2).num_states == 3


def test_jax_env_steps_the_game():
    env = CoopJaxEnv(two_step_game())
    step = jax.jit(env.step)
    state, obs, gs = env.reset(jax.random.PRNGKey(0))
    assert int(state.s) == 0 and obs.shape == (2, 3)
    np.testing.assert_array_equal(np.asarray(gs), [1, 0, 0])
    key = jax.random.PRNGKey(1)
    state, obs, gs, r, term, trunc, nobs, ngs = step(key, state, jnp.array([1, 0]))
    assert int(state.s) == 2 and float(r) == 0.0 and not bool(term)
    state, obs, gs, r, term, trunc, nobs, ngs = step(key, state, jnp.array([1, 1]))
    assert float(r) == 8.0 and bool(term) and not bool(trunc)
    np.testing.assert_array_equal(np.asarray(ngs), [0, 0, 1])  # the state reached ...
    assert int(state.s) == 0 and int(state.t) == 0  # ... then the episode restarts


def test_time_limit_truncates():
    g = ql.make("climbing")
    from qlearn.envs.games import MarkovGame

    loop = MarkovGame(np.ones((1, 2, 2, 1)), np.ones((2, 1, 2, 2)), time_limit=3, name="loop")
    env = CoopJaxEnv(loop)
    state, _, _ = env.reset(jax.random.PRNGKey(0))
    flags = []
    for _ in range(3):
        state, _, _, r, term, trunc, _, _ = env.step(jax.random.PRNGKey(0), state, jnp.array([0, 1]))
        flags.append((bool(term), bool(trunc)))
    assert flags == [(False, False), (False, False), (False, True)]
    assert CoopJaxEnv(g).num_actions == 3


@pytest.mark.parametrize("env, words", [
    ("chicken", "pays its agents differently"),
    ("gridworld", "single-agent env"),
    ("CartPole-v1", "single-agent env"),
])
def test_bad_envs_are_one_sentence(env, words):
    with pytest.raises(QLearnError, match=words):
        ql.train(env, algo="qmix", steps=10, seeds=1)
