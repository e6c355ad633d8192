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

Agents: ``agent="mlp"`` (the default) is a feed-forward network of the current observation,
trained on replayed single transitions (:class:`Batch`). ``agent="rnn"`` is the papers' and
PyMARL's: a GRU over each agent's action-observation history (``networks.RecurrentAgentQ``; its
inputs the observation, the agent's last action and, with sharing, its id), trained on whole
replayed episodes (:class:`EpisodeBatch`): the online and target GRUs are unrolled over each
episode from a zero hidden state, the mixer is applied at every step with that step's global
state, and the TD loss is the mean over the episodes' valid steps (padding masked out).

Departures from the papers (docs/algorithms/qmix.md): feed-forward agents unless
``agent="rnn"``; Adam rather than RMSprop.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import optax

from qlearn.agents.deep.common import check_bool, check_choice, check_net_arch, help_text, linear_schedule
from qlearn.agents.marl.networks import (
    AgentQ, QMixer, RecurrentAgentQ, agent_inputs, agent_q_values, recurrent_q_step, vdn_mix,
)
from qlearn.core.losses import huber_loss, squared_loss
from qlearn.errors import QLearnError, check_range

MIXERS = ("none", "vdn", "qmix")
AGENTS = ("mlp", "rnn")


@dataclass(frozen=True)
class MarlConfig:
    """Hyperparameters shared by IQL, VDN and QMIX (SB3's names where DQN has the same one)."""

    # read only as JAX values: inputs of the jitted driver's program, one per seed (train.marl)
    run_time: ClassVar[tuple[str, ...]] = ("learning_rate", "gamma", "exploration_initial_eps",
                                           "exploration_final_eps", "exploration_fraction")

    learning_rate: float = field(default=5e-4, metadata=help_text("Adam step size."))
    gamma: float = field(default=0.99, metadata=help_text("Discount factor γ."))
    buffer_size: int = field(default=5000, metadata=help_text(
        "Replay capacity in transitions (agent=rnn: in episodes)."))
    batch_size: int = field(default=32, metadata=help_text("Transitions per gradient step (agent=rnn: episodes)."))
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
    agent: str = field(default="mlp", metadata=help_text(
        "mlp: a feed-forward network of the current observation, replaying single transitions; rnn: "
        "PyMARL's GRU over the action-observation history, replaying whole episodes."))
    rnn_hidden_dim: int = field(default=64, metadata=help_text(
        "agent=rnn: width of the agent's ReLU layer and GRU (PyMARL's 64)."))
    episode_limit: int = field(default=0, metadata=help_text(
        "agent=rnn on a game with no time limit and no bound of its own: cut its episodes after this "
        "many steps (they bootstrap), the length of the replayed episodes; 0: the env's own bound."))
    td_lambda: float = field(default=0.0, metadata=help_text(
        "agent=rnn: λ of TD(λ) targets over the replayed episode (pymarl2's td_lambda); 0: one-step targets."))

    mixer: ClassVar[str] = "none"
    default_env: ClassVar[str] = "two-step"
    # what the trainer's value-bound warning suggests (train.marl.value_bound_warning)
    divergence_hint: ClassVar[str] = "a lower learning_rate or gamma"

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
        check_choice("agent", self.agent, AGENTS)
        check_range("rnn_hidden_dim", self.rnn_hidden_dim, 1, integer=True)
        check_range("episode_limit", self.episode_limit, 0, integer=True)
        check_range("td_lambda", self.td_lambda, 0, 1)
        for name in ("episode_limit", "td_lambda"):
            if self.agent == "mlp" and getattr(self, name):
                raise QLearnError(f"{name} is read only with agent='rnn' (mlp agents replay single transitions), "
                                  f"got {name}={getattr(self, name)} with agent='mlp'.")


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
    divergence_hint: ClassVar[str] = "mixer_weights='softmax' with a lower gamma (0.9 learns on MPE simple spread)"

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


class EpisodeBatch(NamedTuple):
    """Replayed episodes for ``agent="rnn"`` (leading batch axis; T the episode limit). Step t of
    an episode acts on ``obs[t]``; ``obs[t + 1]`` is what it reached (``obs[T]`` is there so that
    an episode of all T steps has its last next observation). Steps past the episode's end are
    padding: zeros, ``mask`` 0."""

    obs: jax.Array  # (B, T + 1, n, obs_dim)
    state: jax.Array  # (B, T + 1, state_dim)
    actions: jax.Array  # (B, T, n) int32
    reward: jax.Array  # (B, T)
    discount: jax.Array  # (B, T) γ·(1 − terminated)
    mask: jax.Array  # (B, T) 1 on the episode's steps, 0 on padding


class AgentMemory(NamedTuple):
    """What recurrent agents carry between steps of an episode (zeros at its start)."""

    hidden: jax.Array  # (n, rnn_hidden_dim)
    last_action: jax.Array  # (n, A) one-hot of each agent's previous action (zeros at the first step)


@dataclass(frozen=True)
class MarlLearner:
    """The pure functions of one IQL / VDN / QMIX learner (unbatched over seeds)."""

    config: MarlConfig
    problem: Problem
    total_steps: int

    @property
    def mixer(self) -> str:
        return self.config.mixer

    @property
    def recurrent(self) -> bool:
        return self.config.agent == "rnn"

    def _nets(self):
        c, p = self.config, self.problem
        agent = RecurrentAgentQ(p.num_actions, c.rnn_hidden_dim) if self.recurrent else AgentQ(p.num_actions,
                                                                                              c.net_arch)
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
        width = p.obs_dim + (p.num_actions if self.recurrent else 0)  # rnn: the last action too
        example = agent_inputs(jnp.zeros((p.n_agents, width)), p.n_agents, c.share_parameters)
        hidden = jnp.zeros((p.n_agents, c.rnn_hidden_dim if self.recurrent else 0))

        def agent_init(k, h, x):
            return agent_net.init(k, h, x) if self.recurrent else agent_net.init(k, x)

        if c.share_parameters:
            agent = agent_init(k_agent, hidden[0], example[0])
        else:
            agent = jax.vmap(agent_init)(jax.random.split(k_agent, p.n_agents), hidden, example)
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

    # -- recurrent agents (agent="rnn") ---------------------------------------------------------
    def start_memory(self):
        """What the agents carry into an episode's first step: zeros (rnn), nothing (mlp: ())."""
        p = self.problem
        if not self.recurrent:
            return ()
        return AgentMemory(jnp.zeros((p.n_agents, self.config.rnn_hidden_dim)),
                           jnp.zeros((p.n_agents, p.num_actions)))

    def recurrent_q(self, params, memory: AgentMemory, obs):
        """One step of every agent's GRU: (next hidden (..., n, H), Q-values (..., n, A))."""
        agent_net, _ = self._nets()
        return recurrent_q_step(agent_net, params["agent"], memory.hidden, obs, memory.last_action,
                                self.problem.n_agents, self.config.share_parameters)

    def _remember(self, hidden, actions) -> AgentMemory:
        return AgentMemory(hidden, jax.nn.one_hot(actions, self.problem.num_actions, dtype=jnp.float32))

    def act_recurrent(self, params, memory: AgentMemory, obs, key, step):
        """ε-greedy on the GRUs' Q-values: (memory after this step, actions (n,))."""
        k_explore, k_action = jax.random.split(key)
        n, A = self.problem.n_agents, self.problem.num_actions
        hidden, q = self.recurrent_q(params, memory, obs)
        explore = jax.random.uniform(k_explore, (n,)) < self.epsilon(step)
        random = jax.random.randint(k_action, (n,), 0, A)
        actions = jnp.where(explore, random, jnp.argmax(q, -1)).astype(jnp.int32)
        return self._remember(hidden, actions), actions

    def greedy_step(self, params, memory, obs):
        """Greedy actions (..., n) of either agent kind with what it carries between steps
        (from ``start_memory()``): (memory, actions)."""
        if not self.recurrent:
            return memory, self.greedy(params, obs)
        hidden, q = self.recurrent_q(params, memory, obs)
        actions = jnp.argmax(q, -1).astype(jnp.int32)
        return self._remember(hidden, actions), actions

    def unroll(self, params, obs, actions):
        """Every agent's Q-values over whole episodes from a zero hidden state: obs
        (B, T + 1, n, obs_dim), actions (B, T, n) -> (B, T + 1, n, A); step t's input holds the
        action of step t − 1 (zeros at t = 0)."""
        B, n, A = obs.shape[0], self.problem.n_agents, self.problem.num_actions
        last = jnp.concatenate([jnp.zeros((B, 1, n, A)), jax.nn.one_hot(actions, A, dtype=jnp.float32)], 1)

        def body(hidden, x):
            obs_t, last_t = x
            return self.recurrent_q(params, AgentMemory(hidden, last_t), obs_t)

        hidden0 = jnp.zeros((B, n, self.config.rnn_hidden_dim))
        _, q = jax.lax.scan(body, hidden0, (jnp.swapaxes(obs, 0, 1), jnp.swapaxes(last, 0, 1)))
        return jnp.swapaxes(q, 0, 1)

    def episode_loss_fn(self, params, target, batch: EpisodeBatch):
        """The masked TD loss over replayed episodes: the mean of the per-step losses on the
        episodes' valid steps (each IQL agent's counted apart)."""
        q = self.unroll(params, batch.obs, batch.actions)  # (B, T + 1, n, A)
        q_next = self.unroll(target, batch.obs, batch.actions)[:, 1:]
        if self.config.double_q:
            a_next = jnp.argmax(jax.lax.stop_gradient(q[:, 1:]), -1)
            v_next = jnp.take_along_axis(q_next, a_next[..., None], -1)[..., 0]
        else:
            v_next = jnp.max(q_next, -1)  # (B, T, n)
        v_tot = self.mix(target, v_next, batch.state[:, 1:])
        chosen = jnp.take_along_axis(q[:, :-1], batch.actions[..., None].astype(jnp.int32), -1)[..., 0]
        q_tot = self.mix(params, chosen, batch.state[:, :-1])
        reward, discount, mask = batch.reward, batch.discount, batch.mask
        if self.mixer == "none":
            reward, discount, mask = reward[..., None], discount[..., None], jnp.broadcast_to(
                mask[..., None], q_tot.shape)
        if self.config.td_lambda:
            y = jax.lax.stop_gradient(lambda_returns(reward, discount, v_tot, batch.mask, self.config.td_lambda))
        else:
            y = jax.lax.stop_gradient(reward + discount * v_tot)
        td = (q_tot - y) * mask
        per = squared_loss(td) if self.config.loss == "mse" else huber_loss(td)
        count = jnp.maximum(jnp.sum(mask), 1.0)
        return jnp.sum(per) / count, (jnp.sum(per) / count, jnp.sum(q_tot * mask) / count)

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

    def update(self, state: LearnerState, batch: Batch | EpisodeBatch):
        """One gradient step on a minibatch (of episodes for rnn); returns (state, metrics)."""
        if self.recurrent:
            grads, (loss, q_mean) = jax.grad(self.episode_loss_fn, has_aux=True)(state.params, state.target, batch)
        else:
            grads, (td, q) = jax.grad(self.loss_fn, has_aux=True)(state.params, state.target, batch)
            loss = jnp.mean(squared_loss(td) if self.config.loss == "mse" else huber_loss(td))
            q_mean = jnp.mean(q)
        updates, opt_state = self.optimizer().update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        return state._replace(params=params, opt_state=opt_state, updates=state.updates + 1), {
            "loss": loss, "q_tot_mean": q_mean}

    def sync_target(self, state: LearnerState, step) -> LearnerState:
        """A hard copy into the targets after every ``target_update_interval``-th env step."""
        due = (step + 1) % self.config.target_update_interval == 0
        target = jax.tree.map(lambda t, p: jnp.where(due, p, t), state.target, state.params)
        return state._replace(target=target)


def lambda_returns(reward, discount, v_next, mask, lam):
    """TD(λ) targets over episodes (Sutton & Barto 2018, §12.1; pymarl2's ``td_lambda``):
    ``G_t = r_t + d_t ((1 − λ) V_{t+1} + λ G_{t+1})``, where ``G_{t+1}`` is ``V_{t+1}`` past the
    episode's last valid step (a truncated episode bootstraps there; ``d_t`` = 0 ends a terminated
    one). ``reward``/``discount`` (B, T) or (B, T, 1), ``v_next`` (B, T[, n]) the target values of
    the states reached, ``mask`` (B, T); λ = 0 gives the one-step targets."""
    valid_next = jnp.concatenate([mask[:, 1:], jnp.zeros_like(mask[:, :1])], 1) > 0
    valid_next = valid_next.reshape(valid_next.shape + (1,) * (v_next.ndim - 2))

    def back(g_next, x):
        r, d, v, more = x
        g = r + d * ((1 - lam) * v + lam * jnp.where(more, g_next, v))
        return g, g

    xs = tuple(jnp.swapaxes(jnp.broadcast_to(x, v_next.shape), 0, 1) for x in (reward, discount, v_next, valid_next))
    _, g = jax.lax.scan(back, jnp.zeros_like(xs[2][0]), xs, reverse=True)
    return jnp.swapaxes(g, 0, 1)


def make_marl_learner(config: MarlConfig, problem: Problem, total_steps: int) -> MarlLearner:
    return MarlLearner(config, problem, int(total_steps))
