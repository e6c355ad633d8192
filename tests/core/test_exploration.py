"""Exploration rules: exact action distributions and sampling frequencies."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.core import exploration as ex

N = 200_000
# Frequencies of N samples: 5 standard errors of a proportion p is 5*sqrt(p(1-p)/N) <= 0.0056.
TOL = 5 * np.sqrt(0.25 / N)


def frequencies(probs, n=N, key=0):
    u = jax.random.uniform(jax.random.PRNGKey(key), (n,))
    a = jax.jit(jax.vmap(ex.sample_from_probs, in_axes=(None, 0)))(jnp.asarray(probs), u)
    return np.bincount(np.asarray(a), minlength=len(probs)) / n


def test_epsilon_greedy_probs_hand_computed_with_ties_and_mask():
    q = jnp.array([1.0, 3.0, 3.0, 5.0])
    mask = jnp.array([True, True, True, False])  # the 5.0 is not allowed
    p = np.asarray(ex.epsilon_greedy_probs(q, mask, 0.3))
    # ε/3 to each allowed action, (1-ε)/2 to each of the two tied maxima.
    np.testing.assert_allclose(p, [0.1, 0.1 + 0.35, 0.1 + 0.35, 0.0], atol=1e-7)


def test_epsilon_greedy_sampling_matches_distribution():
    p = ex.epsilon_greedy_probs(jnp.array([0.0, 2.0, 1.0, 2.0]), jnp.ones(4, bool), 0.2)
    np.testing.assert_allclose(frequencies(p), np.asarray(p), atol=TOL)


def test_greedy_ties_break_uniformly_not_toward_zero():
    p = ex.epsilon_greedy_probs(jnp.zeros(4), jnp.ones(4, bool), 0.0)
    np.testing.assert_allclose(frequencies(p), [0.25] * 4, atol=TOL)


def test_softmax_probs_and_sampling():
    q = jnp.array([1.0, 2.0, 0.0])
    tau = 0.5
    expected = np.exp(np.array([1.0, 2.0, 0.0]) / tau)
    expected /= expected.sum()
    p = ex.softmax_probs(q, jnp.ones(3, bool), tau)
    np.testing.assert_allclose(np.asarray(p), expected, rtol=1e-6)
    np.testing.assert_allclose(frequencies(p), expected, atol=TOL)


def test_softmax_large_values_are_stable_and_respect_mask():
    p = np.asarray(ex.softmax_probs(jnp.array([1000.0, 999.0, 5000.0]), jnp.array([True, True, False]), 1.0))
    np.testing.assert_allclose(p, [1 / (1 + np.exp(-1)), np.exp(-1) / (1 + np.exp(-1)), 0.0], rtol=1e-6)


def test_ucb_tries_untried_actions_first_then_uses_the_bonus():
    mask = jnp.ones(3, bool)
    p = np.asarray(ex.ucb_probs(jnp.array([5.0, 0.0, 0.0]), mask, jnp.array([3, 0, 0]), 1.0))
    np.testing.assert_allclose(p, [0.0, 0.5, 0.5])
    # N = 11: scores 1 + 2*sqrt(ln 12 / 10), 1.5 + 2*sqrt(ln 12 / 1)... action 1 wins.
    counts = jnp.array([10, 1, 0])
    p = np.asarray(ex.ucb_probs(jnp.array([1.0, 0.5, 9.0]), jnp.array([True, True, False]), counts, 2.0))
    s0 = 1.0 + 2.0 * np.sqrt(np.log(12) / 10)
    s1 = 0.5 + 2.0 * np.sqrt(np.log(12) / 1)
    assert s1 > s0
    np.testing.assert_allclose(p, [0.0, 1.0, 0.0])


def test_sample_never_picks_a_zero_probability_action():
    p = jnp.array([0.0, 0.5, 0.0, 0.5, 0.0])
    f = frequencies(p, n=50_000)
    assert f[0] == f[2] == f[4] == 0.0


def test_works_batched_over_leading_axes():
    q = jnp.array([[0.0, 1.0], [1.0, 0.0]])
    p = ex.epsilon_greedy_probs(q, jnp.ones((2, 2), bool), jnp.array([0.0, 1.0]))
    np.testing.assert_allclose(np.asarray(p), [[0.0, 1.0], [0.5, 0.5]])


def test_ucb_bonus_of_a_once_tried_action_and_masked_counts():
    """Close cases (each would flip under n ↦ max(n, 2) or masked actions counted in N(s)):
    q = (0.5, 0), n = (4, 1), c = 1: scores 0.5 + sqrt(ln 6 / 4) = 1.169 and sqrt(ln 6) = 1.339."""
    probs = ex.ucb_probs(jnp.array([0.5, 0.0]), jnp.ones(2, bool), jnp.array([4, 1]), 1.0)
    np.testing.assert_array_equal(np.asarray(probs), [0.0, 1.0])
    # action 2 is masked: N(s) = 1 + 4 = 5, scores sqrt(ln 6) = 1.339 and 0.683 + sqrt(ln 6 / 4) = 1.352
    probs = ex.ucb_probs(jnp.array([0.0, 0.683, 9.0]), jnp.array([True, True, False]), jnp.array([1, 4, 0]), 1.0)
    np.testing.assert_array_equal(np.asarray(probs), [0.0, 1.0, 0.0])
    probs = ex.ucb_probs(jnp.array([0.0, 0.66, 9.0]), jnp.array([True, True, False]), jnp.array([1, 4, 0]), 1.0)
    np.testing.assert_array_equal(np.asarray(probs), [1.0, 0.0, 0.0])


def test_rows_are_independent_when_batched():
    # per-row max, per-row softmax normalisation, per-row CDF
    greedy = ex.epsilon_greedy_probs(jnp.array([[0.0, 1.0], [2.0, 0.0]]), jnp.ones((2, 2), bool), 0.0)
    np.testing.assert_array_equal(np.asarray(greedy), [[0.0, 1.0], [1.0, 0.0]])
    soft = np.asarray(ex.softmax_probs(jnp.array([[0.0, 1.0, 2.0], [1000.0, 0.0, 0.0]]), jnp.ones((2, 3), bool), 1.0))
    e = np.exp([-2.0, -1.0, 0.0])
    np.testing.assert_allclose(soft[0], e / e.sum(), rtol=1e-6)
    np.testing.assert_allclose(soft[1], [1.0, 0.0, 0.0], atol=1e-6)
    picks = ex.sample_from_probs(jnp.array([[1.0, 0.0], [0.0, 1.0]]), jnp.array([0.5, 0.5]))
    np.testing.assert_array_equal(np.asarray(picks), [0, 1])
    # the last action can be drawn
    assert int(ex.sample_from_probs(jnp.array([0.0, 0.0, 1.0]), jnp.float32(0.99))) == 2


def test_td_targets_batched_take_each_rows_own_action():
    from qlearn.core.td import sarsa_target

    q_t = jnp.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    out = sarsa_target(jnp.array([0.0, 1.0]), jnp.array([1.0, 0.5]), q_t, jnp.array([2, 0]))
    np.testing.assert_allclose(np.asarray(out), [3.0, 1.0 + 0.5 * 4.0])
