"""Statistics of episode returns: per-episode aggregates over seeds, percentiles, final returns."""

import numpy as np
import pytest

from qlearn.train.stats import _nan_percentiles, episode_records, final_returns


def test_episode_records_aggregate_over_seeds():
    returns = np.array([[1.0, 2.0, 3.0], [3.0, 4.0, np.nan]])
    lengths = np.array([[5, 6, 7], [1, 2, -1]])
    recs = episode_records(returns, lengths)
    assert [r["episode"] for r in recs] == [1, 2, 3]
    assert recs[0]["return_mean"] == 2.0 and recs[0]["return_std"] == 1.0 and recs[0]["length_mean"] == 3.0
    assert recs[2]["seeds"] == 1 and recs[2]["return_mean"] == 3.0 and recs[2]["length_mean"] == 7.0
    binned = episode_records(np.arange(10.0)[None], None, max_records=5)
    assert [r["episode"] for r in binned] == [[1, 2], [3, 4], [5, 6], [7, 8], [9, 10]]
    assert binned[0]["return_mean"] == 0.5


def test_percentiles_match_numpy():
    x = np.random.default_rng(0).normal(size=(7, 50))
    x[np.random.default_rng(1).random((7, 50)) < 0.3] = np.nan
    x[:, 3] = np.nan
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        expected = np.nanpercentile(x, [10, 90], axis=0)
    np.testing.assert_allclose(np.array(_nan_percentiles(x, (10, 90))), expected)


def test_final_returns_use_the_last_tenth():
    returns = np.concatenate([np.zeros((1, 90)), np.ones((1, 10))], axis=1)
    assert final_returns(returns) == [1.0]
    assert final_returns(np.array([[np.nan, np.nan]])) == [None]
    assert final_returns(np.array([[2.0, 4.0]])) == [4.0]  # at least one episode
