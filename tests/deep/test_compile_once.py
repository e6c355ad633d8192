"""The deep chunk program compiles once per run, also for envs whose reset returns weakly typed
leaves (gymnax Pendulum's ``last_u = jnp.array(0.0)``): a second compile cost ~5 s per run."""

import pytest

from qlearn.train.deep.trainer import DeepTrainer


def test_pendulum_chunk_program_compiles_once():
    t = DeepTrainer("Pendulum-v1", "ddpg", steps=300, seeds=1, learning_starts=100, batch_size=16,
                    net_arch=[8], buffer_size=300, chunk_steps=100)
    t.run_chunk()
    t.run_chunk()
    t.run_chunk()
    assert t._run._cache_size() == 1


# -- run-time hyperparameters: values of the program, not constants baked into it ----------------

import jax  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402

from qlearn.train.deep import driver as deep_driver  # noqa: E402

from qlearn.train.deep import host
from qlearn.train.deep.trainer import train_deep  # noqa: E402

SMALL = dict(net_arch=(16,), buffer_size=600, learning_starts=64, batch_size=16, train_freq=4, gradient_steps=1,
             target_update_interval=32, n_step=1)
# each changes only run-time fields of its Config (qlearn.train.deep.setup)
CHANGES = {
    "dqn": ({"learning_rate": 1e-3, "gamma": 0.99, "tau": 1.0, "exploration_final_eps": 0.05},
            {"learning_rate": 3e-3, "gamma": 0.9, "tau": 0.5, "exploration_final_eps": 0.2,
             "exploration_initial_eps": 0.8, "exploration_fraction": 0.3}),
    "pqn": ({"learning_rate": 3e-4, "q_lambda": 0.65, "gamma": 0.99},
            {"learning_rate": 1e-3, "q_lambda": 0.3, "gamma": 0.95, "exploration_final_eps": 0.2}),
}
PQN_SMALL = dict(net_arch=(16,), num_envs=4, num_steps=16, num_minibatches=4, num_epochs=2)


def _params(run):
    return [np.asarray(x) for x in jax.tree.leaves(run.params)]


def _train(env, algo, steps, hp):
    base = SMALL if algo == "dqn" else PQN_SMALL
    return train_deep(env, algo, steps=steps, seeds=2, seed=5, chunk_steps=steps // 2, **{**base, **hp})


@pytest.mark.parametrize("algo", ["dqn", "pqn"])
def test_a_run_that_changes_only_run_time_values_reuses_the_program_and_honours_them(algo):
    """Run B after run A (same shapes, other learning rate, γ, ε, τ or λ) compiles nothing, and
    gives bit for bit what B gives in a process where it compiled its own program; A ≠ B."""
    a, b = CHANGES[algo]
    deep_driver._PROGRAMS.clear()
    alone = _train("chain-jax", algo, 512, b)
    deep_driver._PROGRAMS.clear()
    first = _train("chain-jax", algo, 512, a)
    (program,) = deep_driver._PROGRAMS.values()
    after = _train("chain-jax", algo, 512, b)
    assert len(deep_driver._PROGRAMS) == 1 and program[1]._cache_size() == 1
    for x, y in zip(_params(after), _params(alone)):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(_params(first), _params(after)))
    assert after.config["learning_rate"] == b["learning_rate"]


def test_the_logged_epsilon_is_each_runs_own():
    a, b = CHANGES["dqn"]
    runs = [_train("chain-jax", "dqn", 512, hp) for hp in (a, b)]
    assert runs[0].metrics[-1]["epsilon"] == pytest.approx(a["exploration_final_eps"])
    assert runs[1].metrics[-1]["epsilon"] == pytest.approx(b["exploration_final_eps"])


def test_a_shape_change_compiles_a_new_program():
    deep_driver._PROGRAMS.clear()
    _train("chain-jax", "dqn", 512, {})
    _train("chain-jax", "dqn", 512, {"batch_size": 8})
    assert len(deep_driver._PROGRAMS) == 2


def test_host_loop_reuses_its_programs_across_run_time_values():
    a, b = CHANGES["dqn"]
    host._PROGRAMS.clear()
    alone = _train("gymnasium:CartPole-v1", "dqn", 200, b)
    host._PROGRAMS.clear()
    _train("gymnasium:CartPole-v1", "dqn", 200, a)
    (programs,) = host._PROGRAMS.values()
    after = _train("gymnasium:CartPole-v1", "dqn", 200, b)
    assert len(host._PROGRAMS) == 1 and programs.observe_act._cache_size() == 1
    for x, y in zip(_params(after), _params(alone)):
        np.testing.assert_array_equal(x, y)


@pytest.mark.parametrize("algo", ["td3", "naf"])
def test_continuous_agents_reuse_their_program_across_run_time_values(algo):
    """TD3 and NAF: another learning rate, γ, τ and exploration noise std compile nothing and
    give bit for bit the run compiled alone."""
    small = dict(net_arch=(8,), buffer_size=300, learning_starts=50, batch_size=16, chunk_steps=100)
    a = dict(learning_rate=1e-3, gamma=0.98, tau=0.005, noise_std=0.1)
    b = dict(learning_rate=3e-3, gamma=0.9, tau=0.05, noise_std=0.3)

    def train(hp):
        return train_deep("Pendulum-v1", algo, steps=200, seeds=2, seed=1, **small, **hp)

    deep_driver._PROGRAMS.clear()
    alone = train(b)
    deep_driver._PROGRAMS.clear()
    first = train(a)
    after = train(b)
    assert len(deep_driver._PROGRAMS) == 1
    for x, y in zip(_params(after), _params(alone)):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(_params(first), _params(after)))


@pytest.mark.heavy
def test_hdqn_reuses_its_program_across_run_time_values():
    """h-DQN: another learning rate, γ, τ and meta ε schedule (both levels' learners read them)
    compile nothing and give bit for bit the run compiled alone; the two runs differ."""
    tiny = dict(net_arch=(16,), buffer_size=400, meta_buffer_size=200, learning_starts=64, batch_size=16, train_freq=8,
                gradient_steps=2, target_update_interval=50, controller_anneal=50)
    a = dict(learning_rate=1e-3, gamma=0.9, tau=1.0, exploration_final_eps=0.1)
    b = dict(learning_rate=3e-3, gamma=0.8, tau=0.5, exploration_final_eps=0.3, exploration_initial_eps=0.7,
             exploration_fraction=0.3)

    def train(hp):
        return train_deep("chain-jax", "h-dqn", steps=400, seeds=2, seed=1, chunk_steps=200, **{**tiny, **hp})

    deep_driver._PROGRAMS.clear()
    alone = train(b)
    deep_driver._PROGRAMS.clear()
    first = train(a)
    (program,) = deep_driver._PROGRAMS.values()
    after = train(b)
    assert len(deep_driver._PROGRAMS) == 1 and program[1]._cache_size() == 1
    for x, y in zip(_params(after), _params(alone)):
        np.testing.assert_array_equal(x, y)
    assert any(not np.array_equal(x, y) for x, y in zip(_params(first), _params(after)))
    assert after.config["gamma"] == b["gamma"]
