"""Q-network shapes for every head and torso, and a MinAtar (conv torso) run by name."""

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.core.networks import QNetwork
from qlearn.train.deep.trainer import train_deep


def _apply(net, obs):
    params = net.init(jax.random.PRNGKey(0), obs)
    return net.apply(params, obs)


def test_heads_and_torsos_shapes():
    obs = jnp.ones((5, 4))
    shapes = jax.eval_shape(  # shapes only: nothing to compile
        lambda o: (
            _apply(QNetwork(3, (8,)), o),
            _apply(QNetwork(3, (8,), dueling=True, layer_norm=True), o),
            _apply(QNetwork(3, (8,), num_atoms=7), o),
            _apply(QNetwork(3, (8,), num_atoms=7, dueling=True), o),
            _apply(QNetwork(5, (16,), conv=True, obs_ndim=3), jnp.ones((2, 10, 10, 4))),
        ),
        obs,
    )
    assert [s.shape for s in shapes] == [(5, 3), (5, 3), (5, 3, 7), (5, 3, 7), (2, 5)]


def test_dueling_head_advantages_average_to_value():
    """With the dueling head, mean_a Q(s, a) equals the value stream V(s)."""
    net = QNetwork(4, (8,), dueling=True)
    obs = jax.random.normal(jax.random.PRNGKey(1), (6, 3))
    params = net.init(jax.random.PRNGKey(0), obs)
    q = net.apply(params, obs)
    # value stream = the last Dense layer (1 output) applied to the torso features
    torso = jax.nn.relu(obs @ params["params"]["Dense_0"]["kernel"] + params["params"]["Dense_0"]["bias"])
    v = torso @ params["params"]["Dense_2"]["kernel"] + params["params"]["Dense_2"]["bias"]
    np.testing.assert_allclose(q.mean(-1), v[:, 0], rtol=1e-5, atol=1e-6)


def test_minatar_by_name_uses_the_conv_torso():
    run = train_deep(
        "Breakout-MinAtar", "dqn", steps=64, chunk_steps=64, net_arch=(16,), buffer_size=64,
        learning_starts=32, batch_size=8, train_freq=4, gradient_steps=1,
    )
    assert "Conv_0" in run.params["params"]
    assert run.metrics[-1]["loss"] is not None
    assert run.predict(np.zeros((10, 10, 4), np.float32)) in range(3)
