"""MinAtar (Young & Tian 2019) through gymnax: the conv torso on each game's frames, its size by
hand, and a short PQN run that is the same for the same seed and differs across seeds.
The learning curves and the published figures are in ``benchmarks/minatar.py`` and
``benchmarks/RESULTS_dqn.md`` (MinAtar)."""

import jax
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.deep.pqn import PQNConfig, make_network
from qlearn.train.deep.setup import resolve_env

import benchmark_scripts

# (channels, actions) of gymnax's MinAtar games (its minimal action sets)
GAMES = {"Breakout-MinAtar": (4, 3), "Asterix-MinAtar": (4, 5), "Freeway-MinAtar": (7, 3),
         "SpaceInvaders-MinAtar": (6, 4)}


@pytest.mark.parametrize("game", sorted(GAMES))
def test_conv_torso_shapes_on_each_game(game):
    spec = resolve_env(game).spec
    channels, actions = GAMES[game]
    assert spec.obs_shape == (10, 10, channels)
    net = make_network(PQNConfig(net_arch=(128,)), spec)
    assert net.conv  # torso="auto" picks the conv for (H, W, C) frames
    obs = np.zeros((7, 10, 10, channels), np.float32)
    params = jax.eval_shape(net.init, jax.random.PRNGKey(0), obs[0])
    q = jax.eval_shape(net.apply, params, obs)
    assert q.shape == (7, actions)
    conv = params["params"]["Conv_0"]
    assert conv["kernel"].shape == (3, 3, channels, 16)  # 3x3, VALID: 10x10 -> 8x8x16
    assert params["params"]["Dense_0"]["kernel"].shape == (8 * 8 * 16, 128)


def test_breakout_parameter_count_by_hand():
    """Conv 3·3·4·16 + 16 = 592; Dense 1024·128 + 128 = 131 200; LayerNorm 2·128 = 256;
    head 128·3 + 3 = 387: 132 435 (the MinAtar paper's network has no LayerNorm: 132 179)."""
    spec = resolve_env("Breakout-MinAtar").spec
    for layer_norm, expected in ((True, 132_435), (False, 132_179)):
        net = make_network(PQNConfig(net_arch=(128,), layer_norm=layer_norm), spec)
        params = jax.eval_shape(net.init, jax.random.PRNGKey(0), np.zeros((10, 10, 4), np.float32))
        assert sum(int(np.prod(x.shape)) for x in jax.tree_util.tree_leaves(params)) == expected


@pytest.mark.heavy
def test_short_pqn_breakout_run_is_deterministic_and_seeds_differ():
    kw = dict(algo="pqn", steps=512, seeds=2, seed=3, num_envs=8, num_steps=16, num_epochs=1, num_minibatches=4,
              net_arch=(32,))
    a = ql.train("Breakout-MinAtar", **kw)
    b = ql.train("Breakout-MinAtar", **kw)
    ka, kb = (np.asarray(r.params["params"]["Conv_0"]["kernel"]) for r in (a, b))
    assert ka.shape == (2, 3, 3, 4, 16)  # (seeds, ...)
    np.testing.assert_array_equal(ka, kb)
    assert not np.allclose(ka[0], ka[1])
    np.testing.assert_array_equal(a.episode_returns, b.episode_returns)


@pytest.mark.slow
def test_pqn_learns_breakout_at_one_million_steps():
    """The Breakout PQN run of ``benchmarks/minatar.py`` (PureJaxQL's MinAtar hyperparameters,
    seed 0, 4 seeds, 2^20 steps, evaluated every 65 536): its final greedy means (32 episodes) were
    31.5 / 23.4 / 23.0 / 24.0 (every seed ≥ 18 from 720k steps on), against ≈ 9–10 for the MinAtar
    paper's DQN (training episodes) at 1M–5M frames. ≈ 22 min on the shared 2-core machine."""
    from qlearn.train.deep.trainer import DeepTrainer, evaluate_deep

    pqn_minatar = dict(num_envs=128, num_steps=32, num_epochs=2, num_minibatches=32, learning_rate=5e-4,
                       exploration_final_eps=0.05, exploration_fraction=0.1, q_lambda=0.65, net_arch=(128,))
    trainer = DeepTrainer("Breakout-MinAtar", "pqn", steps=2**20, seeds=4, seed=0, chunk_steps=65_536, **pqn_minatar)
    trainer.train()
    greedy = evaluate_deep(trainer.result(), 32).mean(axis=1)
    assert (greedy >= 15).sum() >= 3, greedy
    assert greedy.mean() >= 15, greedy


def test_benchmark_merges_runs_that_differ_only_in_seed():
    """``minatar.py --plot`` joins a ``--seed 1`` run to the saved ``--seed 0`` one of the same
    game, algo and settings (per-seed lists in order), and keeps apart what differs."""
    merge = benchmark_scripts.load("minatar").merge_runs

    def run(seed, greedy, steps=100, lr=1e-3):
        return {"game": "Breakout", "algo": "dqn", "steps": steps, "seeds": len(greedy), "seed": seed,
                "hyperparameters": {"learning_rate": lr},
                "evals": [{"step": 50, "greedy_per_seed": [g - 1 for g in greedy],
                           "training_return_per_seed": [0.5] * len(greedy)},
                          {"step": 100, "greedy_per_seed": list(greedy),
                           "training_return_per_seed": [1.0] * len(greedy)}]}

    first, second = run(0, [3.0, 4.0]), run(1, [5.0])
    merged = merge([first, second])
    assert len(merged) == 1
    m = merged[0]
    assert m["seeds"] == 3 and m["seed_list"] == [0, 1]
    assert m["evals"][1]["greedy_per_seed"] == [3.0, 4.0, 5.0]
    assert m["evals"][0]["greedy_per_seed"] == [2.0, 3.0, 4.0]
    assert m["evals"][1]["training_return_per_seed"] == [1.0, 1.0, 1.0]
    assert first["evals"][1]["greedy_per_seed"] == [3.0, 4.0]  # the inputs are not changed
    assert len(merge([first, run(0, [9.0])])) == 2  # the same seed twice is not more seeds
    assert len(merge([first, run(1, [5.0], lr=2e-3)])) == 2
    assert len(merge([first, run(1, [5.0], steps=200)])) == 2
