"""The env spec (qlearn.envs.spec): built from gymnax and Gymnasium envs, JSON round trips, the
agents' one-sentence refusal of action spaces they cannot act in, and the layering rule that envs
import nothing from agents or train."""

from __future__ import annotations

import ast
import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import qlearn
from qlearn.envs.jax_envs import make_jax_env
from qlearn.envs.spec import Box, Discrete, EnvSpec, MultiDiscrete
from qlearn.errors import QLearnError


def test_from_gymnax_cartpole_and_chain():
    env, params = make_jax_env("CartPole-v1")
    spec = EnvSpec.from_gymnax(env, params, "CartPole-v1")
    assert spec == EnvSpec((4,), "float32", Discrete(2))
    assert spec.action_space.dtype == "int32" and spec.action_shape == () and spec.name == "CartPole-v1"
    env, params = make_jax_env("chain-jax", n_states=7)
    spec = EnvSpec.from_gymnax(env, params)
    assert spec.obs_shape == (7,) and spec.action_space == Discrete(2)
    assert np.asarray(spec.example_obs()).shape == (7,) and np.asarray(spec.example_obs()).dtype == np.float32


def test_from_gymnax_minatar_keeps_the_frame_shape():
    env, params = make_jax_env("Breakout-MinAtar")
    spec = EnvSpec.from_gymnax(env, params)
    assert spec.obs_shape == (10, 10, 4) and spec.action_space == Discrete(3)


class _Spaces(gym.Env):
    observation_space = gym.spaces.Box(-1.0, 1.0, (2, 3), np.float64)

    def __init__(self, action_space):
        self.action_space = action_space


def test_from_gymnasium_discrete_box_multidiscrete():
    spec = EnvSpec.from_gymnasium(gym.make("CartPole-v1"), "gymnasium:CartPole-v1")
    assert spec == EnvSpec((4,), "float32", Discrete(2, "int64"))
    spec = EnvSpec.from_gymnasium(gym.make("Pendulum-v1"))
    assert spec.action_space == Box(-2.0, 2.0, (1,)) and str(spec.action_space) == "Box(low=-2.0, high=2.0, shape=(1,))"
    box = gym.spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, np.inf], np.float32))
    spec = EnvSpec.from_gymnasium(_Spaces(box))
    assert spec.obs_shape == (2, 3) and spec.obs_dtype == "float32"  # float observations are float32
    assert spec.action_space.low == (-1.0, 0.0) and spec.action_space.high == (1.0, math.inf)
    low, high = spec.action_space.bounds()
    np.testing.assert_array_equal(high, [1.0, np.inf])
    assert str(spec.action_space) == "Box(low=[-1.0, 0.0], high=[1.0, inf], shape=(2,))"
    spec = EnvSpec.from_gymnasium(_Spaces(gym.spaces.MultiDiscrete([3, 4])))
    assert spec.action_space == MultiDiscrete((3, 4), "int64") and spec.action_shape == (2,)


def test_from_gymnasium_refuses_what_it_cannot_describe():
    with pytest.raises(QLearnError, match=r"deep agents need a Box observation space .*env FrozenLake has Discrete\(16\)"):
        EnvSpec.from_gymnasium(gym.make("FrozenLake-v1"), "FrozenLake")
    with pytest.raises(QLearnError, match="starting at 1"):
        EnvSpec.from_gymnasium(_Spaces(gym.spaces.Discrete(3, start=1)))
    with pytest.raises(QLearnError, match="Discrete, Box or MultiDiscrete"):
        EnvSpec.from_gymnasium(_Spaces(gym.spaces.Tuple([gym.spaces.Discrete(2)] * 2)))


@pytest.mark.parametrize("space", [
    Discrete(5), Discrete(3, "int64"), Box(-1.0, 1.0, (2, 2)),
    Box([-np.inf, 0.0], [np.inf, 2.5], (2,), "float64"), MultiDiscrete((2, 3, 4)),
])
def test_json_round_trip(space):
    spec = EnvSpec((3, 2), "uint8", space, name="x")
    text = json.dumps(spec.to_json(), allow_nan=False)  # strict JSON: infinite bounds as strings
    back = EnvSpec.from_json(json.loads(text))
    assert back == spec and back.name == "x" and back.action_space.dtype == space.dtype
    assert hash(back) == hash(spec)
    assert EnvSpec((3, 2), "uint8", space, name="other") == spec  # the name is for messages only


def test_bad_specs_are_one_sentence():
    with pytest.raises(QLearnError, match="at least one action"):
        Discrete(0)
    with pytest.raises(QLearnError, match="Box low must be a number or have 4 values, got 3"):
        Box([0.0, 0.0, 0.0], 1.0, (2, 2))
    with pytest.raises(QLearnError, match="not a single-agent env spec"):
        EnvSpec.from_json({"type": "game"})


@pytest.mark.parametrize("env,space", [
    ("gymnasium:Pendulum-v1", "Box(low=-2.0, high=2.0, shape=(1,))"),
    ("gymnasium:MountainCarContinuous-v0", "Box(low=-1.0, high=1.0, shape=(1,))"),
])
def test_dqn_on_a_box_action_env_is_one_sentence(env, space):
    expected = f"dqn needs a Discrete action space; env {env} has {space}: use a continuous-action algorithm."
    with pytest.raises(QLearnError) as err:
        qlearn.train(env, algo="dqn", steps=10)
    assert str(err.value) == expected


def test_pqn_on_a_multidiscrete_env_is_one_sentence():
    with pytest.raises(QLearnError) as err:
        qlearn.train(_Spaces(gym.spaces.MultiDiscrete([3, 3])), algo="pqn", steps=10)
    assert str(err.value) == (
        "pqn needs a Discrete action space; env _Spaces has MultiDiscrete([3, 3]): "
        "flatten it into one Discrete(9) space first."
    )


def test_envs_import_nothing_from_agents_or_train():
    root = Path(qlearn.__file__).parent / "envs"
    for path in root.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = [node.module or ""] if isinstance(node, ast.ImportFrom) else (
                [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            for name in names:
                assert not name.startswith(("qlearn.agents", "qlearn.train")), (path.name, name)

