"""DQN and PQN through the jitted driver: configs, seeds, options, checkpoints, divergence."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.deep.dqn import DQNConfig, ReplayItem, make_dqn
from qlearn.agents.deep.pqn import PQNConfig
from qlearn.agents.registry import get_algo
from qlearn.envs.jax_envs import make_jax_env
from qlearn.envs.spec import Discrete, EnvSpec
from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import DeepTrainer, load_deep, make_jax_driver, train_deep

# tiny settings so each compiled program stays small
TINY = dict(net_arch=(16,), buffer_size=2000, learning_starts=100, batch_size=16, train_freq=4, gradient_steps=1)


def _leaves(run, seed):
    return [np.asarray(x[seed]) for x in jax.tree.leaves(run.params)]


def test_registry_and_config_fields_documented():
    for name, cls in (("dqn", DQNConfig), ("pqn", PQNConfig)):
        entry = get_algo(name)
        assert entry.kind == "deep" and entry.config_cls is cls
        for f in dataclasses.fields(cls):
            assert f.metadata["help"], f.name
            assert f.default is not dataclasses.MISSING


@pytest.mark.parametrize(
    "kwargs,word",
    [
        (dict(gamma=1.5), "gamma"),
        (dict(net_arch=()), "net_arch"),
        (dict(loss="l1"), "loss"),
        (dict(n_step=0), "n_step"),
        (dict(double="yes"), "double"),
        (dict(v_min=1.0, v_max=0.0), "v_max"),
        (dict(tau=0.0), "tau"),
        (dict(batch_size=2.5), "batch_size"),  # (mutmut: the integer check of batch_size survived)
        (dict(max_grad_norm=-1.0), "max_grad_norm"),  # (no test gave a negative clip norm)
    ],
)
def test_config_validation(kwargs, word):
    with pytest.raises(QLearnError, match=rf"\b{word}\b"):
        DQNConfig(**kwargs)


def test_pqn_config_validation():
    with pytest.raises(QLearnError, match="num_minibatches"):
        PQNConfig(num_envs=3, num_steps=5, num_minibatches=4)
    with pytest.raises(QLearnError, match=r"\blr_linear_decay\b"):
        PQNConfig(lr_linear_decay="yes")


def test_unknown_hyperparameter_and_zoo_spellings():
    with pytest.raises(QLearnError, match="Did you mean 'learning_rate'"):
        train_deep("CartPole-v1", "dqn", steps=10, learning_rat=0.1)
    with pytest.raises(QLearnError, match="Unknown JAX env"):
        train_deep("CartPol-v1", "dqn", steps=10)
    tiny = {k: v for k, v in TINY.items() if k != "net_arch"}
    trainer = DeepTrainer(  # the same program as the runs below (cached): no extra compile
        "CartPole-v1", "dqn", n_timesteps=400, seeds=2, chunk_steps=200, policy="MlpPolicy",
        policy_kwargs="dict(net_arch=[16])", **tiny,
    )
    assert trainer.config.net_arch == (16,) and trainer.steps == 400


def test_seeds_differ_and_same_seed_is_identical():
    run = train_deep("CartPole-v1", "dqn", steps=400, seeds=2, seed=3, chunk_steps=200, **TINY)
    again = train_deep("CartPole-v1", "dqn", steps=400, seeds=2, seed=3, chunk_steps=200, **TINY)
    assert any(not np.array_equal(a, b) for a, b in zip(_leaves(run, 0), _leaves(run, 1)))
    for s in range(2):
        for a, b in zip(_leaves(run, s), _leaves(again, s)):
            np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(run.episode_returns, again.episode_returns)
    assert run.episode_returns.shape[0] == 2 and np.all(run.num_episodes > 5)
    assert not np.array_equal(run.episode_returns[0, :5], run.episode_returns[1, :5])
    # metrics per chunk
    m = run.metrics[-1]
    assert m["step"] == 400 and m["loss"] is not None and m["epsilon"] < 1 and m["q_mean"] is not None
    # predict: one observation -> int, a batch -> array; evaluate -> (seeds, episodes)
    obs = np.zeros(4, np.float32)
    assert run.predict(obs) in (0, 1)
    assert run.predict(np.zeros((3, 4)), seed_index=1).shape == (3,)
    with pytest.raises(QLearnError, match="obs must have shape"):
        run.predict(np.zeros(5))
    returns = run.evaluate_episodes(3)
    assert returns.shape == (2, 3) and np.all(returns >= 8)


def test_checkpoint_resume_is_bit_identical(tmp_path):
    kw = dict(steps=400, seeds=2, seed=1, chunk_steps=200, **TINY)  # the same program as above: cached
    full = DeepTrainer("CartPole-v1", "dqn", **kw)
    full.train()
    part = DeepTrainer("CartPole-v1", "dqn", **kw)
    part.run_chunk()
    part.checkpoint(tmp_path / "ck")
    resumed = DeepTrainer.restore(tmp_path / "ck")
    assert resumed.step == 200
    run = resumed.train()
    for a, b in zip(jax.tree.leaves(full.carry), jax.tree.leaves(resumed.carry)):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b))
    np.testing.assert_array_equal(run.episode_returns, full.result().episode_returns)
    assert [m["chunk"] for m in run.metrics] == [1, 2]  # 1-based, continued across the restore
    # a trainer checkpoint also loads as a run
    assert load_deep(tmp_path / "ck").steps == 200


def test_save_load_roundtrip(tmp_path):
    run = train_deep("CartPole-v1", "dqn", steps=400, seeds=2, chunk_steps=200, **TINY)
    run.save(tmp_path / "run")
    back = load_deep(tmp_path / "run")
    obs = np.random.default_rng(0).normal(size=(16, 4)).astype(np.float32)
    for s in range(2):
        np.testing.assert_array_equal(run.q_values(obs, s), back.q_values(obs, s))
    np.testing.assert_array_equal(run.episode_returns, back.episode_returns)
    assert back.config == run.config and back.algo == "dqn"


def test_all_options_together():
    run = train_deep(
        "CartPole-v1", "dqn", steps=300, seeds=1, chunk_steps=300, double=True, dueling=True, n_step=3,
        prioritized=True, distributional=True, num_atoms=11, v_min=0.0, v_max=50.0, tau=0.5, num_envs=2,
        **{**TINY, "loss": "mse"},
    )
    assert run.metrics[-1]["loss"] is not None and np.isfinite(run.metrics[-1]["loss"])
    obs = np.array([[0.0, 0.0, 0.0, 0.0], [0.1, -0.5, 0.05, 0.3]], np.float32)
    q = run.q_values(obs)
    # C51's Q is the mean of each action's distribution over the 11 atoms on [0, 50]
    # (NumPy from the raw logits; a bound such as 0 <= q <= 50 would hold by construction)
    from qlearn.agents.deep.dqn import make_network
    from qlearn.train.deep.trainer import make_config

    logits = np.asarray(make_network(make_config("dqn", run.config), run.env_spec).apply(
        jax.tree.map(lambda x: x[0], run.params), obs), np.float64)
    assert logits.shape == (2, 2, 11)
    probs = np.exp(logits - logits.max(-1, keepdims=True))
    probs /= probs.sum(-1, keepdims=True)
    np.testing.assert_allclose(q, probs @ np.linspace(0.0, 50.0, 11), rtol=1e-5)


def test_divergence_stops_with_the_step():
    with pytest.raises(QLearnError, match=r"diverged between env steps \d+ and \d+.*lower learning_rate or set "
                                          r"max_grad_norm\."):
        train_deep("CartPole-v1", "dqn", steps=400, chunk_steps=200, learning_rate=1e30, max_grad_norm=0.0, **{**TINY, "learning_starts": 16})


@pytest.mark.heavy
def test_divergence_advice_names_only_what_the_algorithm_has():
    """NAF has no max_grad_norm: its divergence sentence does not tell the user to set one."""
    with pytest.raises(QLearnError, match=r"infinite \(seed index 0\); lower learning_rate\.$"):
        train_deep("target-jax", "naf", steps=400, chunk_steps=200, learning_rate=1e30, net_arch=(8,), batch_size=16,
                   buffer_size=200, learning_starts=16)


def test_truncation_bootstraps_and_final_obs_is_stored():
    """A gymnax time limit of 5 steps: the truncated transition keeps discount γ, its next_obs is
    the true last observation (not the reset one), and the next stored obs starts a new episode."""
    env, params = make_jax_env("CartPole-v1")
    params = params.replace(max_steps_in_episode=5)
    info = EnvSpec((4,), "float32", Discrete(2))
    config = DQNConfig(
        learning_starts=10**6, buffer_size=64, net_arch=(8,), n_step=1, exploration_initial_eps=0.0, exploration_final_eps=0.0
    )
    agent = make_dqn(config, info, 100)
    init, run = make_jax_driver(agent, env, params, 1)
    carry = init(jax.random.split(jax.random.PRNGKey(0), 1))
    carry, out = run(carry, jax.random.split(jax.random.PRNGKey(1), 1), {}, 0, 0, 12)
    st = jax.tree.map(lambda x: np.asarray(x[0]), carry.agent.replay.storage)
    done = np.asarray(out["done"][0, :, 0])
    ends = np.flatnonzero(done)
    assert len(ends) >= 1
    for t in ends:
        assert st.discount[t] in (0.0, np.float32(0.99))
        if out["episode_length"][0, t, 0] == 5:  # truncated by the limit
            assert np.isclose(st.discount[t], 0.99)
        assert not np.allclose(st.next_obs[t], st.obs[t + 1])  # next episode starts fresh
    for t in range(11):
        if not done[t]:
            np.testing.assert_array_equal(st.next_obs[t], st.obs[t + 1])


def test_pqn_runs_and_seeds_differ():
    run = train_deep(
        "CartPole-v1", "pqn", steps=512, seeds=2, chunk_steps=256, num_envs=4, num_steps=16,
        num_minibatches=4, num_epochs=2, net_arch=(16,),
    )
    assert len(run.metrics) == 2 and run.metrics[-1]["loss"] is not None
    assert any(not np.array_equal(a, b) for a, b in zip(_leaves(run, 0), _leaves(run, 1)))
    assert run.evaluate_episodes(2).shape == (2, 2)


@pytest.mark.parametrize("extra", [dict(double=False), dict(double=True), dict(distributional=True, v_min=0.0, v_max=20.0)])
def test_a_stack_of_minibatches_equals_one_update_per_minibatch(extra):
    """The learner step on a (G, B) stack (uniform replay's round) runs the target net once over
    all G·B next observations; G calls on one (B,) minibatch each (prioritized replay's round)
    run it per step. Same batches, same updates: params and TD errors agree to rounding."""
    cfg = DQNConfig(batch_size=8, n_step=1, net_arch=(16, 16), target_update_interval=1000, **extra)
    learner = make_dqn(cfg, EnvSpec((3,), "float32", Discrete(2)), 1000).learner
    state = learner.init(jax.random.PRNGKey(0))
    # move the target away from the online net so that using the wrong one would show
    state = state._replace(target_params=jax.tree.map(lambda x: x * 0.5, state.target_params))
    rng = np.random.default_rng(0)
    G, B = 16, 8
    batch = ReplayItem(
        jnp.asarray(rng.normal(size=(G, B, 3)), jnp.float32), jnp.asarray(rng.integers(0, 2, (G, B)), jnp.int32),
        jnp.asarray(rng.normal(size=(G, B)), jnp.float32), jnp.asarray(0.99 * (rng.random((G, B)) > 0.15), jnp.float32),
        jnp.asarray(rng.normal(size=(G, B, 3)), jnp.float32),
    )
    key, step = jax.random.PRNGKey(3), jnp.int32(100)
    a, td_a, ma = jax.jit(learner.update)(state, batch, jnp.ones((G, B)), key, step)

    def per_minibatch(state):
        def one(s, mb):
            s, td, m = learner.update(s, mb, jnp.ones((B,)), key, step)
            return s, (td, m["loss"])
        return jax.lax.scan(one, state, batch)

    b, (td_b, loss_b) = jax.jit(per_minibatch)(state)
    for x, y in zip(jax.tree.leaves(a.params), jax.tree.leaves(b.params)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(np.asarray(td_a), np.asarray(td_b), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(float(ma["loss"]), float(jnp.mean(loss_b)), rtol=1e-5)
    assert td_a.shape[:2] == (G, B)
    assert not np.allclose(np.asarray(jax.tree.leaves(a.params)[0]), np.asarray(jax.tree.leaves(state.params)[0]))


@pytest.mark.parametrize("kw", [
    dict(steps=1000, learning_starts=100, train_freq=64, n_step=1),
    dict(steps=1000, learning_starts=257, train_freq=256, n_step=1),  # the first multiple after it is 512
    dict(steps=900, learning_starts=0, train_freq=1, n_step=3),  # the n-step window gates the start
    dict(steps=1000, learning_starts=300, train_freq=50, n_step=1, num_envs=4),
])
def test_training_rounds_counts_what_a_run_does(kw):
    """The linear lr decay ends at the run's last gradient step only if ``training_rounds`` counts
    the rounds exactly: compare with Adam's step count after a real run."""
    from qlearn.agents.deep.dqn import training_rounds

    steps = kw.pop("steps")
    trainer = DeepTrainer("CartPole-v1", "dqn", steps=steps, seed=0, chunk_steps=steps, gradient_steps=2,
                          net_arch=(8,), buffer_size=1000, batch_size=8, **kw)
    trainer.train()
    counts = [x for x in jax.tree.leaves(trainer.carry.agent.learner.opt_state) if jnp.issubdtype(x.dtype, jnp.integer)]
    expected = training_rounds(trainer.config, trainer.total_vec_steps * trainer.num_envs) * 2
    assert expected > 0 and counts and all(int(np.asarray(c).reshape(-1)[0]) == expected for c in counts), (expected, counts)


def test_runs_on_unnamed_jax_envs_evaluate_on_their_own_env():
    """A JaxEnv with arguments has no name that rebuilds it: its evaluator must not be shared
    with another such env's (it once was, cached under the name None)."""
    import qlearn as ql
    from qlearn.train.deep.trainer import resolve_env

    kw = dict(steps=200, chunk_steps=200, net_arch=(8,), buffer_size=200, learning_starts=100, batch_size=8,
              train_freq=4, gradient_steps=1)
    run = train_deep(ql.make("chain-jax", step_reward=0.0), "dqn", **kw)
    free = run.evaluate_episodes(8)
    run._env_handle = resolve_env(ql.make("chain-jax", step_reward=-1.0))
    costly = run.evaluate_episodes(8)
    assert np.all(free >= 0) and np.all(costly < free + 1e-6) and np.any(costly < 0)
