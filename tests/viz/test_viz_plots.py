"""Plots: the smoothing is right and the PNGs are written (and look right: see docs/img)."""

import numpy as np
import pytest

from qlearn.envs.protocol import GridLayout
from qlearn.viz.plots import _learns_early, moving_average, plot_learning_curve, plot_q_values

PNG = b"\x89PNG\r\n\x1a\n"


def test_moving_average_grows_its_window_and_skips_nan():
    x = np.arange(12.0)
    # window at episode i (1-based) is min(3, ceil(i / 5)): 1 for i <= 5, 2 for 6..10, 3 after
    expected = [0, 1, 2, 3, 4, 4.5, 5.5, 6.5, 7.5, 8.5, 9, 10]
    np.testing.assert_allclose(moving_average(x, 3), expected)
    y = np.array([[1.0, np.nan, 3, 4, 5, 6, 7]])
    np.testing.assert_allclose(moving_average(y, 2), [[1, np.nan, 3, 4, 5, 5.5, 6.5]])
    np.testing.assert_array_equal(moving_average(x, 1), x)


def test_log_axis_only_when_learning_is_early():
    early = np.concatenate([np.linspace(-3, 1, 20), np.ones(980)])[None].repeat(4, 0)
    late = np.linspace(-3, 1, 1000)[None].repeat(4, 0)
    assert _learns_early(early, 25)
    assert not _learns_early(late, 25)
    assert not _learns_early(early[:, :100], 2)  # short runs keep a linear axis


def test_learning_curve_png(tmp_path):
    rng = np.random.default_rng(0)
    returns = rng.normal(size=(5, 300))
    returns[2, 250:] = np.nan  # a seed that finished fewer episodes
    lengths = rng.integers(1, 50, size=(5, 300))
    lengths[2, 250:] = -1
    path = plot_learning_curve(returns, tmp_path / "lc.png", episode_lengths=lengths, title="t",
                               reference_return=1.0, reference_length=3.0)
    assert path.read_bytes()[:8] == PNG
    single = plot_learning_curve(returns[:1], tmp_path / "one.png")
    assert single.stat().st_size > 5000


def test_q_values_png_with_reference(tmp_path):
    kind = np.array([list("S.#G"), list(".-.H"), list("CCC.")])
    soc = np.arange(12).reshape(3, 4)
    soc[0, 2] = -1
    layout = GridLayout(soc, kind, np.array([[0, 0, 0, 1], [0, -1, 0, -1], [-100, -100, -100, 0]], float))
    q = np.random.default_rng(1).normal(size=(12, 4))
    q_star = q.copy()
    q_star[5, 1] = -np.inf  # a masked action in Q*
    path = plot_q_values(layout, q, tmp_path / "q.png", reference_q=q_star, reference_policy=np.zeros(12, int))
    assert path.read_bytes()[:8] == PNG
    assert not list(tmp_path.glob(".*.tmp"))  # written through a temp file, then renamed


def test_plot_into_missing_directory_is_an_oserror(tmp_path):
    with pytest.raises(OSError):
        plot_learning_curve(np.zeros((1, 3)), tmp_path / "missing" / "lc.png")
