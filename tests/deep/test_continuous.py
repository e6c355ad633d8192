"""Continuous-action agents (NAF, DDPG, TD3): NAF's quadratic form by hand, the Box bounds, the
exploration noise's numbers, determinism, checkpoints, the host loop and the bad-input sentences.

TD3's and DDPG's learner step by hand: ``test_td3_update.py``; learning: ``test_continuous_learning.py``.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.deep.continuous import OU_DT, OU_THETA, ContinuousConfig, from_env, make_actor, to_env
from qlearn.agents.deep.dqn import ReplayItem
from qlearn.agents.deep.naf import NAFConfig, NAFNetwork, lower_triangular, make_naf, quadratic_q
from qlearn.agents.deep.protocol import Transition
from qlearn.agents.deep.td3 import TD3Config, make_td3
from qlearn.envs.spec import Box, Discrete, EnvSpec
from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import DeepTrainer, train_deep

TINY = dict(net_arch=(16,), batch_size=16, buffer_size=1000, learning_starts=50)
ALGOS = ("td3", "ddpg", "naf")


def _leaves(tree):
    return [np.asarray(x) for x in jax.tree.leaves(tree)]


# -- NAF's quadratic form ------------------------------------------------------------------


def test_lower_triangular_by_hand():
    chol = np.asarray(lower_triangular(jnp.array([0.0, 2.0, np.log(3.0), -1.0, 0.5, np.log(0.5)]), 3))
    want = np.array([[1.0, 0.0, 0.0], [2.0, 3.0, 0.0], [-1.0, 0.5, 0.5]])
    np.testing.assert_allclose(chol, want, rtol=1e-6)
    assert np.asarray(lower_triangular(jnp.array([np.log(2.0)]), 1)).tolist() == [[pytest.approx(2.0)]]


@pytest.mark.parametrize("d", [1, 3])
def test_naf_q_is_maximal_at_mu_with_value_v(d):
    rng = np.random.default_rng(d)
    entries = rng.normal(size=d * (d + 1) // 2)
    chol = np.asarray(lower_triangular(jnp.asarray(entries, jnp.float32), d), np.float64)
    P = chol @ chol.T
    assert np.all(np.linalg.eigvalsh(P) > 0)  # positive definite: exp diagonal
    v, mu = 0.7, rng.uniform(-1, 1, d)
    q = lambda u: float(quadratic_q(jnp.float32(v), jnp.asarray(mu, jnp.float32), jnp.asarray(chol, jnp.float32),  # noqa: E731
                                    jnp.asarray(u, jnp.float32)))
    assert q(mu) == pytest.approx(v, abs=1e-6)
    for _ in range(20):
        u = rng.uniform(-1, 1, d)
        by_hand = v - 0.5 * (u - mu) @ P @ (u - mu)
        assert q(u) == pytest.approx(by_hand, rel=1e-5, abs=1e-5)
        assert q(u) < v


@pytest.mark.parametrize("d", [1, 3])
def test_naf_network_shapes(d):
    net = NAFNetwork(d, (8,))
    params = net.init(jax.random.PRNGKey(0), jnp.zeros((1, 4)))
    v, mu, chol = net.apply(params, jnp.ones((5, 4)))
    assert v.shape == (5,) and mu.shape == (5, d) and chol.shape == (5, d, d)
    assert np.all(np.abs(np.asarray(mu)) <= 1)
    assert np.all(np.triu(np.asarray(chol), 1) == 0) and np.all(np.diagonal(np.asarray(chol), 0, 1, 2) > 0)


def test_naf_learner_target_is_r_plus_gamma_v_of_target_net():
    """One NAF gradient step: the TD errors r + γ^m·V′(s′) − Q(s, a), with V′ from the target net
    (moved away from the online one) and Q from the heads by the formula, and the Polyak step."""
    spec = EnvSpec((2,), "float32", Box(-1.0, 1.0, (2,)))
    config = NAFConfig(net_arch=(8,), batch_size=3, learning_starts=0, gamma=0.9, tau=0.1)
    agent = make_naf(config, spec, 100)
    state = agent.learner.init(jax.random.PRNGKey(0))
    leaves, tdef = jax.tree.flatten(state.params)
    target = jax.tree.unflatten(tdef, [x + 0.2 for x in leaves])
    state = state._replace(target_params=target)
    rng = np.random.default_rng(0)
    obs, nxt = rng.normal(size=(3, 2)).astype(np.float32), rng.normal(size=(3, 2)).astype(np.float32)
    act = rng.uniform(-1, 1, (3, 2)).astype(np.float32)
    # n-step items' discounts (γ³, a terminal, γ²): the target bootstraps with the item's γ^m, not γ
    rew, disc = np.array([1.0, -0.5, 0.2], np.float32), np.array([0.729, 0.0, 0.81], np.float32)
    batch = ReplayItem(*map(jnp.asarray, (obs, act, rew, disc, nxt)))
    new, td, metrics = jax.jit(agent.learner.update)(state, batch, jnp.ones(3), jax.random.PRNGKey(1), jnp.int32(0))
    net = NAFNetwork(2, (8,), 1, True)
    v, mu, chol = (np.asarray(x, np.float64) for x in net.apply(state.params, obs))
    v_next = np.asarray(net.apply(target, nxt)[0], np.float64)
    q = np.array([v[i] - 0.5 * (act[i] - mu[i]) @ chol[i] @ chol[i].T @ (act[i] - mu[i]) for i in range(3)])
    want = rew + disc * v_next - q
    np.testing.assert_allclose(np.asarray(td), want, rtol=1e-5, atol=1e-5)
    assert metrics["loss"] == pytest.approx(np.mean(want**2), rel=1e-5)
    for p, t, t_new in zip(_leaves(new.params), _leaves(target), _leaves(new.target_params)):
        np.testing.assert_allclose(t_new, 0.1 * p + 0.9 * t, rtol=1e-5, atol=1e-6)


# -- actions: squashing, bounds, noise -------------------------------------------------------

SPEC = EnvSpec((2,), "float32", Box([-1.0, 0.0], [3.0, 0.5], (2,)))
LOW, HIGH = np.array([-1.0, 0.0], np.float32), np.array([3.0, 0.5], np.float32)


def test_rescaling_by_hand_and_round_trip():
    u = jnp.array([[-1.0, 1.0], [0.0, 0.0], [0.5, -0.5]])
    a = np.asarray(to_env(u, LOW, HIGH))
    np.testing.assert_allclose(a, [[-1.0, 0.5], [1.0, 0.25], [2.0, 0.125]], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(from_env(jnp.asarray(a), LOW, HIGH)), u, atol=1e-6)


def _acts(config, policy_value, steps, envs_key=0, step=10**6):
    actor = make_actor(config, SPEC, "td3", lambda params, obs: jnp.full(obs.shape[:1] + (2,), policy_value))
    state = actor.init(jax.random.PRNGKey(0))
    obs = jnp.zeros((config.num_envs, 2))
    out = []
    for k in range(steps):
        a, state = actor.act(None, state, obs, jax.random.PRNGKey(envs_key * 10_000 + k), jnp.int32(step))
        out.append(np.asarray(a))
    return np.stack(out), state, actor


@pytest.mark.parametrize("noise", ["normal", "ornstein-uhlenbeck"])
def test_actions_never_leave_the_box(noise):
    config = ContinuousConfig(noise_type=noise, noise_std=50.0, num_envs=64, learning_starts=0)
    acts, _, _ = _acts(config, 0.99, 20)
    assert np.all(acts >= LOW) and np.all(acts <= HIGH)
    assert np.any(acts == LOW) and np.any(acts == HIGH)  # the noise reaches both bounds and is clipped


def test_normal_noise_std_in_the_scaled_range():
    config = ContinuousConfig(noise_type="normal", noise_std=0.1, num_envs=4000, learning_starts=0)
    acts, _, _ = _acts(config, 0.0, 1)
    u = np.asarray(from_env(jnp.asarray(acts[0]), LOW, HIGH))
    np.testing.assert_allclose(u.mean(0), 0.0, atol=0.01)
    np.testing.assert_allclose(u.std(0), 0.1, rtol=0.05)
    greedy, _, _ = _acts(ContinuousConfig(noise_type="none", num_envs=3, learning_starts=0), 0.0, 1)
    np.testing.assert_allclose(greedy[0], np.tile([1.0, 0.25], (3, 1)))


def test_ornstein_uhlenbeck_variance_and_reset():
    """After n steps from 0 the OU process x ← x(1 − θdt) + σ√dt·N(0, 1) has variance
    σ²dt·(1 − ρ^2n)/(1 − ρ²), ρ = 1 − θdt; the env's episode end resets it to 0."""
    sigma, n = 0.5, 60
    config = ContinuousConfig(noise_type="ornstein-uhlenbeck", noise_std=sigma, num_envs=4000, learning_starts=0)
    _, state, actor = _acts(config, 0.0, n)
    rho = 1 - OU_THETA * OU_DT
    want = sigma**2 * OU_DT * (1 - rho ** (2 * n)) / (1 - rho**2)
    assert np.var(np.asarray(state.noise)) == pytest.approx(want, rel=0.06)
    assert want > 3 * sigma**2 * OU_DT  # correlated: far above one step's variance
    done = jnp.arange(4000) % 2 == 0
    tr = Transition(jnp.zeros((4000, 2)), jnp.zeros((4000, 2)), jnp.zeros(4000), done, jnp.zeros(4000, bool),
                    jnp.zeros((4000, 2)))
    new, _, _ = actor.observe(state, tr, jnp.int32(0))
    assert np.all(np.asarray(new.noise)[::2] == 0) and np.all(np.asarray(new.noise)[1::2] == np.asarray(state.noise)[1::2])


def test_observe_stores_normalised_actions_and_discounts():
    """The replay item of a transition: the env action mapped back to [-1, 1], the reward, and
    γ·(1 − terminated) (a truncation still bootstraps)."""
    config = ContinuousConfig(gamma=0.9, num_envs=3)
    actor = make_actor(config, SPEC, "td3", None)
    tr = Transition(jnp.ones((3, 2)), jnp.array([[-1.0, 0.5], [1.0, 0.25], [3.0, 0.0]]), jnp.array([1.0, -2.0, 0.5]),
                    jnp.array([False, True, False]), jnp.array([False, False, True]), 2 * jnp.ones((3, 2)))
    _, item, valid = actor.observe(actor.init(None), tr, jnp.int32(5))
    np.testing.assert_allclose(np.asarray(item.action), [[-1.0, 1.0], [0.0, 0.0], [1.0, -1.0]], atol=1e-6)
    np.testing.assert_allclose(np.asarray(item.discount), [0.9, 0.0, 0.9], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(item.reward), [1.0, -2.0, 0.5])
    np.testing.assert_array_equal(np.asarray(item.next_obs), 2 * np.ones((3, 2)))
    assert bool(valid)


def test_random_actions_until_learning_starts():
    config = ContinuousConfig(noise_type="none", num_envs=4000, learning_starts=400_000)  # env steps: 100 vector steps
    acts, _, _ = _acts(config, 0.0, 1, step=99)
    assert np.all(np.abs(acts[0].mean(0) - (LOW + HIGH) / 2) <= 0.02 * (HIGH - LOW))
    np.testing.assert_allclose(acts[0].std(0), (HIGH - LOW) / math.sqrt(12), rtol=0.05)
    after, _, _ = _acts(config, 0.0, 1, step=100)
    np.testing.assert_allclose(after[0], np.tile([1.0, 0.25], (4000, 1)))


# -- runs ------------------------------------------------------------------------------------


# TD3 explores with OU noise here (its state is part of the actor); the checkpoint test reuses
# this run's compiled programs (same algo, config and length)
RUNS = {"td3": dict(steps=300, seeds=2, chunk_steps=150, noise_type="ornstein-uhlenbeck", **TINY),
        "naf": dict(steps=300, seeds=2, chunk_steps=150, **TINY)}


@pytest.mark.parametrize("algo", list(RUNS))
def test_seeds_differ_same_seed_identical_and_bounds(algo):
    run = train_deep("target-jax", algo, seed=3, **RUNS[algo])
    again = train_deep("target-jax", algo, seed=3, **RUNS[algo])
    for a, b in zip(_leaves(run.params), _leaves(again.params)):
        np.testing.assert_array_equal(a, b)
    assert any(not np.array_equal(a[0], a[1]) for a in _leaves(run.params))
    obs = np.linspace(-50, 50, 101, dtype=np.float32)[:, None]  # far outside the targets' range
    for s in range(2):
        a = run.predict(obs, seed_index=s)
        assert a.shape == (101, 1) and np.all(np.abs(a) <= 2.0)
    assert run.predict(np.zeros(1, np.float32)).shape == (1,)
    m = run.metrics[-1]
    assert m["step"] == 300 and m["noise_std"] == pytest.approx(0.1) and m["episodes"] == 300
    assert run.evaluate_episodes(4).shape == (2, 4)


def test_checkpoint_resume_is_bit_identical_and_run_round_trips(tmp_path):
    kw = dict(seed=1, **RUNS["td3"])
    full = DeepTrainer("target-jax", "td3", **kw)
    full.train()
    part = DeepTrainer("target-jax", "td3", **kw)
    part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    resumed = DeepTrainer.restore(tmp_path / "ck")
    run = resumed.train()
    for a, b in zip(jax.tree.leaves(full.carry), jax.tree.leaves(resumed.carry)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    run.save(tmp_path / "run")
    back = ql.load(tmp_path / "run")
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 1)).astype(np.float32)
    for s in range(2):
        np.testing.assert_array_equal(run.predict(obs, s), back.predict(obs, s))
    assert back.config == run.config and back.algo == "td3"
    with pytest.raises(QLearnError, match="no Q-values"):
        back.q_values(obs)


def test_a_run_saved_before_runs_kept_the_critics_still_loads(tmp_path):
    """DDPG / TD3 run files written before the critics were kept hold the policy net's params
    under ``params/`` alone: they load, act as before, and action_values says why it has none."""
    from qlearn.io.checkpoint import load_checkpoint, save_checkpoint

    run = DeepTrainer("target-jax", "td3", seed=1, **RUNS["td3"]).train()
    run.save(tmp_path / "run")
    meta, arrays = load_checkpoint(tmp_path / "run")
    old = {("params/" + k[len("params/actor/"):] if k.startswith("params/actor/") else k): v
           for k, v in arrays.items() if not k.startswith("params/critic/")}
    save_checkpoint(tmp_path / "old", meta, old)
    back = ql.load(tmp_path / "old")
    obs = np.random.default_rng(0).uniform(-1, 1, (16, 1)).astype(np.float32)
    for s in range(2):
        np.testing.assert_array_equal(run.predict(obs, s), back.predict(obs, s))
    with pytest.raises(QLearnError, match="saved before runs kept the critics"):
        back.action_values(obs, np.zeros((16, 3, 1), np.float32))
    assert run.action_values(obs, np.zeros((16, 3, 1), np.float32)).shape == (16, 3)


def test_host_loop_gymnasium_pendulum_resumes_bit_identically(tmp_path):
    kw = dict(steps=80, seeds=1, seed=0, chunk_steps=40, **dict(TINY, learning_starts=30))
    full = DeepTrainer("gymnasium:Pendulum-v1", "ddpg", **kw)
    run = full.train()
    part = DeepTrainer("gymnasium:Pendulum-v1", "ddpg", **kw)
    part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    resumed = DeepTrainer.restore(tmp_path / "ck")
    resumed.train()
    for a, b in zip(jax.tree.leaves(full.carry.agent), jax.tree.leaves(resumed.carry.agent)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    log = full.host.action_log()
    assert log.dtype == np.float32 and log.shape == (80, 1, 1) and np.all(np.abs(log) <= 2.0)
    assert np.all(np.abs(run.predict(np.array([[1.0, 0.0, 8.0], [-1.0, 0.0, -8.0]]))) <= 2.0)
    returns = run.evaluate_episodes(2)
    assert returns.shape == (1, 2) and np.all(returns < 0)


# -- bad input -------------------------------------------------------------------------------


@pytest.mark.parametrize("algo", ALGOS)
def test_discrete_env_is_refused_in_one_sentence(algo):
    with pytest.raises(QLearnError, match=rf"^{algo} needs a Box \(continuous\) action space; env CartPole-v1 has "
                                          r"Discrete\(2\): use dqn or pqn\.$"):
        train_deep("CartPole-v1", algo, steps=10)


def test_infinite_bounds_are_refused():
    spec = EnvSpec((3,), "float32", Box(-np.inf, np.inf, (2,)), "my-env")
    with pytest.raises(QLearnError, match=r"td3 squashes its actions into the Box bounds, which must be finite; env "
                                          r"my-env has Box\(low=-inf, high=inf, shape=\(2,\)\)"):
        make_td3(TD3Config(), spec, 10)


@pytest.mark.parametrize("value", ["pink", -0.1, True, [0.1]])
def test_action_noise_must_be_a_name_or_a_number(value):
    with pytest.raises(QLearnError, match=r"^action_noise must be a noise name \(normal, ornstein-uhlenbeck, none\) "
                                          r"or a number >= 0 \(the std of normal noise\), got"):
        TD3Config(action_noise=value)


def test_action_noise_spellings():
    assert (TD3Config(action_noise="0.3").noise_type, TD3Config(action_noise="0.3").noise_std) == ("normal", 0.3)
    c = TD3Config(action_noise="ornstein-uhlenbeck", noise_std=0.5)
    assert (c.noise_type, c.noise_std, c.action_noise) == ("ornstein-uhlenbeck", 0.5, None)
    with pytest.raises(QLearnError, match="noise_type must be one of normal, ornstein-uhlenbeck, none, got 'ou'"):
        TD3Config(noise_type="ou")
    for kwargs, word in ((dict(policy_delay=0), "policy_delay"), (dict(target_noise_clip=-1), "target_noise_clip"),
                         (dict(tau=0), "tau"), (dict(n_critics=0), "n_critics")):
        with pytest.raises(QLearnError, match=rf"\b{word}\b"):  # the parameter's own name, not a longer one
            TD3Config(**kwargs)


def test_discrete_spec_is_refused_before_anything_is_built():
    with pytest.raises(QLearnError, match="naf needs a Box"):
        make_naf(NAFConfig(), EnvSpec((2,), "float32", Discrete(3)), 10)


def test_gymnax_box_envs_by_name():
    from qlearn.train.deep.setup import resolve_env

    assert resolve_env("Pendulum-v1").spec.action_space == Box(-2.0, 2.0, (1,))
    assert resolve_env("MountainCarContinuous-v0").spec.action_space == Box(-1.0, 1.0, (1,))
    run = ql.train("MountainCarContinuous-v0", algo="naf", steps=200, **dict(TINY, learning_starts=100))
    assert run.metrics[-1]["loss"] is not None and run.metrics[-1]["step"] == 200
    assert np.all(np.abs(run.predict(np.array([[-0.5, 0.0], [0.4, 0.07]], np.float32))) <= 1.0)


def test_naf_action_values_peak_at_the_greedy_action_and_plot(tmp_path):
    """Q(s, ·) of a NAF run over the action range: nowhere above its value at the greedy action,
    maximal on the grid next to it; the Q(s, ·) plot is written. TD3 keeps no critic in its run."""
    from qlearn.viz.plots import plot_action_values

    run = train_deep("target-jax", "naf", seed=3, **RUNS["naf"])  # cached program of the test above
    states = np.array([[-0.8], [0.0], [0.6]], np.float32)
    grid = np.linspace(-2, 2, 401, dtype=np.float32)
    q = run.action_values(states, np.broadcast_to(grid[None, :, None], (3, 401, 1)))
    greedy = run.predict(states)[:, 0]
    q_greedy = run.action_values(states, greedy[:, None, None])[:, 0]
    assert q.shape == (3, 401) and np.all(q <= q_greedy[:, None] + 1e-5)
    assert np.all(np.abs(grid[np.argmax(q, 1)] - greedy) <= 0.01 + 1e-6)
    path = plot_action_values(run, states, tmp_path / "q.png")
    assert path.stat().st_size > 10_000


def test_td3_action_values_are_the_first_critic_by_hand():
    """A TD3 run keeps its critics: ``action_values`` is Q₁(s, a) of the env action a mapped to
    [-1, 1] (a / 2 on target-jax's [-2, 2]), recomputed here in NumPy from the run's params."""
    run = train_deep("target-jax", "td3", seed=3, **RUNS["td3"])  # cached program of the test above
    states = np.array([[-0.8], [0.0], [0.6]], np.float32)
    actions = np.array([[[-2.0], [0.5], [2.0]], [[1.0], [-1.0], [0.0]], [[0.3], [1.9], [-0.7]]], np.float32)
    got = run.action_values(states, actions, seed_index=1)
    p = jax.tree.map(lambda x: np.asarray(x[1], np.float64), run.params.critic)["params"]
    w1, b1 = p["MLPTorso_0"]["TorchDense_0"]["kernel"], p["MLPTorso_0"]["TorchDense_0"]["bias"]
    w2, b2 = p["TorchDense_0"]["kernel"], p["TorchDense_0"]["bias"]
    for k in range(3):
        x = np.concatenate([states, actions[:, k] / 2.0], -1)
        want = (np.maximum(x @ w1 + b1, 0) @ w2 + b2)[:, 0]
        np.testing.assert_allclose(got[:, k], want, rtol=1e-5, atol=1e-6)
    assert np.ptp(got) > 1e-3  # the actions matter
