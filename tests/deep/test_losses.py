"""Hand-computed checks of every formula in qlearn.core.losses, jitted and through vmap."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.core import losses


def test_huber_and_squared():
    x = jnp.array([0.5, -3.0])
    np.testing.assert_allclose(losses.huber_loss(x), [0.125, 2.5])
    np.testing.assert_allclose(losses.squared_loss(x), [0.125, 4.5])


def test_q_learning_and_double_q_targets():
    r = jnp.array([1.0, 0.0])
    disc = jnp.array([0.9, 0.0])  # the second transition is terminal
    q_target = jnp.array([[1.0, 5.0, 3.0], [7.0, 8.0, 9.0]])
    q_online = jnp.array([[2.0, 1.0, 4.0], [0.0, 0.0, 1.0]])
    # Q-learning: max of the target net: 1 + 0.9 * 5
    np.testing.assert_allclose(jax.jit(jax.vmap(losses.q_learning_target))(r, disc, q_target), [5.5, 0.0])
    # Double: the online net picks action 2, the target net values it at 3: 1 + 0.9 * 3
    out = jax.jit(jax.vmap(losses.double_q_target))(r, disc, q_target, q_online)
    np.testing.assert_allclose(out, [3.7, 0.0], rtol=1e-6)


def test_dueling_aggregation():
    q = losses.dueling_aggregate(jnp.array([2.0]), jnp.array([1.0, 2.0, 6.0]))
    np.testing.assert_allclose(q, [0.0, 1.0, 5.0])  # V + A - mean(A) = 2 + A - 3
    # identifiability: adding a constant to A changes nothing
    q2 = losses.dueling_aggregate(jnp.array([2.0]), jnp.array([11.0, 12.0, 16.0]))
    np.testing.assert_allclose(q, q2)


OBS = jnp.arange(3.0)[:, None] * 10.0 + 10.0  # next_obs[k] = [10], [20], [30]


@pytest.mark.parametrize(
    "terminated,truncated,expected",
    [
        ([0, 0, 0], [0, 0, 0], (1 + 0.5 * 2 + 0.25 * 3, 0.125, 30.0)),  # full window
        ([0, 1, 0], [0, 0, 0], (1 + 0.5 * 2, 0.0, 20.0)),  # termination inside: no bootstrap
        ([0, 0, 0], [0, 1, 0], (1 + 0.5 * 2, 0.25, 20.0)),  # truncation inside: bootstrap γ²
        ([1, 0, 0], [0, 0, 0], (1.0, 0.0, 10.0)),  # terminal first step
        ([0, 0, 1], [0, 0, 0], (2.75, 0.0, 30.0)),  # termination at the last step
    ],
)
def test_n_step_transition(terminated, truncated, expected):
    fn = jax.jit(losses.n_step_transition, static_argnums=4)
    g, disc, boot = fn(
        jnp.array([1.0, 2.0, 3.0]), jnp.array(terminated, bool), jnp.array(truncated, bool), OBS, 0.5
    )
    np.testing.assert_allclose([float(g), float(disc), float(boot[0])], expected, rtol=1e-6)


def test_n_step_through_vmap_over_envs():
    rewards = jnp.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0]])  # (n, envs)
    term = jnp.array([[0, 0], [1, 0], [0, 0]], bool)
    trunc = jnp.zeros((3, 2), bool)
    obs = jnp.stack([OBS, OBS], axis=1)
    g, disc, _ = jax.vmap(losses.n_step_transition, (1, 1, 1, 1, None))(rewards, term, trunc, obs, 0.5)
    np.testing.assert_allclose(g, [2.0, 2.75])
    np.testing.assert_allclose(disc, [0.0, 0.125])


def test_categorical_projection_by_hand():
    support = jnp.array([-1.0, 0.0, 1.0])
    probs = jnp.array([0.2, 0.3, 0.5])
    proj = jax.jit(losses.categorical_projection)
    # r + γz = [0, 0.5, 1]: atom 0 lands exactly on grid point 0, atom 1 splits half/half
    np.testing.assert_allclose(proj(support, 0.5, 0.5, probs), [0.0, 0.35, 0.65], atol=1e-6)
    # terminal (discount 0), r = -0.25: all mass at -0.25 -> 0.25 to -1, 0.75 to 0
    np.testing.assert_allclose(proj(support, -0.25, 0.0, probs), [0.25, 0.75, 0.0], atol=1e-6)
    # beyond v_max: clipped onto the last atom
    np.testing.assert_allclose(proj(support, 5.0, 0.9, probs), [0.0, 0.0, 1.0], atol=1e-6)
    # identity: r = 0, γ = 1 maps every atom onto itself
    np.testing.assert_allclose(proj(support, 0.0, 1.0, probs), probs, atol=1e-6)


def test_categorical_projection_two_atoms_by_hand():
    support = jnp.array([0.0, 1.0])
    # r + γz = [0.3, 0.8]: 0.3 gives 0.7 to atom 0 and 0.3 to atom 1, 0.8 gives 0.2 and 0.8
    out = losses.categorical_projection(support, 0.3, 0.5, jnp.array([0.25, 0.75]))
    np.testing.assert_allclose(out, [0.25 * 0.7 + 0.75 * 0.2, 0.25 * 0.3 + 0.75 * 0.8], rtol=1e-6)
    # a shifted atom below v_min is clipped onto it: r + γz = [-0.4, 0.1]
    out = losses.categorical_projection(support, -0.4, 0.5, jnp.array([0.5, 0.5]))
    np.testing.assert_allclose(out, [0.5 + 0.5 * 0.9, 0.5 * 0.1], rtol=1e-6)


def test_categorical_projection_conserves_mass_and_mean_batched():
    """Inside [v_min, v_max] the projection keeps the total mass and the mean: E = r + γ·E[Z]
    (the two neighbours share an atom's mass in proportion to closeness)."""
    support = jnp.linspace(-10, 10, 51)
    key = jax.random.PRNGKey(0)
    probs = jax.nn.softmax(jax.random.normal(key, (8, 51)))
    r = jax.random.uniform(key, (8,), minval=-0.05, maxval=0.05)  # r + 0.99·z stays inside [-10, 10]
    out = jax.vmap(losses.categorical_projection, (None, 0, None, 0))(support, r, 0.99, probs)
    np.testing.assert_allclose(out.sum(-1), 1.0, rtol=1e-5)
    np.testing.assert_allclose(out @ support, r + 0.99 * (probs @ support), atol=1e-4)


def test_importance_weights_by_hand():
    w = losses.importance_weights(jnp.array([0.1, 0.2, 0.7]), 10.0, 0.5)
    # (N P)^-β = [1, 2^-0.5, 7^-0.5], normalised by the max (1)
    np.testing.assert_allclose(w, [1.0, 2**-0.5, 7**-0.5], rtol=1e-6)


def test_q_lambda_returns_by_hand():
    r = jnp.array([1.0, 1.0, 1.0])
    disc = jnp.array([0.9, 0.9, 0.9])
    q_next = jnp.array([10.0, 20.0, 30.0])
    cont = jnp.array([1.0, 0.0, 1.0])  # the episode ends after step 1
    out = jax.jit(losses.q_lambda_returns, static_argnums=4)(r, disc, q_next, cont, 0.5)
    # G2 = 1 + .9*30 = 28; G1 = 1 + .9*20 = 19 (episode end: full bootstrap);
    # G0 = 1 + .9*(.5*10 + .5*19) = 14.05
    np.testing.assert_allclose(out, [14.05, 19.0, 28.0], rtol=1e-6)
    # λ = 0.8 (λ = 0.5 cannot tell λ from 1 - λ): G0 = 1 + .9*(.2*10 + .8*19) = 16.48
    out = losses.q_lambda_returns(r, disc, q_next, cont, 0.8)
    np.testing.assert_allclose(out, [16.48, 19.0, 28.0], rtol=1e-6)
    # λ = 0 is one-step Q-learning
    np.testing.assert_allclose(losses.q_lambda_returns(r, disc, q_next, cont, 0.0), 1 + 0.9 * q_next, rtol=1e-6)
