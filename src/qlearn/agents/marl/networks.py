"""Per-agent Q-networks and the mixers of value decomposition.

- :class:`AgentQ`: an MLP from one agent's observation to its ``Q_a(o_a, ·)``. With parameter
  sharing one network serves every agent and sees the agent's id as a one-hot appended to its
  observation; without it each agent has its own parameters (stacked on a leading agent axis).
- :class:`RecurrentAgentQ`: PyMARL's recurrent agent (Rashid et al. 2018, §4 and Fig. 2c): a ReLU
  layer, a GRU cell over the agent's action-observation history and a linear Q head, fed the
  observation, the agent's own last action as a one-hot, and (with sharing) its id as a one-hot.
- :func:`vdn_mix`: Sunehag et al. 2018, ``Q_tot = Σ_a Q_a``.
- :class:`QMixer`: Rashid et al. 2018, ``Q_tot = w2ᵀ ELU(W1ᵀ q + b1) + V(s)`` whose weights
  ``W1 (n, embed)`` and ``w2 (embed,)`` are the absolute values of hypernetworks of the global
  state ``s`` (so ∂Q_tot/∂Q_a ≥ 0: the greedy joint action is every agent's own greedy action),
  ``b1`` a linear map of ``s`` and ``V(s)`` a two-layer MLP (the paper's §4 and Fig. 2).
  ``hypernet_layers = 1`` is the paper's linear hypernetworks, 2 a ReLU hidden layer of
  ``hypernet_embed`` units (PyMARL's option). ``weights = "softmax"`` (ours, not the paper's)
  normalises the hypernetworks' outputs instead of taking their absolute values: ``W1[:, e]`` is
  ``n`` times a softmax over the agents and ``w2`` a softmax over the hidden units, so the mixer
  stays monotonic but its gain is bounded, ``Σ_a ∂Q_tot/∂Q_a ≤ n`` (VDN's sum has exactly ``n``).
"""

from __future__ import annotations

from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp


class AgentQ(nn.Module):
    num_actions: int
    net_arch: Sequence[int] = (64,)

    @nn.compact
    def __call__(self, x: jnp.ndarray) -> jnp.ndarray:
        x = x.astype(jnp.float32)
        for width in self.net_arch:
            x = nn.relu(nn.Dense(width)(x))
        return nn.Dense(self.num_actions)(x)


class RecurrentAgentQ(nn.Module):
    num_actions: int
    hidden_dim: int = 64

    @nn.compact
    def __call__(self, hidden: jnp.ndarray, x: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
        """One step: ``hidden`` (..., H) and input ``x`` (..., d) -> (next hidden, Q (..., A))."""
        x = nn.relu(nn.Dense(self.hidden_dim)(x.astype(jnp.float32)))
        hidden, _ = nn.GRUCell(self.hidden_dim)(hidden, x)
        return hidden, nn.Dense(self.num_actions)(hidden)


class QMixer(nn.Module):
    n_agents: int
    embed_dim: int = 8
    hypernet_layers: int = 1
    hypernet_embed: int = 64
    weights: str = "abs"  # "abs": the paper's |hypernet|; "softmax": normalised, Σ_a ∂Q_tot/∂Q_a ≤ n
    monotonic: bool = True  # False only for the tests' broken mixer (no abs on the weights)

    def _hyper(self, s, out: int, name: str):
        if self.hypernet_layers == 1:
            return nn.Dense(out, name=name)(s)
        h = nn.relu(nn.Dense(self.hypernet_embed, name=name + "_hidden")(s))
        return nn.Dense(out, name=name)(h)

    @nn.compact
    def __call__(self, agent_qs: jnp.ndarray, state: jnp.ndarray) -> jnp.ndarray:
        """``agent_qs`` (..., n) and ``state`` (..., state_dim) -> ``Q_tot`` (...)."""
        s = state.astype(jnp.float32)
        positive = jnp.abs if self.monotonic else (lambda w: w)
        softmax = self.weights == "softmax"
        w1 = self._hyper(s, self.n_agents * self.embed_dim, "hyper_w1")
        w1 = w1.reshape(s.shape[:-1] + (self.n_agents, self.embed_dim))
        # softmax: each hidden unit a weighted sum of the n agents' values, its weights summing to n
        w1 = self.n_agents * jax.nn.softmax(w1, axis=-2) if softmax else positive(w1)
        b1 = nn.Dense(self.embed_dim, name="hyper_b1")(s)
        hidden = nn.elu(jnp.einsum("...n,...ne->...e", agent_qs, w1) + b1)
        w2 = self._hyper(s, self.embed_dim, "hyper_w2")
        w2 = jax.nn.softmax(w2, axis=-1) if softmax else positive(w2)  # softmax: a weighted mean of the units
        v = nn.Dense(1, name="v_out")(nn.relu(nn.Dense(self.embed_dim, name="v_hidden")(s)))[..., 0]
        return jnp.sum(hidden * w2, -1) + v


def vdn_mix(agent_qs: jnp.ndarray) -> jnp.ndarray:
    """Sunehag et al. 2018: ``Q_tot`` is the sum of the agents' Q-values, (..., n) -> (...)."""
    return jnp.sum(agent_qs, -1)


def agent_inputs(obs: jnp.ndarray, n_agents: int, share: bool) -> jnp.ndarray:
    """(..., n, obs_dim) observations -> the networks' inputs: with sharing the agent's id is
    appended as a one-hot (..., n, obs_dim + n)."""
    if not share:
        return obs.astype(jnp.float32)
    ids = jnp.broadcast_to(jnp.eye(n_agents, dtype=jnp.float32), obs.shape[:-1] + (n_agents,))
    return jnp.concatenate([obs.astype(jnp.float32), ids], -1)


def agent_q_values(net: AgentQ, params, obs: jnp.ndarray, n_agents: int, share: bool) -> jnp.ndarray:
    """Every agent's Q-values, (..., n, obs_dim) -> (..., n, A). Shared params are one network;
    unshared params carry a leading agent axis and each agent uses its own."""
    x = agent_inputs(obs, n_agents, share)
    if share:
        return net.apply(params, x)
    x = jnp.moveaxis(x, -2, 0)  # (n, ..., d)
    q = jax.vmap(net.apply)(params, x)
    return jnp.moveaxis(q, 0, -2)


def recurrent_q_step(net: RecurrentAgentQ, params, hidden: jnp.ndarray, obs: jnp.ndarray, last_action: jnp.ndarray,
                     n_agents: int, share: bool) -> tuple[jnp.ndarray, jnp.ndarray]:
    """One step of every agent's GRU: hidden (..., n, H), obs (..., n, obs_dim) and the agents'
    last actions as one-hots (..., n, A) -> (next hidden, Q-values (..., n, A))."""
    x = agent_inputs(jnp.concatenate([obs.astype(jnp.float32), last_action], -1), n_agents, share)
    if share:
        return net.apply(params, hidden, x)
    hidden, x = jnp.moveaxis(hidden, -2, 0), jnp.moveaxis(x, -2, 0)
    hidden, q = jax.vmap(net.apply)(params, hidden, x)
    return jnp.moveaxis(hidden, 0, -2), jnp.moveaxis(q, 0, -2)
