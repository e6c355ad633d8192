"""PQN: Parallelised Q-Network (Gallici et al. 2024, "Simplifying Deep Temporal Difference Learning").

No replay buffer and no target network: many parallel envs act ε-greedily for ``num_steps``
vector steps, Q(λ) targets are computed backwards over that rollout with the current network,
and the network (an MLP with LayerNorm, which is what keeps TD stable without a target net)
is trained on the rollout for ``num_epochs`` passes of ``num_minibatches`` minibatches.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import optax

from qlearn.agents.deep.common import (
    DeepAgent,
    Transition,
    check_bool,
    check_net_arch,
    discrete_actions,
    epsilon_greedy,
    help_text as _help,
    linear_schedule,
)
from qlearn.core import losses
from qlearn.core.networks import QNetwork
from qlearn.envs.spec import EnvSpec
from qlearn.errors import QLearnError, check_range


@dataclass(frozen=True)
class PQNConfig:
    learning_rate: float = field(default=3e-4, metadata=_help("RAdam step size."))
    num_envs: int = field(default=32, metadata=_help("Parallel environments per seed."))
    num_steps: int = field(default=64, metadata=_help("Vector steps per rollout between updates."))
    num_epochs: int = field(default=4, metadata=_help("Passes over each rollout."))
    num_minibatches: int = field(default=16, metadata=_help("Minibatches per pass (num_envs·num_steps must divide evenly)."))
    gamma: float = field(default=0.99, metadata=_help("Discount factor."))
    q_lambda: float = field(default=0.65, metadata=_help("λ of the Q(λ) targets (0 = one-step Q-learning, 1 = Monte Carlo)."))
    exploration_fraction: float = field(default=0.2, metadata=_help("Fraction of the run over which ε decays linearly."))
    exploration_initial_eps: float = field(default=1.0, metadata=_help("Initial ε of ε-greedy exploration."))
    exploration_final_eps: float = field(default=0.05, metadata=_help("Final ε of ε-greedy exploration."))
    max_grad_norm: float = field(default=10.0, metadata=_help("Clip gradients to this global norm (0 disables clipping)."))
    net_arch: tuple[int, ...] = field(default=(128, 128), metadata=_help("Hidden layer widths of the Q-network MLP."))
    layer_norm: bool = field(default=True, metadata=_help("LayerNorm after each hidden layer (PQN's stabiliser)."))
    lr_linear_decay: bool = field(default=True, metadata=_help("Decay the learning rate linearly to 0 over the run."))
    torso: str = field(default="auto", metadata=_help("Network torso: mlp, conv or auto (conv for 3-D observations)."))

    def __post_init__(self) -> None:
        check_range("learning_rate", self.learning_rate, 0, low_open=True)
        check_range("num_envs", self.num_envs, 1, integer=True)
        check_range("num_steps", self.num_steps, 1, integer=True)
        check_range("num_epochs", self.num_epochs, 1, integer=True)
        check_range("num_minibatches", self.num_minibatches, 1, integer=True)
        if (self.num_envs * self.num_steps) % self.num_minibatches:
            raise QLearnError(
                f"num_minibatches must divide num_envs·num_steps ({self.num_envs * self.num_steps}), "
                f"got {self.num_minibatches}."
            )
        check_range("gamma", self.gamma, 0, 1)
        check_range("q_lambda", self.q_lambda, 0, 1)
        check_range("exploration_fraction", self.exploration_fraction, 0, 1)
        check_range("exploration_initial_eps", self.exploration_initial_eps, 0, 1)
        check_range("exploration_final_eps", self.exploration_final_eps, 0, 1)
        check_range("max_grad_norm", self.max_grad_norm, 0)
        object.__setattr__(self, "net_arch", check_net_arch(self.net_arch))
        check_bool("layer_norm", self.layer_norm)
        check_bool("lr_linear_decay", self.lr_linear_decay)
        if self.torso not in ("auto", "mlp", "conv"):
            raise QLearnError(f"torso must be one of auto, mlp, conv, got {self.torso!r}.")


class PQNState(NamedTuple):
    params: Any
    opt_state: Any
    rollout: Transition  # (num_steps, num_envs, ...)


def make_network(config: PQNConfig, spec: EnvSpec) -> QNetwork:
    conv = config.torso == "conv" or (config.torso == "auto" and len(spec.obs_shape) == 3)
    return QNetwork(
        num_actions=discrete_actions(spec, "pqn"),
        net_arch=config.net_arch,
        layer_norm=config.layer_norm,
        conv=conv,
        obs_ndim=len(spec.obs_shape),
    )


def make_pqn(config: PQNConfig, spec: EnvSpec, total_steps: int) -> DeepAgent:
    net = make_network(config, spec)
    E, T = config.num_envs, config.num_steps
    num_updates = max(total_steps // (E * T), 1)
    minibatch = E * T // config.num_minibatches
    if config.lr_linear_decay:
        steps_per_update = config.num_epochs * config.num_minibatches
        lr = optax.linear_schedule(config.learning_rate, 0.0, num_updates * steps_per_update)
    else:
        lr = config.learning_rate
    clip = [optax.clip_by_global_norm(config.max_grad_norm)] if config.max_grad_norm > 0 else []
    optimizer = optax.chain(*clip, optax.radam(lr))
    epsilon = linear_schedule(
        config.exploration_initial_eps, config.exploration_final_eps, config.exploration_fraction * total_steps
    )

    def q_values(params, obs):
        return net.apply(params, obs)

    def init(key):
        example = spec.example_obs()
        params = net.init(key, example[None])
        rollout = Transition(
            jnp.zeros((T, E) + spec.obs_shape, spec.obs_dtype),
            jnp.zeros((T, E), jnp.int32),
            jnp.zeros((T, E)),
            jnp.zeros((T, E), bool),
            jnp.zeros((T, E), bool),
            jnp.zeros((T, E) + spec.obs_shape, spec.obs_dtype),
        )
        return PQNState(params, optimizer.init(params), rollout)

    def act(state, obs, key, step):
        return epsilon_greedy(q_values(state.params, obs), key, epsilon(step * E))

    def loss_fn(params, obs, action, target):
        q = net.apply(params, obs)
        q_a = jnp.take_along_axis(q, action[:, None], 1)[:, 0]
        return jnp.mean(losses.squared_loss(q_a - target)), jnp.mean(q)

    grad_fn = jax.value_and_grad(loss_fn, has_aux=True)

    def update(state: PQNState, key):
        ro = state.rollout
        q_next = net.apply(state.params, ro.next_obs.reshape((T * E,) + spec.obs_shape)).reshape(T, E, -1)
        q_next_max = jnp.max(q_next, -1)
        discount = config.gamma * (1.0 - ro.terminated.astype(jnp.float32))
        continues = 1.0 - jnp.logical_or(ro.terminated, ro.truncated).astype(jnp.float32)
        targets = jax.vmap(losses.q_lambda_returns, (1, 1, 1, 1, None), 1)(
            ro.reward, discount, q_next_max, continues, config.q_lambda
        )
        flat_obs = ro.obs.reshape((T * E,) + spec.obs_shape)
        flat_action = ro.action.reshape(-1)
        flat_target = jax.lax.stop_gradient(targets.reshape(-1))

        def epoch(carry, k):
            def minibatch_step(c, idx):
                params, opt_state = c
                (loss, q_mean), grads = grad_fn(params, flat_obs[idx], flat_action[idx], flat_target[idx])
                updates, opt_state = optimizer.update(grads, opt_state, params)
                return (optax.apply_updates(params, updates), opt_state), (loss, q_mean)

            perm = jax.random.permutation(k, T * E).reshape(config.num_minibatches, minibatch)
            return jax.lax.scan(minibatch_step, carry, perm)

        (params, opt_state), (loss, q_mean) = jax.lax.scan(
            epoch, (state.params, state.opt_state), jax.random.split(key, config.num_epochs)
        )
        return PQNState(params, opt_state, ro), jnp.mean(loss), jnp.mean(q_mean)

    def observe(state: PQNState, tr: Transition, key, step):
        pos = step % T
        rollout = jax.tree.map(lambda r, x: r.at[pos].set(x.astype(r.dtype)), state.rollout, tr)
        state = state._replace(rollout=rollout)
        train_now = pos == T - 1
        state, loss, q_mean = jax.lax.cond(
            train_now, lambda s: update(s, key), lambda s: (s, jnp.zeros(()), jnp.zeros(())), state
        )
        return state, {"loss": loss, "q_mean": q_mean, "trained": train_now.astype(jnp.float32)}

    return DeepAgent(init, act, observe, q_values, lambda s: s.params, epsilon)
