"""What the continuous-action agents share (NAF, DDPG, TD3): the Box they act in, exploration
noise, the actor step, the training schedule and the Config fields.

Actions live in two spaces. The networks and the replay buffer work in the *normalised* space
[-1, 1]^d (a tanh output); the env gets ``low + (u + 1)/2 · (high − low)``, clipped to the
bounds, so no action ever leaves the Box whatever the rounding. This is Stable-Baselines3's
convention (``scale_action`` / ``unscale_action``): exploration noise is added in the normalised
space and the noisy action clipped to [-1, 1] before it is rescaled, so ``noise_std`` = 0.1 is
5 % of the action range. A Box with an infinite bound cannot be squashed into and is refused.

Replay is uniform, or prioritized (``prioritized=True``, as DQN's option: the learners weight
their losses by the importance weights and give the first critic's TD errors as priorities).

Exploration (RL Zoo ``noise_type`` / ``noise_std``; SB3's ``action_noise``): ``normal`` adds
N(0, σ²) per action dimension and step; ``ornstein-uhlenbeck`` adds an OU process per env,
x ← x + θ(0 − x)·dt + σ·√dt·N(0, 1) (SB3's θ = 0.15, dt = 0.01), reset to 0 when the env's
episode ends; ``none`` acts greedily. Before ``learning_starts`` env steps the actor acts
uniformly at random over the Box (plus the noise), as SB3 does.

The actor (``make_actor``) takes any ``policy(params, obs) -> u in [-1, 1]`` (DDPG/TD3: the
policy net; NAF: the μ head), so all three act, explore and store their items the same way.
With ``n_step`` > 1 it keeps a window of the last n transitions per env (``qlearn.replay.nstep``)
and stores n-step items (G, γ^m·(1 − terminated), the bootstrap observation); the learners'
targets read the discount from the item, so they are the same for every n.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.deep.common import (
    check_bool,
    check_choice,
    check_net_arch,
    check_off_policy,
    check_prioritized,
    help_text as _help,
    make_replay,
)
from qlearn.agents.deep.dqn import ReplayItem
from qlearn.agents.deep.protocol import Actor, Transition
from qlearn.envs.spec import Box, EnvSpec
from qlearn.errors import QLearnError, check_range
from qlearn.replay import nstep

NOISE_TYPES = ("normal", "ornstein-uhlenbeck", "none")
OU_THETA = 0.15  # SB3's OrnsteinUhlenbeckActionNoise defaults
OU_DT = 1e-2


def box_bounds(spec: EnvSpec, algo: str) -> tuple[np.ndarray, np.ndarray]:
    """``(low, high)`` of ``spec``'s Box action space (float32, action shape); one sentence for a
    Discrete or MultiDiscrete space or a Box with an infinite bound."""
    space = spec.action_space
    if not isinstance(space, Box):
        raise QLearnError(
            f"{algo} needs a Box (continuous) action space; {spec.describe()} has {space}: use dqn or pqn."
        )
    low, high = space.bounds()
    if not (np.all(np.isfinite(low)) and np.all(np.isfinite(high))):
        raise QLearnError(
            f"{algo} squashes its actions into the Box bounds, which must be finite; {spec.describe()} has {space}: "
            "give the env finite action bounds first (e.g. gymnasium.wrappers.TransformAction with a bounded Box)."
        )
    return low.astype(np.float32), high.astype(np.float32)


def to_env(u: jax.Array, low: np.ndarray, high: np.ndarray) -> jax.Array:
    """Normalised actions u ∈ [-1, 1] → env actions in [low, high] (clipped: never outside)."""
    return jnp.clip(low + (u + 1.0) * (0.5 * (high - low)), low, high)


def from_env(a: jax.Array, low: np.ndarray, high: np.ndarray) -> jax.Array:
    """Env actions → the normalised space the networks and the buffer use."""
    return jnp.clip(2.0 * (a.astype(jnp.float32) - low) / (high - low) - 1.0, -1.0, 1.0)


def parse_action_noise(value: Any) -> tuple[str, float | None]:
    """SB3's ``action_noise`` as (noise type, std or None): a noise name, or a number (the std of
    normal noise; CLI text such as "0.2" too)."""
    if isinstance(value, str) and value in NOISE_TYPES:
        return value, None
    if not isinstance(value, bool):
        try:
            std = float(value)
        except (TypeError, ValueError):
            std = None
        if std is not None and math.isfinite(std) and std >= 0:
            return "normal", std
    raise QLearnError(
        f"action_noise must be a noise name ({', '.join(NOISE_TYPES)}) or a number >= 0 (the std of normal noise), "
        f"got {value!r}."
    )


@dataclass(frozen=True)
class ContinuousConfig:
    """Hyperparameters every continuous-action agent has (SB3 names; defaults: the RL Zoo's
    Pendulum-v1 settings for TD3 and DDPG)."""

    default_env: ClassVar[str] = "Pendulum-v1"  # the CLI's env when none is named (the family's is CartPole-v1)
    # Read by the agents only as JAX values: inputs of the compiled program, one per seed, so a
    # run or a sweep that changes only these compiles nothing (``qlearn.train.deep.setup``).
    # (target_policy_noise is not among them: TD3 skips the smoothing in Python when it is 0.)
    run_time: ClassVar[tuple[str, ...]] = ("learning_rate", "gamma", "tau", "noise_std")
    # Named sets of defaults: ``preset="sb3"`` fills every field the user did not give with
    # Stable-Baselines3 2.x TD3's / DDPG's default (no action noise, γ 0.99, buffer 1M,
    # learning_starts 100, ...), so an RL Zoo entry, which lists only what differs from SB3's
    # defaults (e.g. MountainCarContinuous-v0's), means what it means in the zoo.
    presets: ClassVar[dict[str, dict[str, Any]]] = {
        "qlearn": {},
        "sb3": dict(
            learning_rate=1e-3, buffer_size=1_000_000, learning_starts=100, batch_size=256, tau=0.005, gamma=0.99,
            train_freq=1, gradient_steps=1, noise_type="none", net_arch=(400, 300), torch_init=True, n_step=1,
            prioritized=False,
        ),
    }

    learning_rate: float = field(default=1e-3, metadata=_help("Adam step size (actor and critic)."))
    buffer_size: int = field(default=200_000, metadata=_help("Replay buffer capacity in transitions."))
    learning_starts: int = field(default=10_000, metadata=_help("Env steps of uniformly random actions before learning begins."))
    batch_size: int = field(default=256, metadata=_help("Transitions per gradient step."))
    tau: float = field(default=0.005, metadata=_help("Polyak rate of the target networks (1 copies them)."))
    gamma: float = field(default=0.98, metadata=_help("Discount factor."))
    train_freq: int = field(default=1, metadata=_help("Train every this many vector steps."))
    gradient_steps: int = field(default=1, metadata=_help("Gradient steps per training round; -1: as many as env steps collected in the round (train_freq·num_envs, as SB3)."))
    action_noise: Any = field(default=None, metadata=_help(
        "SB3's action_noise: a noise name (normal, ornstein-uhlenbeck, none) or a number (the std of normal noise); "
        "when given it sets noise_type (and noise_std).", metavar="NAME|X"))
    noise_type: str = field(default="normal", metadata=_help("Exploration noise: normal, ornstein-uhlenbeck or none (RL Zoo)."))
    noise_std: float = field(default=0.1, metadata=_help("Std of the exploration noise, in the action range scaled to [-1, 1]."))
    n_step: int = field(default=1, metadata=_help("Steps per multi-step return (the target bootstraps with γ^n; an episode end inside the n steps cuts it short)."))
    net_arch: tuple[int, ...] = field(default=(400, 300), metadata=_help("Hidden layer widths of every network."))
    torch_init: bool = field(default=True, metadata=_help("Initialise layers as PyTorch / SB3 do (U(±1/sqrt(fan_in)))."))
    num_envs: int = field(default=1, metadata=_help("Parallel environments per seed."))
    prioritized: bool = field(default=False, metadata=_help("Use proportional prioritized replay (TD errors of the first critic)."))
    prioritized_alpha: float = field(default=0.6, metadata=_help("Prioritized replay exponent α (0 = uniform)."))
    prioritized_beta0: float = field(default=0.4, metadata=_help("Initial importance-weight exponent β, annealed to 1 over the run."))
    prioritized_eps: float = field(default=1e-6, metadata=_help("Added to |TD error| so no priority is zero."))

    def __post_init__(self) -> None:
        check_off_policy(self)
        check_prioritized(self)
        if self.action_noise is not None:
            kind, std = parse_action_noise(self.action_noise)
            object.__setattr__(self, "noise_type", kind)
            if std is not None:
                object.__setattr__(self, "noise_std", std)
            object.__setattr__(self, "action_noise", None)  # resolved into noise_type / noise_std
        check_choice("noise_type", self.noise_type, NOISE_TYPES)
        check_range("noise_std", self.noise_std, 0)
        check_range("n_step", self.n_step, 1, integer=True)
        object.__setattr__(self, "net_arch", check_net_arch(self.net_arch))
        check_bool("torch_init", self.torch_init)
        check_range("num_envs", self.num_envs, 1, integer=True)
        if self.num_envs > self.buffer_size:
            raise QLearnError(f"buffer_size must be at least num_envs ({self.num_envs}), got {self.buffer_size}.")


class ActorState(NamedTuple):
    noise: jax.Array  # the OU process per env, (num_envs, *action shape); zeros for other noise
    # the last n_step transitions per env, actions normalised ((n_step, num_envs, ...),
    # ``qlearn.replay.nstep``); None when n_step == 1
    window: Any = None


def make_actor(config: ContinuousConfig, spec: EnvSpec, algo: str, policy) -> Actor:
    """The actor step of a continuous agent acting with ``policy(params, obs) -> u ∈ [-1, 1]``."""
    low, high = box_bounds(spec, algo)
    shape = (config.num_envs,) + spec.action_shape
    std, n = config.noise_std, config.n_step

    def init(key):
        window = None
        if n > 1:
            obs = jnp.zeros((config.num_envs,) + spec.obs_shape, spec.obs_dtype)
            flags = jnp.zeros((config.num_envs,), bool)
            example = Transition(obs, jnp.zeros(shape, jnp.float32), jnp.zeros((config.num_envs,)), flags, flags, obs)
            window = nstep.init(example, n, config.num_envs)
        return ActorState(jnp.zeros(shape, jnp.float32), window)

    def act(params, state: ActorState, obs, key, step):
        k_noise, k_random = jax.random.split(key)
        u = policy(params, obs)
        if config.learning_starts > 0:  # SB3: uniform random actions until learning starts
            random = jax.random.uniform(k_random, shape, jnp.float32, -1.0, 1.0)
            u = jnp.where(step * config.num_envs < config.learning_starts, random, u)
        noise = state.noise
        if config.noise_type == "normal":
            noise = std * jax.random.normal(k_noise, shape)
        elif config.noise_type == "ornstein-uhlenbeck":
            noise = noise - OU_THETA * noise * OU_DT + std * math.sqrt(OU_DT) * jax.random.normal(k_noise, shape)
        u = jnp.clip(u + noise, -1.0, 1.0)
        return to_env(u, low, high), state._replace(noise=noise if config.noise_type == "ornstein-uhlenbeck" else state.noise)

    def observe(state: ActorState, tr: Transition, step):
        """The replay item of this vector step: the transition itself, or with ``n_step`` > 1 the
        n-step transition that starts n − 1 steps back (from vector step n − 1 on)."""
        done = jnp.logical_or(tr.terminated, tr.truncated).reshape((-1,) + (1,) * len(spec.action_shape))
        noise = jnp.where(done, 0.0, state.noise)
        tr = tr._replace(action=from_env(tr.action, low, high), reward=tr.reward.astype(jnp.float32))
        if n == 1:
            discount = config.gamma * (1.0 - tr.terminated.astype(jnp.float32))
            return ActorState(noise), ReplayItem(tr.obs, tr.action, tr.reward, discount, tr.next_obs), True
        window = nstep.push(state.window, tr)
        ret, discount, boot = nstep.item(window, config.gamma)
        item = ReplayItem(window.obs[0], window.action[0], ret, discount, boot)
        return ActorState(noise, window), item, nstep.ready(step, n)

    return Actor(init, act, observe, lambda step: {"noise_std": jnp.float32(std)})


def replay_for(config: ContinuousConfig, spec: EnvSpec, total_steps: int):
    """The replay buffer (uniform or prioritized) of normalised-action items for ``spec``."""
    example = spec.example_obs()
    item = ReplayItem(example, jnp.zeros(spec.action_shape, jnp.float32), jnp.zeros(()), jnp.zeros(()), example)
    return make_replay(config, item, total_steps)


def train_schedule(config: ContinuousConfig):
    """``train_now(step)``: a round after every ``train_freq``-th vector step once more than
    ``learning_starts`` env steps are done (SB3's schedule) and, with ``n_step`` > 1, once the
    buffer holds items (from vector step n_step − 1 on). Conditions on ``step`` only, so the
    round stays a real branch under vmap over seeds."""

    def train_now(step):
        if config.gradient_steps == 0:
            return jnp.zeros((), bool)
        due = jnp.logical_and((step + 1) % config.train_freq == 0, (step + 1) * config.num_envs > config.learning_starts)
        return jnp.logical_and(due, nstep.ready(step, config.n_step)) if config.n_step > 1 else due

    return train_now


def action_values(q: Any, spec: EnvSpec, low: np.ndarray, high: np.ndarray):
    """``action_values(params, obs, actions)`` for a DeepAgent from a batched
    ``q(params, obs (N, ...), u (N, *action shape) normalised) -> (N,)``: Q at K env actions per
    observation, (B, ...), (B, K, *action shape) -> (B, K)."""

    def values(params, obs, actions):
        B, K = actions.shape[:2]
        flat_obs = jnp.repeat(obs, K, axis=0)
        u = from_env(actions.reshape((B * K,) + spec.action_shape), low, high)
        return q(params, flat_obs, u).reshape(B, K)

    return values


def stacked(batch: Any, weights: jax.Array) -> tuple[Any, jax.Array]:
    """A learner's minibatch as a stack of G minibatches: (B, ...) becomes (1, B, ...)."""
    if weights.ndim == 1:
        return jax.tree.map(lambda x: x[None], batch), weights[None]
    return batch, weights


__all__ = [
    "NOISE_TYPES", "ActorState", "ContinuousConfig", "action_values", "box_bounds", "from_env", "make_actor", "parse_action_noise",
    "replay_for", "stacked", "to_env", "train_schedule",
]
