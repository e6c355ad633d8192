"""``lqr``: the Riccati solution against value iteration on P, NAF's form of Q*, and a rollout of
u = −Kx in the JAX env (its dynamics and reward) against V*."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.jax_lqr import LQRJax
from qlearn.errors import QLearnError


@pytest.mark.parametrize("kwargs", [{}, dict(dims=2, dt=0.05, q_vel=0.5, r=0.3, gamma=0.95)])
def test_riccati_solution_is_the_fixed_point_of_value_iteration_on_P(kwargs):
    env = LQRJax(**kwargs)
    sol = ql.solve(ql.make("lqr", **kwargs))
    A, B, Q, R, g = env.A, env.B, env.Q, env.R, env.gamma
    P = np.zeros_like(Q)
    for _ in range(20_000):  # P <- min over u of the one-step cost plus γ × the cost-to-go
        H = R + g * B.T @ P @ B
        new = Q + g * A.T @ P @ A - g ** 2 * A.T @ P @ B @ np.linalg.solve(H, B.T @ P @ A)
        if np.max(np.abs(new - P)) < 1e-12:
            break
        P = new
    np.testing.assert_allclose(sol.P, P, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(sol.K, g * np.linalg.solve(R + g * B.T @ P @ B, B.T @ P @ A), rtol=1e-8)
    assert sol.value == pytest.approx(-np.trace(P[:env.dims, :env.dims]) / 3, rel=1e-8)  # positions U[-1, 1], at rest


def test_q_star_is_nafs_quadratic_with_its_peak_at_minus_k_x():
    sol = ql.solve("lqr")
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=(50, 2)), rng.normal(size=(50, 1))
    mu = sol.action(x)
    naf = sol.v(x) - 0.5 * np.einsum("ni,ij,nj->n", u - mu, sol.naf_p, u - mu)
    np.testing.assert_allclose(sol.q(x, u), naf, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(sol.q(x, mu), sol.v(x), rtol=1e-10, atol=1e-12)  # V*(x) = max_u Q*(x, u)


def test_the_jax_env_rolled_out_under_minus_k_x_returns_v_star():
    env = LQRJax(max_steps=3000)  # γ^3000 ≈ 1e-13: the rollout is the infinite-horizon return
    sol = env.exact_solution()
    K = jnp.asarray(sol.K, jnp.float32)
    obs, state = env.reset(jax.random.PRNGKey(3))

    def body(carry, key):
        obs, state, ret, disc = carry
        obs2, state2, r, *_ = env.step(key, state, -K @ obs)
        return (obs2, state2, ret + disc * r, disc * env.gamma), None

    (_, _, ret, _), _ = jax.lax.scan(body, (obs, state, 0.0, 1.0), jax.random.split(jax.random.PRNGKey(4), 3000))
    assert float(ret) == pytest.approx(float(sol.v(np.asarray(obs, np.float64))), rel=1e-4)


@pytest.mark.parametrize("kwargs, words", [
    (dict(dims=3), "dims"),
    (dict(r=0.0), "r"),
    (dict(q_pos=0.0), r"q_pos must be a number in \(0\.0"),
    (dict(dt=0.0), "dt"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        LQRJax(**kwargs)


def test_the_wall_stops_the_mass_and_lies_beyond_the_optimal_paths():
    env = LQRJax(wall=2.0)
    from qlearn.envs.jax_lqr import LQRState

    state = LQRState(jnp.asarray([1.95, 3.0], jnp.float32), jnp.zeros((), jnp.int32))
    obs, *_ = env.step(jax.random.PRNGKey(0), state, jnp.asarray([5.0]))
    np.testing.assert_allclose(np.asarray(obs), [2.0, 0.0])  # stopped at the wall
    sol, x, reached = LQRJax().exact_solution(), None, 0.0
    for p0 in np.linspace(-1, 1, 21):  # the optimal paths from the start region never leave [-1, 1]
        x = np.array([p0, 0.0])
        for _ in range(300):
            x = env.A @ x + env.B @ sol.action(x)
            reached = max(reached, abs(x[0]))
    assert reached <= 1.0
