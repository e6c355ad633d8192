"""The JAX bimatrix Nash solver against the NumPy support enumeration, and on degenerate games."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from qlearn.core.bimatrix import TOL, nash_jax
from qlearn.planning.equilibria import nash

# One game after another (lax.map), as the engine calls it per seed and step: a vmap over
# hundreds of games batches the LAPACK solves, and that batched call hung once on the 2-device
# CPU layout of the test session.
solve = jax.jit(lambda A, B: jax.lax.map(lambda ab: nash_jax(*ab), (A, B)))


def select(A, B):
    """The documented rule, from the NumPy solver's list: the largest sum of values, ties to the first."""
    eqs = nash(np.stack([A, B]))
    if not eqs:
        return None
    sums = np.array([e.values.sum() for e in eqs])
    scale = np.ptp(A) + np.ptp(B)
    return eqs[int(np.argmax(sums >= sums.max() - TOL * scale))]


@pytest.mark.heavy
@pytest.mark.parametrize("shape, games", [((2, 2), 1500), ((3, 3), 1000), ((2, 4), 500), ((4, 4), 150)])
def test_the_selected_equilibrium_is_the_numpy_solvers(shape, games):
    rng = np.random.default_rng(shape[0] * 10 + shape[1])
    A, B = rng.uniform(-1, 1, (2, games, *shape))
    x, y, v = map(np.asarray, solve(jnp.asarray(A, jnp.float32), jnp.asarray(B, jnp.float32)))
    for k in range(games):
        eqs = nash(np.stack([A[k], B[k]]))
        dist = [max(np.abs(e.row - x[k]).max(), np.abs(e.col - y[k]).max()) for e in eqs]
        assert min(dist) < 1e-5  # one of the NumPy solver's equilibria
        want = select(A[k], B[k])
        np.testing.assert_allclose(x[k], want.row, atol=1e-5)
        np.testing.assert_allclose(v[k], want.values, atol=1e-5)


@pytest.mark.heavy
def test_degenerate_games_stay_finite_and_ties_go_to_the_first_pure_profile():
    rng = np.random.default_rng(7)
    games = np.concatenate([
        np.zeros((1, 2, 4, 4)),                                   # every pure profile an equilibrium
        rng.integers(-1, 2, (300, 2, 4, 4)).astype(float),        # integer ties
        np.repeat(rng.uniform(-1, 1, (100, 2, 4, 1)), 4, -1),     # identical columns
        rng.uniform(-1, 1, (100, 1, 4, 4)).repeat(2, 1) * np.array([1, -1])[:, None, None],  # zero-sum
    ])
    x, y, v = map(np.asarray, solve(jnp.asarray(games[:, 0], jnp.float32), jnp.asarray(games[:, 1], jnp.float32)))
    assert np.isfinite(x).all() and np.isfinite(y).all() and np.isfinite(v).all()
    np.testing.assert_allclose(x.sum(-1), 1, atol=1e-5)
    np.testing.assert_array_equal(x[0], [1, 0, 0, 0])
    np.testing.assert_array_equal(y[0], [1, 0, 0, 0])
    # what is returned is an (approximate) equilibrium: neither player gains by deviating
    A, B = games[:, 0], games[:, 1]
    gain_row = (A @ y[..., None])[..., 0].max(-1) - v[:, 0]
    gain_col = (x[:, None, :] @ B)[:, 0].max(-1) - v[:, 1]
    found = np.array([bool(nash(g)) for g in games])
    assert max(gain_row[found].max(), gain_col[found].max()) < 1e-4
