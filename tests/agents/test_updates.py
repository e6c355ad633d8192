"""Hand-computed single updates for every tabular learner, jitted and not."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.agents.tabular import double_q, expected_sarsa, q_learning, sarsa, ucb_q
from qlearn.agents.tabular.base import Batch

Q = jnp.array([[1.0, 2.0], [3.0, 5.0]])
MASK = jnp.ones(2, bool)


def batch(**kw):
    base = dict(row=0, action=1, reward=1.0, discount=0.5, next_row=1, next_mask=MASK, next_probs=None,
                next_action=None, coin=None, active=1.0)
    base.update(kw)
    return Batch(**{k: (jnp.asarray(v) if v is not None else None) for k, v in base.items()})


@pytest.mark.parametrize("jit", [False, True])
def test_q_learning(jit):
    f = jax.jit(q_learning.update) if jit else q_learning.update
    out = f({"q": Q}, batch(), 0.1)["q"]
    # target = 1 + 0.5 * max(3, 5) = 3.5;  Q(0,1) = 2 + 0.1 * (3.5 - 2) = 2.15
    np.testing.assert_allclose(np.asarray(out), [[1.0, 2.15], [3.0, 5.0]], rtol=1e-6)


def test_q_learning_terminal_does_not_bootstrap_and_mask_is_respected():
    out = q_learning.update({"q": Q}, batch(discount=0.0), 0.5)["q"]
    np.testing.assert_allclose(float(out[0, 1]), 2 + 0.5 * (1 - 2))
    out = q_learning.update({"q": Q}, batch(next_mask=jnp.array([True, False])), 0.1)["q"]
    # max over allowed actions of s' is 3 -> target 2.5 -> 2.05
    np.testing.assert_allclose(float(out[0, 1]), 2.05, rtol=1e-6)


def test_inactive_seed_does_not_change():
    out = q_learning.update({"q": Q}, batch(active=0.0), 0.1)["q"]
    np.testing.assert_array_equal(np.asarray(out), np.asarray(Q))


def test_sarsa_uses_the_next_action_taken():
    out = sarsa.update({"q": Q}, batch(next_action=0), 0.1)["q"]
    # target = 1 + 0.5 * Q(1, 0) = 2.5 -> 2 + 0.1 * 0.5 = 2.05
    np.testing.assert_allclose(float(out[0, 1]), 2.05, rtol=1e-6)


def test_expected_sarsa_uses_policy_expectation():
    out = expected_sarsa.update({"q": Q}, batch(next_probs=jnp.array([0.25, 0.75])), 0.1)["q"]
    # E = 0.25*3 + 0.75*5 = 4.5; target = 1 + 2.25 = 3.25 -> 2 + 0.1*1.25 = 2.125
    np.testing.assert_allclose(float(out[0, 1]), 2.125, rtol=1e-6)


def test_double_q_updates_one_table_toward_the_other():
    q1 = jnp.array([[1.0, 2.0], [3.0, 5.0]])
    q2 = jnp.array([[0.0, 4.0], [7.0, 1.0]])
    # coin < 0.5: update Q1 with a* = argmax Q1(s') = 1, evaluated by Q2(s', 1) = 1
    out = double_q.update({"q": q1, "q2": q2}, batch(coin=0.0), 0.1, 0.2)
    np.testing.assert_allclose(float(out["q"][0, 1]), 2 + 0.1 * (1 + 0.5 * 1.0 - 2), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(out["q2"]), np.asarray(q2))
    # coin >= 0.5: update Q2 with a* = argmax Q2(s') = 0, evaluated by Q1(s', 0) = 3, step 0.2
    out = double_q.update({"q": q1, "q2": q2}, batch(coin=1.0), 0.1, 0.2)
    np.testing.assert_allclose(float(out["q2"][0, 1]), 4 + 0.2 * (1 + 0.5 * 3.0 - 4), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(out["q"]), np.asarray(q1))
    np.testing.assert_allclose(np.asarray(double_q.acting_values({"q": q1, "q2": q2}, 1)), [10.0, 6.0])


def test_ucb_q_hoeffding_update():
    H, c, iota = 3, 0.5, np.log(10.0)
    q = jnp.full((2 * H, 2), 3.0).at[1 * 2 + 1].set(jnp.array([2.0, 4.0]))  # row h*S + s with S=2
    n = jnp.zeros((2 * H, 2), jnp.int32).at[0, 1].set(2)  # t = 2 visits (this one included)
    out = ucb_q.update({"q": q, "n": n}, batch(row=0, action=1, reward=0.5, discount=1.0, next_row=3),
                       horizon=H, c=c, iota=iota, gamma=1.0, value_bound=3.0, next_is_last=False)["q"]
    alpha = (H + 1) / (H + 2)
    bonus = c * np.sqrt(H**3 * iota / 2)
    v_next = min(3.0, 4.0)
    expected = (1 - alpha) * 3.0 + alpha * (0.5 + v_next + bonus)
    np.testing.assert_allclose(float(out[0, 1]), expected, rtol=1e-6)
    # at the last step V_{H} = 0
    out = ucb_q.update({"q": q, "n": n}, batch(row=0, action=1, reward=0.5, discount=1.0, next_row=3),
                       horizon=H, c=c, iota=iota, gamma=1.0, value_bound=3.0, next_is_last=True)["q"]
    np.testing.assert_allclose(float(out[0, 1]), (1 - alpha) * 3.0 + alpha * (0.5 + bonus), rtol=1e-6)


def test_double_q_target_breaks_ties_at_random():
    from qlearn.core.td import double_q_target

    q_select = jnp.array([1.0, 1.0, 0.0])
    q_eval = jnp.array([10.0, 20.0, 30.0])
    mask = jnp.ones(3, bool)
    low = double_q_target(0.0, 1.0, q_select, q_eval, mask, jnp.float32(0.2))
    high = double_q_target(0.0, 1.0, q_select, q_eval, mask, jnp.float32(0.7))
    assert (float(low), float(high)) == (10.0, 20.0)
    assert float(double_q_target(0.0, 1.0, q_select, q_eval, mask)) == 10.0
