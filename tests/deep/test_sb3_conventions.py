"""DQN against Stable-Baselines3's conventions (``stable_baselines3/dqn/dqn.py``,
``common/off_policy_algorithm.py``, ``common/utils.py``), each written out here as SB3 counts it:
the ``sb3`` preset's defaults, ε at a given env step, target updates per env step, the number of
gradient steps with ``gradient_steps=-1``, uniform warm-up actions, torch initialisation, and
the RL Zoo spellings a zoo file may use (issue #13)."""

import dataclasses
import inspect
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.deep.dqn import DQNConfig, make_dqn, sync_count, training_rounds
from qlearn.core.networks import QNetwork
from qlearn.envs.spec import Discrete, EnvSpec
from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import DeepTrainer
from qlearn.train.deep.setup import make_config

SPEC = EnvSpec((4,), "float32", Discrete(2))
# SB3 2.x DQN.__init__ defaults (and DQNPolicy's net_arch [64, 64]); checked against the signature
# below when SB3 is installed
SB3_DQN_DEFAULTS = dict(
    learning_rate=1e-4, buffer_size=1_000_000, learning_starts=100, batch_size=32, tau=1.0, gamma=0.99,
    train_freq=4, gradient_steps=1, target_update_interval=10_000, exploration_fraction=0.1,
    exploration_initial_eps=1.0, exploration_final_eps=0.05, max_grad_norm=10,
)


def test_sb3_preset_is_sb3s_plain_dqn_with_its_defaults():
    config = make_config("dqn", {"preset": "sb3"})
    for name, value in SB3_DQN_DEFAULTS.items():
        assert getattr(config, name) == value, name
    assert config.net_arch == (64, 64)
    assert (config.double, config.n_step, config.layer_norm, config.lr_linear_decay, config.dueling,
            config.prioritized, config.distributional, config.loss) == (False, 1, False, False, False, False, False, "huber")
    assert config.torch_init and config.random_warmup
    # a zoo entry lists what differs from SB3's defaults; the rest stays SB3's, not qlearn's
    zoo = make_config("dqn", {"preset": "sb3", "learning_rate": 2.3e-3, "policy_kwargs": "dict(net_arch=[256, 256])"})
    assert zoo.learning_rate == 2.3e-3 and zoo.net_arch == (256, 256) and zoo.target_update_interval == 10_000
    assert make_config("dqn", {}) == DQNConfig()  # no preset: qlearn's defaults, unchanged
    with pytest.raises(QLearnError, match="Unknown preset of dqn 'sb2'. Did you mean 'sb3'"):
        make_config("dqn", {"preset": "sb2"})
    with pytest.raises(QLearnError, match="algo 'pqn' has no presets, got preset='sb3'"):
        make_config("pqn", {"preset": "sb3"})
    assert make_config("td3", {"preset": "sb3"}).buffer_size == 1_000_000  # TD3/DDPG have SB3's too


def test_sb3_defaults_match_the_installed_sb3():
    sb3 = pytest.importorskip("stable_baselines3")
    params = inspect.signature(sb3.DQN.__init__).parameters
    for name, value in SB3_DQN_DEFAULTS.items():
        assert params[name].default == value, name


@pytest.mark.parametrize("step,num_envs", [(0, 1), (4000, 1), (1000, 4), (8000, 1), (30_000, 1)])
def test_epsilon_at_an_env_step_is_sb3s(step, num_envs):
    """SB3 acts at env step t (t steps done) with ε = LinearSchedule(progress_remaining = 1 − t/total):
    start + (t/total)·(end − start)/fraction while t/total ≤ fraction, then end. With 4 envs,
    vector step 1000 is env step 4000."""
    total, fraction, start, end = 50_000, 0.16, 1.0, 0.04
    config = DQNConfig(exploration_fraction=fraction, exploration_final_eps=end, num_envs=num_envs)
    agent = make_dqn(config, SPEC, total)
    t = step * num_envs
    expected = end if t / total > fraction else start + (t / total) * (end - start) / fraction
    assert float(agent.actor.exploration(jnp.int32(step))["epsilon"]) == pytest.approx(expected, abs=1e-6)
    if step == 4000:
        assert expected == pytest.approx(0.52)


@pytest.mark.parametrize("interval,num_envs", [(10, 1), (10, 4), (3, 8), (250, 1), (7, 2)])
def test_target_update_count_is_sb3s(interval, num_envs):
    """SB3's ``_on_step`` runs after every vector step and updates the target when its call count
    is a multiple of max(target_update_interval // n_envs, 1)."""
    config = DQNConfig(target_update_interval=interval, num_envs=num_envs)
    n_calls, syncs = 0, 0
    for step in range(2000):
        n_calls += 1
        syncs += n_calls % max(interval // num_envs, 1) == 0
        assert int(sync_count(config, step)) == syncs, step


def test_gradient_steps_minus_one_is_one_per_env_step_collected(train_freq=16, num_envs=2):
    """SB3: gradient_steps=-1 trains ``rollout.episode_timesteps`` = train_freq·n_envs steps per
    round. Counted by Adam's step count after a real run of a zoo-style entry on the sb3 preset."""
    config = DQNConfig(gradient_steps=-1, train_freq=train_freq, num_envs=num_envs)
    assert config.gradient_steps == train_freq * num_envs
    steps = 640
    trainer = DeepTrainer("CartPole-v1", "dqn", steps=steps, seed=0, chunk_steps=steps, preset="sb3", gradient_steps=-1,
                          train_freq=[train_freq, "step"], n_envs=num_envs, policy_kwargs="dict(net_arch=[8])",
                          buffer_size=1000, batch_size=8, learning_starts=100)
    assert trainer.config.torch_init and not trainer.config.double and trainer.config.gradient_steps == 32
    trainer.train()
    counts = [x for x in jax.tree.leaves(trainer.carry.agent.learner.opt_state) if jnp.issubdtype(x.dtype, jnp.integer)]
    # SB3 trains after every rollout with num_timesteps > learning_starts: rollouts end at env steps
    # k·train_freq·num_envs, k = 1..steps/(train_freq·num_envs)
    per_round = train_freq * num_envs
    sb3_rounds = sum(k * per_round > 100 for k in range(1, steps // per_round + 1))
    assert training_rounds(trainer.config, steps) == sb3_rounds
    assert all(int(np.asarray(c).reshape(-1)[0]) == sb3_rounds * per_round for c in counts), counts
    with pytest.raises(QLearnError, match="gradient_steps must be an integer >= 0, or -1"):
        DQNConfig(gradient_steps=-2)


def test_random_warmup_acts_uniformly_until_learning_starts():
    """SB3 samples the action space until ``num_timesteps >= learning_starts``, whatever ε is."""
    config = DQNConfig(random_warmup=True, learning_starts=100, exploration_initial_eps=0.0, exploration_final_eps=0.0,
                       net_arch=(8,), num_envs=2000, buffer_size=2000)
    agent = make_dqn(config, SPEC, 10_000)
    obs = jax.random.normal(jax.random.PRNGKey(1), (2000, 4))

    @jax.jit
    def differ_from_greedy(step):
        params = agent.learner.init(jax.random.PRNGKey(0)).params
        actions = agent.actor.act(params, None, obs, jax.random.PRNGKey(2), step)[0]
        return jnp.mean(actions != agent.greedy_action(params, obs)), jnp.mean(actions)

    # vector step 0 (env step 0 < 100): uniform, so about half the actions differ from the greedy ones
    differ, ones = differ_from_greedy(jnp.int32(0))
    assert 0.45 < float(differ) < 0.55 and 0.45 < float(ones) < 0.55
    assert float(differ_from_greedy(jnp.int32(1))[0]) == 0.0  # env step 2000 ≥ 100, ε 0: greedy


def test_torch_init_is_pytorch_linear():
    """nn.Linear: weights and biases U(±1/√fan_in), std 1/√(3·fan_in) (Flax's LeCun normal: 1/√fan_in, zero bias)."""
    net = QNetwork(num_actions=2, net_arch=(256, 256), torch_init=True)
    params = jax.jit(net.init)(jax.random.PRNGKey(0), jnp.zeros((1, 4)))["params"]
    for layer, fan_in in (("TorchDense_0", 4), ("TorchDense_1", 256), ("TorchDense_2", 256)):
        bound = 1 / math.sqrt(fan_in)
        w, b = np.asarray(params[layer]["kernel"]), np.asarray(params[layer]["bias"])
        assert np.abs(w).max() <= bound and np.abs(b).max() <= bound and np.all(b != 0)
        assert np.std(w) == pytest.approx(bound / math.sqrt(3), rel=0.1)


@pytest.mark.parametrize("hp,match", [
    ({"train_freq": (1, "episode")}, "not supported: qlearn trains every n vector steps, not every n episodes"),
    ({"normalize": True}, "normalize=True is not supported"),
    ({"frame_stack": 4}, "frame_stack=4 is not supported"),
    ({"optimize_memory_usage": True}, "optimize_memory_usage=True is not supported"),
    ({"learning_rate": "lin_x"}, "learning_rate must be a number or 'lin_<number>'"),
])
def test_zoo_values_qlearn_cannot_honour_are_one_sentence(hp, match):
    with pytest.raises(QLearnError, match=match):
        make_config("dqn", hp)


def test_zoo_spellings_are_understood():
    config = make_config("dqn", {"train_freq": [16, "step"], "learning_rate": "lin_1e-3", "n_steps": 3, "n_envs": 2,
                                 "verbose": 1, "device": "cpu", "policy": "MlpPolicy"})
    assert (config.train_freq, config.learning_rate, config.lr_linear_decay, config.n_step, config.num_envs) == (
        16, 1e-3, True, 3, 2)
    assert dataclasses.asdict(config)["train_freq"] == 16


def test_td3_takes_sb3s_gradient_steps_minus_one():
    from qlearn.agents.registry import get_algo

    cls = get_algo("td3").config_cls
    assert cls(gradient_steps=-1, train_freq=2, num_envs=3).gradient_steps == 6
    with pytest.raises(QLearnError, match="or -1 for as many"):
        cls(gradient_steps=-2)
