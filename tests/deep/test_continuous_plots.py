"""The continuous-action plots (``qlearn.viz.continuous``): the state map's numbers, the named
envs' state planes, the files ``qlearn train`` / ``qlearn plot`` write, and the sentences for
runs they cannot draw."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from qlearn.errors import QLearnError
from qlearn.train.deep.trainer import train_deep
from qlearn.viz.continuous import STATE_PLANES, StatePlane, continuous_plots, plot_state_map, state_map, state_plane

TINY = dict(net_arch=(16,), batch_size=16, buffer_size=1000, learning_starts=50, steps=300, seeds=2, chunk_steps=150)
# target-jax's observation is the target x alone: a "plane" whose second coordinate is ignored
LINE = StatePlane(("x", "unused"), (-1.0, 1.0), (0.0, 1.0), lambda x, y: x[:, None].astype(np.float32),
                  ((0.0, 0.0, "x = 0"),))


def test_naf_state_map_argmax_is_the_grid_point_next_to_mu_and_the_max_is_v():
    run = train_deep("target-jax", "naf", seed=3, **TINY)
    xs, ys, mu, q_max, u_best = state_map(run, LINE, points=9, actions=81, seed_index=1)
    assert mu.shape == q_max.shape == u_best.shape == (9, 9)
    np.testing.assert_allclose(mu, np.asarray(run.predict(xs[:, None].astype(np.float32), seed_index=1))[None, :, 0]
                               .repeat(9, 0), rtol=1e-6)
    step = 4.0 / 80  # the action grid's spacing on [-2, 2]
    assert np.all(np.abs(u_best - mu) <= step / 2 + 1e-5)
    v = run.action_values(xs[:, None].astype(np.float32), mu[0][:, None, None], seed_index=1)[:, 0]  # Q(s, μ(s)) = V(s)
    assert np.all(q_max <= v[None, :] + 1e-5) and np.all(q_max >= v[None, :] - 0.1)


def test_named_planes_make_the_envs_observations():
    obs = STATE_PLANES["Pendulum-v1"].to_obs(np.array([0.0, math.pi / 2]), np.array([1.0, -3.0]))
    np.testing.assert_allclose(obs, [[1.0, 0.0, 1.0], [0.0, 1.0, -3.0]], atol=1e-7)  # (cos θ, sin θ, θ̇)
    mc = STATE_PLANES["MountainCarContinuous-v0"].to_obs(np.array([-0.5]), np.array([0.01]))
    np.testing.assert_allclose(mc, [[-0.5, 0.01]], rtol=1e-6)


@pytest.mark.heavy
def test_pendulum_plots_are_written_and_unknown_envs_get_a_sentence(tmp_path):
    run = train_deep("Pendulum-v1", "td3", seed=0, **dict(TINY, seeds=1))
    paths = continuous_plots(tmp_path, run)
    assert set(paths) == {"q_actions", "state_map"}
    assert all(Path(p).stat().st_size > 20_000 for p in paths.values())
    other = train_deep("target-jax", "naf", seed=3, **TINY)  # the compiled programs of the first test
    assert continuous_plots(tmp_path / "none", other) == {}  # no named plane: nothing drawn
    with pytest.raises(QLearnError, match=r"^the state-plane plot knows the envs Pendulum-v1, MountainCarContinuous-v0; "
                                          r"for env 'target-jax' pass plane=StatePlane"):
        state_plane(other)
    assert plot_state_map(other, tmp_path / "line.png", plane=LINE, points=5, actions=5).stat().st_size > 5_000


@pytest.mark.heavy
def test_cli_train_and_plot_draw_the_continuous_plots(tmp_path, monkeypatch, capsys):
    from qlearn.cli import main

    monkeypatch.chdir(tmp_path)
    args = ["train", "Pendulum-v1", "--algo", "ddpg", "--steps", "120", "--learning-starts", "60", "--batch-size", "8",
            "--net-arch", "8", "--n-step", "2", "--quiet", "--out", "run"]
    assert main(args) == 0
    for name in ("q_actions.png", "state_map.png"):
        (tmp_path / "run" / name).unlink()
    assert main(["plot", "run"]) == 0
    assert (tmp_path / "run" / "q_actions.png").is_file() and (tmp_path / "run" / "state_map.png").is_file()
    capsys.readouterr()
    assert main(["train", "--algo", "td3", "--n-step", "0", "--steps", "10", "--out", "bad"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.endswith("n_step must be an integer in [1, inf], got 0.") and "Traceback" not in err
    assert not (tmp_path / "bad").exists()
