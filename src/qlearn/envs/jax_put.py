"""``american-put-jax``: the American put of ``american-put`` with the stock moving by geometric
Brownian motion, in JAX for the deep agents (DQN), priced against Longstaff & Schwartz's
least-squares Monte Carlo (``qlearn.planning.stopping.longstaff_schwartz_put``).

Under the risk-neutral measure the price moves ``steps`` times before ``maturity``:
S' = S·exp((r − σ²/2)Δt + σ√Δt·Z), Z ~ N(0, 1). The observation is (t/steps, S/strike); the
actions are 0 hold, 1 exercise. Exercising at step t pays e^(−r·t·Δt)·max(strike − S, 0) — the
payoff discounted to time 0 — and ends the episode; at maturity holding lets the put expire. With
rewards discounted to time 0 the env's γ is 1 (``gamma``), so an undiscounted return is a price
and ``run.evaluate()`` estimates the learned exercise policy's price (a lower bound on the
option's). The defaults are ``american-put``'s (Longstaff & Schwartz 2001, Table 1's first row).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from qlearn.envs.jax_target import Box
from qlearn.errors import check_range

HOLD, EXERCISE = 0, 1


class PutState(NamedTuple):
    price: jax.Array
    t: jax.Array  # int32 steps taken


@struct.dataclass
class PutParams:
    max_steps_in_episode: int = struct.field(pytree_node=False, default=51)


class AmericanPutJax:
    """See the module docstring."""

    gamma = 1.0  # rewards are discounted to time 0

    def __init__(self, s0: float = 36.0, strike: float = 40.0, rate: float = 0.06, vol: float = 0.2,
                 maturity: float = 1.0, steps: int = 50) -> None:
        self.s0, self.strike, self.vol, self.maturity = (
            float(check_range(name, value, 0.0, low_open=True))
            for name, value in (("s0", s0), ("strike", strike), ("vol", vol), ("maturity", maturity)))
        self.rate = float(check_range("rate", rate, 0.0, 1.0))
        self.steps = int(check_range("steps", steps, 1, 1000, integer=True))
        self.dt = self.maturity / self.steps

    @property
    def name(self) -> str:
        return "american-put-jax"

    @property
    def default_params(self) -> PutParams:
        return PutParams(max_steps_in_episode=self.steps + 1)

    def action_space(self, params: PutParams | None = None) -> Any:
        from gymnax.environments import spaces

        return spaces.Discrete(2)

    def observation_space(self, params: PutParams | None = None) -> Box:
        return Box(0.0, np.inf, (2,))

    def _obs(self, state: PutState) -> jax.Array:
        return jnp.stack([state.t.astype(jnp.float32) / self.steps, state.price / self.strike])

    def reset(self, key: jax.Array, params: PutParams | None = None):
        state = PutState(jnp.float32(self.s0), jnp.zeros((), jnp.int32))
        return self._obs(state), state

    def step(self, key: jax.Array, state: PutState, action: Any, params: PutParams | None = None):
        exercise = jnp.asarray(action) == EXERCISE
        payoff = jnp.maximum(self.strike - state.price, 0.0)
        discount = jnp.exp(-self.rate * self.dt * state.t.astype(jnp.float32))
        at_maturity = state.t >= self.steps
        reward = jnp.where(exercise, discount * payoff, 0.0)
        terminated = exercise | at_maturity
        z = jax.random.normal(key, ())
        drift = (self.rate - 0.5 * self.vol ** 2) * self.dt
        price = state.price * jnp.exp(drift + self.vol * jnp.sqrt(self.dt) * z)
        moved = PutState(price, state.t + 1)
        obs_moved = self._obs(moved)
        obs0, start = self.reset(key, params)
        next_state = jax.tree.map(lambda a, b: jnp.where(terminated, a, b), start, moved)
        obs = jnp.where(terminated, obs0, obs_moved)
        info = {"terminated": terminated, "truncated": jnp.zeros((), bool), "final_observation": obs_moved}
        return obs, next_state, reward.astype(jnp.float32), terminated, jnp.zeros((), bool), info


def make_put(**kwargs: Any) -> tuple[AmericanPutJax, PutParams]:
    env = AmericanPutJax(**kwargs)
    return env, env.default_params
