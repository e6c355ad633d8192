"""``american-put-jax`` and its reference price: Longstaff & Schwartz's least-squares Monte Carlo
against their Table 1 and the CRR tree, and the JAX env's hold-to-maturity price against
Black–Scholes."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.stats import norm

import qlearn as ql
from qlearn.envs.jax_put import EXERCISE, HOLD, AmericanPutJax
from qlearn.errors import QLearnError
from qlearn.planning.stopping import longstaff_schwartz_put


@pytest.mark.parametrize("kwargs, table_1", [({}, 4.472), (dict(s0=44.0, vol=0.4, maturity=2.0, steps=100), 5.622)])
def test_least_squares_monte_carlo_reproduces_longstaff_schwartz_table_1(kwargs, table_1):
    price, se = longstaff_schwartz_put(**kwargs)
    assert abs(price - table_1) < 3 * max(se, 0.01)  # their own standard errors are 0.010 and 0.021
    if not kwargs:  # a lower-biased estimate of the price the tree computes exactly
        assert price < ql.solve("american-put").value + 3 * se


def test_the_jax_env_holding_to_maturity_is_the_european_put():
    env = AmericanPutJax()
    n = 20_000

    def episode(key):
        obs, state = env.reset(key)

        def body(carry, k):
            state, total, done = carry
            action = jnp.where(state.t >= env.steps, EXERCISE, HOLD)
            _, nxt, r, term, *_ = env.step(k, state, action)
            return (nxt, total + jnp.where(done, 0.0, r), done | term), None

        (_, total, _), _ = jax.lax.scan(body, (state, 0.0, False), jax.random.split(key, env.steps + 1))
        return total

    returns = np.asarray(jax.jit(jax.vmap(episode))(jax.random.split(jax.random.PRNGKey(0), n)))
    d1 = (np.log(36 / 40) + (0.06 + 0.02) * 1.0) / 0.2
    european = 40 * np.exp(-0.06) * norm.cdf(-(d1 - 0.2)) - 36 * norm.cdf(-d1)  # 3.844
    assert returns.mean() == pytest.approx(european, abs=4 * returns.std() / np.sqrt(n))


def test_exercising_at_once_pays_the_payoff_and_ends():
    env = AmericanPutJax()
    obs, state = env.reset(jax.random.PRNGKey(1))
    np.testing.assert_allclose(np.asarray(obs), [0.0, 0.9])
    _, _, r, term, *_ = env.step(jax.random.PRNGKey(2), state, EXERCISE)
    assert float(r) == pytest.approx(4.0) and bool(term)
    assert AmericanPutJax.gamma == 1.0  # rewards are discounted to time 0


def test_bad_parameters_get_one_sentence():
    with pytest.raises(QLearnError, match=r"strike must be a number in \(0\.0"):
        AmericanPutJax(strike=0.0)
