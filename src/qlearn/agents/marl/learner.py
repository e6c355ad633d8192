"""Deep cooperative value learners: independent DQN (IQL), VDN and QMIX, in one file.

The three differ only in how the agents' chosen Q-values become the value the TD loss is taken
on (the *mixer*):

- ``none`` — IQL (Tan 1993 with DQN learners, as the QMIX paper's baseline): each agent regresses
  its own ``Q_a(o_a, u_a)`` on ``r + γ max_u' Q_a^-(o'_a, u')`` with the team reward ``r``.
- ``vdn`` — VDN (Sunehag et al. 2018): ``Q_tot = Σ_a Q_a`` is regressed on
  ``r + γ Σ_a max_u' Q_a^-(o'_a, u')``.
- ``qmix`` — QMIX (Rashid et al. 2018): ``Q_tot = f(Q_1, ..., Q_n; s)`` with the monotonic
  hypernetwork mixer (``networks.QMixer``), regressed on
  ``r + γ f^-(max_u' Q_1^-, ..., max_u' Q_n^-; s')``.

``Q^-`` and ``f^-`` are the target networks (a hard copy of the online ones every
``target_update_interval`` env steps). With ``double_q`` the next actions are the online
network's argmax (van Hasselt et al. 2016), as PyMARL's option; the papers use the target's max.
Agents act ε-greedily on their own ``Q_a`` (decentralised execution); ε decays linearly from
``exploration_initial_eps`` to ``exploration_final_eps`` over ``exploration_fraction`` of the run.

Departures from the papers (docs/algorithms/qmix.md): feed-forward agent networks (the papers'
are GRUs over the action-observation history; the built-in tasks are fully observed), replay of
single transitions rather than whole episodes, Adam rather than RMSprop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import optax

from qlearn.agents.deep.common import check_bool, check_choice, check_net_arch, help_text, linear_schedule
from qlearn.agents.marl.networks import AgentQ, QMixer, agent_inputs, agent_q_values, vdn_mix
from qlearn.core.losses import huber_loss, squared_loss
from qlearn.errors import check_range

MIXERS = ("none", "vdn", "qmix")


@dataclass(frozen=True)
class MarlConfig:
    """Hyperparameters shared by IQL, VDN and QMIX (SB3's names where DQN has the same one)."""

    # read only as JAX values: inputs of the jitted driver's program, one per seed (train.marl)
    run_time: ClassVar[tuple[str, ...]] = ("learning_rate", "gamma", "exploration_initial_eps",
                                           "exploration_final_eps", "exploration_fraction")

    learning_rate: float = field(default=5e-4, metadata=help_text("Adam step size."))
    gamma: float = field(default=0.99, metadata=help_text("Discount factor γ."))
    buffer_size: int = field(default=5000, metadata=help_text("Replay capacity in transitions."))
    batch_size: int = field(default=32, metadata=help_text("Transitions per gradient step."))
    learning_starts: int = field(default=100, metadata=help_text("Env steps before the first gradient step."))
    train_freq: int = field(default=1, metadata=help_text("Env steps between gradient steps."))
    target_update_interval: int = field(default=200, metadata=help_text(
        "Env steps between hard copies of the online networks (agents and mixer) into the targets."))
    exploration_initial_eps: float = field(default=1.0, metadata=help_text("ε at the start."))
    exploration_final_eps: float = field(default=0.05, metadata=help_text("ε after the decay."))
    exploration_fraction: float = field(default=0.5, metadata=help_text(
        "Fraction of the run over which ε decays linearly."))
    net_arch: tuple[int, ...] = field(default=(64,), metadata=help_text("Hidden widths of each agent's MLP."))
    share_parameters: bool = field(default=True, metadata=help_text(
        "One agent network for all agents, with the agent's id appended as a one-hot."))
    double_q: bool = field(default=False, metadata=help_text(
        "Next actions from the online agents' argmax (Double Q) instead of the targets' max."))
    loss: str = field(default="mse", metadata=help_text("TD loss: mse (the papers') or huber."))
    max_grad_norm: float = field(default=10.0, metadata=help_text("Clip gradients to this global norm (0: off)."))

    mixer: ClassVar[str] = "none"
    default_env: ClassVar[str] = "two-step"

    def __post_init__(self) -> None:
        object.__setattr__(self, "net_arch", check_net_arch(self.net_arch))
        check_range("learning_rate", self.learning_rate, 0, low_open=True)
        check_range("gamma", self.gamma, 0, 1)
        check_range("buffer_size", self.buffer_size, 1, integer=True)
        check_range("batch_size", self.batch_size, 1, integer=True)
        check_range("learning_starts", self.learning_starts, 0, integer=True)
        check_range("train_freq", self.train_freq, 1, integer=True)
        check_range("target_update_interval", self.target_update_interval, 1, integer=True)
        check_range("exploration_initial_eps", self.exploration_initial_eps, 0, 1)
        check_range("exploration_final_eps", self.exploration_final_eps, 0, 1)
        check_range("exploration_fraction", self.exploration_fraction, 0, 1)
        check_bool("share_parameters", self.share_parameters)
        check_bool("double_q", self.double_q)
        check_choice("loss", self.loss, ("mse", "huber"))
        check_range("max_grad_norm", self.max_grad_norm, 0)


@dataclass(frozen=True)
class IQLConfig(MarlConfig):
    """Independent DQN learners on the team reward (no mixer)."""

    mixer: ClassVar[str] = "none"


@dataclass(frozen=True)
class VDNConfig(MarlConfig):
    """VDN: Q_tot = Σ_a Q_a."""

    mixer: ClassVar[str] = "vdn"


@dataclass(frozen=True)
class QMIXConfig(MarlConfig):
    """QMIX: the monotonic hypernetwork mixer of the global state."""

    mixing_embed_dim: int = field(default=8, metadata=help_text("Width of the mixing network's hidden layer."))
    hypernet_layers: int = field(default=1, metadata=help_text(
        "1: linear hypernetworks (the paper's); 2: a ReLU hidden layer of hypernet_embed units."))
    hypernet_embed: int = field(default=64, metadata=help_text("Hidden width of two-layer hypernetworks."))
    mixer_weights: str = field(default="abs", metadata=help_text(
        "abs: W1, w2 the absolute values of the hypernetworks (the paper's); softmax: normalised, "
        "each hidden unit a softmax-weighted sum of the agents' values (times n), the output a softmax-weighted mean."))

    mixer: ClassVar[str] = "qmix"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_range("mixing_embed_dim", self.mixing_embed_dim, 1, integer=True)
        check_range("hypernet_layers", self.hypernet_layers, 1, 2, integer=True)
        check_range("hypernet_embed", self.hypernet_embed, 1, integer=True)
        check_choice("mixer_weights", self.mixer_weights, ("abs", "softmax"))


class Problem(NamedTuple):
    """What a learner knows about its task: sizes only."""

    n_agents: int
    num_actions: int
    obs_dim: int
    state_dim: int


class LearnerState(NamedTuple):
    params: Any  # {"agent": ..., "mixer": ...} (mixer: {} for IQL and VDN)
    target: Any
    opt_state: Any
    updates: jax.Array  # gradient steps done, int32


class Batch(NamedTuple):
    """Replayed transitions (leading batch axis)."""

    obs: jax.Array  # (B, n, obs_dim)
    state: jax.Array  # (B, state_dim)
    actions: jax.Array  # (B, n) int32
    reward: jax.Array  # (B,) team reward
    discount: jax.Array  # (B,) γ·(1 − terminated)
    next_obs: jax.Array  # (B, n, obs_dim)
    next_state: jax.Array  # (B, state_dim)


@dataclass(frozen=True)
class MarlLearner:
    """The pure functions of one IQL / VDN / QMIX learner (unbatched over seeds)."""

    config: MarlConfig
    problem: Problem
    total_steps: int

    @property
    def mixer(self) -> str:
        return self.config.mixer

    def _nets(self):
        c, p = self.config, self.problem
        agent = AgentQ(p.num_actions, c.net_arch)
        mixer = None
        if self.mixer == "qmix":
            mixer = QMixer(p.n_agents, c.mixing_embed_dim, c.hypernet_layers, c.hypernet_embed,
                           c.mixer_weights)
        return agent, mixer

    def optimizer(self):
        c = self.config
        clip = [optax.clip_by_global_norm(c.max_grad_norm)] if c.max_grad_norm > 0 else []
        return optax.chain(*clip, optax.adam(c.learning_rate))

    def init(self, key) -> LearnerState:
        p, c = self.problem, self.config
        agent_net, mixer_net = self._nets()
        k_agent, k_mixer = jax.random.split(key)
        example = agent_inputs(jnp.zeros((p.n_agents, p.obs_dim)), p.n_agents, c.share_parameters)
        if c.share_parameters:
            agent = agent_net.init(k_agent, example[0])
        else:
            agent = jax.vmap(agent_net.init)(jax.random.split(k_agent, p.n_agents), example)
        mixer = {}
        if mixer_net is not None:
            mixer = mixer_net.init(k_mixer, jnp.zeros((p.n_agents,)), jnp.zeros((p.state_dim,)))
        params = {"agent": agent, "mixer": mixer}
        return LearnerState(params, params, self.optimizer().init(params), jnp.zeros((), jnp.int32))

    # -- acting --------------------------------------------------------------------------------
    def q_values(self, params, obs):
        """Every agent's Q-values: obs (..., n, obs_dim) -> (..., n, A)."""
        agent_net, _ = self._nets()
        return agent_q_values(agent_net, params["agent"], obs, self.problem.n_agents, self.config.share_parameters)

    def greedy(self, params, obs):
        """Each agent's greedy action (decentralised: argmax of its own Q_a), (..., n)."""
        return jnp.argmax(self.q_values(params, obs), -1).astype(jnp.int32)

    def epsilon(self, step):
        c = self.config
        return linear_schedule(c.exploration_initial_eps, c.exploration_final_eps,
                               c.exploration_fraction * self.total_steps)(step)

    def act(self, params, obs, key, step):
        """ε-greedy for every agent, each with its own coin: obs (n, obs_dim) -> actions (n,)."""
        k_explore, k_action = jax.random.split(key)
        n, A = self.problem.n_agents, self.problem.num_actions
        explore = jax.random.uniform(k_explore, (n,)) < self.epsilon(step)
        random = jax.random.randint(k_action, (n,), 0, A)
        return jnp.where(explore, random, self.greedy(params, obs)).astype(jnp.int32)

    # -- mixing and learning -------------------------------------------------------------------
    def mix(self, params, agent_qs, state):
        """Q_tot of the agents' values (..., n) in global state (..., state_dim): the sum for
        VDN, the mixer for QMIX; IQL has none and returns the agents' values unchanged."""
        if self.mixer == "vdn":
            return vdn_mix(agent_qs)
        if self.mixer == "qmix":
            _, mixer_net = self._nets()
            return mixer_net.apply(params["mixer"], agent_qs, state)
        return agent_qs

    def td_target(self, params, target, batch: Batch):
        """``y``: (B,) for VDN/QMIX, (B, n) for IQL (one target per agent)."""
        q_next = self.q_values(target, batch.next_obs)  # (B, n, A)
        if self.config.double_q:
            a_next = jnp.argmax(self.q_values(params, batch.next_obs), -1)
            v_next = jnp.take_along_axis(q_next, a_next[..., None], -1)[..., 0]
        else:
            v_next = jnp.max(q_next, -1)  # (B, n)
        v_tot = self.mix(target, v_next, batch.next_state)
        if self.mixer == "none":
            return batch.reward[:, None] + batch.discount[:, None] * v_tot
        return batch.reward + batch.discount * v_tot

    def chosen_values(self, params, batch: Batch):
        """Q_tot(s, u) of the replayed joint actions ((B, n) per agent for IQL)."""
        q = self.q_values(params, batch.obs)
        chosen = jnp.take_along_axis(q, batch.actions[..., None].astype(jnp.int32), -1)[..., 0]
        return self.mix(params, chosen, batch.state)

    def loss_fn(self, params, target, batch: Batch):
        y = jax.lax.stop_gradient(self.td_target(params, target, batch))
        q = self.chosen_values(params, batch)
        td = q - y
        per = squared_loss(td) if self.config.loss == "mse" else huber_loss(td)
        return jnp.mean(per), (td, q)

    def update(self, state: LearnerState, batch: Batch):
        """One gradient step on a minibatch; returns (state, metrics)."""
        grads, (td, q) = jax.grad(self.loss_fn, has_aux=True)(state.params, state.target, batch)
        updates, opt_state = self.optimizer().update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        loss = jnp.mean(squared_loss(td) if self.config.loss == "mse" else huber_loss(td))
        return state._replace(params=params, opt_state=opt_state, updates=state.updates + 1), {
            "loss": loss, "q_tot_mean": jnp.mean(q)}

    def sync_target(self, state: LearnerState, step) -> LearnerState:
        """A hard copy into the targets after every ``target_update_interval``-th env step."""
        due = (step + 1) % self.config.target_update_interval == 0
        target = jax.tree.map(lambda t, p: jnp.where(due, p, t), state.target, state.params)
        return state._replace(target=target)


def make_marl_learner(config: MarlConfig, problem: Problem, total_steps: int) -> MarlLearner:
    return MarlLearner(config, problem, int(total_steps))
