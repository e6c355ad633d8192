"""The JAX (gymnax-style) interface of FiniteEnv, specs and the built-in registry."""

import json

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.envs import FiniteEnv, FiniteState, GridWorld, MaximizationBias, RiverSwim, TabularMDP, list_envs, make
from qlearn.errors import QLearnError

BUILTINS = [e.name for e in list_envs() if e.kind == "finite" and e.available]


def test_builtin_names():
    assert set(BUILTINS) >= {
        "gridworld", "frozenlake-4x4", "frozenlake-8x8", "cliffwalking", "windy-gridworld", "taxi",
        "maximization-bias", "riverswim", "sutton-barto-3.5", "sutton-barto-4.1",
    }


@pytest.mark.parametrize("name", BUILTINS)
def test_spec_is_json_and_rebuilds(name):
    env = make(name)
    assert isinstance(env, FiniteEnv) and env.name
    spec = json.loads(json.dumps(env.spec))
    again = make(spec["name"], **spec["kwargs"])
    a, b = env.to_mdp(), again.to_mdp()
    np.testing.assert_array_equal(a.transitions, b.transitions)
    np.testing.assert_array_equal(a.rewards, b.rewards)
    np.testing.assert_array_equal(a.terminates, b.terminates)
    np.testing.assert_array_equal(a.initial, b.initial)
    assert a.time_limit == b.time_limit and (env.num_states, env.num_actions) == (a.num_states, a.num_actions)


def test_custom_gridworld_spec_rebuilds_through_registry():
    env = GridWorld("0 0 0\n0 -1 0\n0 0 5", start=(0, 0), walls=[(0, 1)], slip=0.1, wind=[0, 1, 0],
                    jumps={(2, 0): ((0, 2), 3.0)}, time_limit=20, name="mine")
    spec = json.loads(json.dumps(env.spec))
    again = make(spec["name"], **spec["kwargs"])
    np.testing.assert_array_equal(again.to_mdp().transitions, env.to_mdp().transitions)
    np.testing.assert_array_equal(again.to_mdp().rewards, env.to_mdp().rewards)
    assert again.name == "mine"


def test_adhoc_env_has_no_spec():
    mdp = TabularMDP(np.ones((1, 1, 1)), np.zeros((1, 1)), time_limit=3)
    env = FiniteEnv(mdp)
    assert env.spec is None and env.name == "mdp" and env.to_mdp() is mdp
    with pytest.raises(QLearnError, match="needs a TabularMDP"):
        FiniteEnv("nope")


def test_unknown_env_and_bad_kwargs():
    with pytest.raises(QLearnError, match="Did you mean 'gridworld'"):
        make("gridwrold")
    with pytest.raises(QLearnError, match="does not take these arguments"):
        make("taxi", slippery=True)


def test_spaces_are_gymnax_discrete():
    env = make("taxi")
    assert env.observation_space().n == 500 and env.action_space(None).n == 6


def test_reset_samples_the_start_distribution():
    env = make("sutton-barto-4.1")
    keys = jax.random.split(jax.random.key(0), 4000)
    obs, state = jax.jit(jax.vmap(env.reset))(keys)
    assert isinstance(state, FiniteState) and obs.dtype == jnp.int32 and np.all(np.asarray(state.t) == 0)
    counts = np.bincount(np.asarray(obs), minlength=16) / 4000
    assert counts[0] == counts[15] == 0
    np.testing.assert_allclose(counts[1:15], 1 / 14, atol=0.02)


def test_step_samples_slippery_transitions():
    env = make("frozenlake-4x4")
    s0 = FiniteState(jnp.int32(5 - 1), jnp.int32(0))  # cell (1,0)
    keys = jax.random.split(jax.random.key(1), 30000)
    step = jax.jit(jax.vmap(env.step_env, in_axes=(0, None, None)))
    obs, _, r, term, trunc, _ = step(keys, s0, 3)  # right from (1,0): right 1/3 (hole), up 1/3, down 1/3
    freq = np.bincount(np.asarray(obs), minlength=16) / len(keys)
    np.testing.assert_allclose(freq[[5, 0, 8]], 1 / 3, atol=0.015)
    np.testing.assert_array_equal(np.asarray(term), np.asarray(obs) == 5)
    assert not np.asarray(trunc).any() and np.all(np.asarray(r) == 0)


def test_step_time_limit_truncates_and_autoresets():
    env = make("gridworld", time_limit=3)
    key = jax.random.key(2)
    step = jax.jit(env.step)
    step_env = jax.jit(env.step_env)
    at = lambda s, t: FiniteState(jnp.int32(s), jnp.int32(t))  # noqa: E731
    up, right = jnp.int32(0), jnp.int32(3)
    state = at(0, 0)
    for t in range(3):
        obs, state, r, term, trunc, info = step(jax.random.fold_in(key, t), state, up)  # bump the edge
        assert not bool(term) and bool(trunc) == (t == 2)
    assert int(state.t) == 0 and int(info["final_observation"]) == 0
    # a terminating step: obs is the next episode's start, final_observation the goal
    obs, state, r, term, trunc, info = step(key, at(2, 1), right)
    assert bool(term) and not bool(trunc) and float(r) == 1.0
    assert int(info["final_observation"]) == 3 and int(obs) == 0 and int(state.t) == 0
    # step_env does not reset
    obs, state, *_ = step_env(key, at(2, 1), right)
    assert int(obs) == 3 and int(state.t) == 2


def test_step_adds_gaussian_reward_noise():
    env = make("maximization-bias")
    keys = jax.random.split(jax.random.key(3), 20000)
    _, _, r, term, _, _ = jax.jit(jax.vmap(env.step_env, in_axes=(0, None, None)))(keys, FiniteState(jnp.int32(1), jnp.int32(1)), 4)
    r = np.asarray(r)
    assert np.all(np.asarray(term))
    assert r.mean() == pytest.approx(-0.1, abs=0.03) and r.std() == pytest.approx(1.0, abs=0.03)


def test_sampled_returns_match_exact_evaluation():
    """Monte Carlo returns of the jitted sampler agree with the exact finite-horizon evaluation."""
    from qlearn.planning import evaluate_policy

    env = GridWorld([[0, 0, 0, 1], [0, -1, 0, 0], [0, 0, 0, 0]], slip=0.3, time_limit=6)
    policy = np.array([3, 3, 3, 0, 0, 3, 0, 0, 0, 0, 0, 0])
    exact = evaluate_policy(env, policy, 1.0)
    pol = jnp.asarray(policy)

    def rollout(key):
        obs, state = env.reset(key)

        def body(carry, k):
            state, ret, done = carry
            obs, state, r, term, trunc, _ = env.step_env(k, state, pol[state.s])
            ret = ret + jnp.where(done, 0.0, r)
            return (state, ret, done | term | trunc), None

        (_, ret, _), _ = jax.lax.scan(body, (state, 0.0, False), jax.random.split(key, 8))
        return ret

    rets = np.asarray(jax.jit(jax.vmap(rollout))(jax.random.split(jax.random.key(4), 20000)))
    assert rets.mean() == pytest.approx(exact, abs=0.02)


def test_maximization_bias_structure():
    env = MaximizationBias(n_actions=4)
    m = env.to_mdp()
    assert m.action_mask[0].tolist() == [True, True, False, False]
    assert m.transitions[0, 0, 1] == 1 and m.transitions[0, 1, 2] == 1 and m.terminal[2]
    np.testing.assert_allclose(m.mean_rewards[1], -0.1)
    np.testing.assert_allclose(m.reward_std[1], 1.0)
    assert make("maximization-bias").num_actions == 10
    assert MaximizationBias(n_actions=1).num_actions == 2
    with pytest.raises(QLearnError, match="n_actions"):
        MaximizationBias(n_actions=0)
    with pytest.raises(QLearnError, match="b_std"):
        MaximizationBias(b_std=-1)


def test_riverswim_structure():
    m = RiverSwim().to_mdp()
    assert m.num_states == 6 and m.num_actions == 2 and not m.terminal.any()
    np.testing.assert_allclose(m.transitions.sum(axis=2), 1.0)
    assert m.rewards[0, 0, 0] == 5 and m.rewards[5, 1, 5] == 10000
    assert m.transitions[3, 1, 4] == pytest.approx(0.3) and m.transitions[3, 1, 2] == pytest.approx(0.1)
    np.testing.assert_allclose(m.initial, [0.5, 0.5, 0, 0, 0, 0])
    with pytest.raises(QLearnError, match="n_states"):
        RiverSwim(n_states=1)


def test_taxi_text_render():
    env = make("taxi")
    text = env.render_text(0)
    assert "passenger: R, destination: R" in text


def test_tables_built_inside_jit_do_not_leak_tracers():
    env = make("frozenlake-4x4")  # fresh env: its JAX tables are first built inside the trace
    obs, state = jax.jit(env.reset)(jax.random.key(0))
    obs2, *_ = env.step(jax.random.key(1), state, 1)  # eager use afterwards must still work
    assert int(obs) == 0 and 0 <= int(obs2) < 16


def test_jax_env_names_are_made_lazily_and_listed():
    import subprocess
    import sys

    # make() imports nothing heavy: JAX's backend (which importing gymnax starts) stays down, so
    # the run that follows can still choose its CPU layout
    code = ("import qlearn as ql; from qlearn.backend import backend_started; e = ql.make('CartPole-v1'); "
            "print(e.spec, backend_started())")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "{'name': 'CartPole-v1', 'kwargs': {}} False"
    from qlearn.envs.registry import list_envs

    kinds = {e.name: e.kind for e in list_envs()}
    assert kinds["CartPole-v1"] == kinds["Breakout-MinAtar"] == "jax" and kinds["gridworld"] == "finite"
    env = make("chain-jax")
    assert int(env.env.action_space(env.params).n) == 2
