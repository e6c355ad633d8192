"""``lqr``: a point mass reaching a target, the linear–quadratic regulator, in JAX for the
continuous-action agents (NAF, DDPG, TD3), with its exact solution (``ql.solve(env)``).

``dims`` (1 or 2) double integrators: the state is (position p, velocity v) ∈ R^(2·dims), the
action a force u ∈ [−``action_bound``, ``action_bound``]^dims, and each step of ``dt`` moves
p' = p + dt·v + ½dt²·u, v' = v + dt·u exactly (A, B below). The reward is minus the cost
``q_pos``·|p|² + ``q_vel``·|v|² + ``r``·|u|² of the state and action; γ 0.99. Episodes start at
rest at a position drawn uniformly from [−1, 1]^dims and are truncated (they bootstrap) after
``max_steps`` (200) steps, so the infinite-horizon discounted problem is the one learned. A wall
at |p| = ``wall`` (10) stops the mass (its velocity along that axis becomes 0): the optimal
policy from the start region never comes near it (its positions stay within [−1, 1]), so the
Riccati solution is the optimum there, and the wall keeps an untrained agent's episodes bounded
(without it NAF's first episodes push the mass to costs of 10⁶ and its training diverges).

``ql.solve(env)`` returns the discounted Riccati solution (``qlearn.planning.lqr``): the gain K
(u* = −Kx), the quadratic V*(x) = −x'Px, and NAF's form of Q*. At the defaults the optimal
force along the optimal paths from the start region is at most 2.65 in size (at the start, from
a corner), inside ``action_bound`` 5, so the bound does not bind where the agents are compared.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from flax import struct

from qlearn.envs.jax_target import Box
from qlearn.errors import check_range


class LQRState(NamedTuple):
    x: jax.Array  # (2·dims,): positions, then velocities
    t: jax.Array  # int32 steps in this episode


@struct.dataclass
class LQRParams:
    max_steps_in_episode: int = struct.field(pytree_node=False, default=200)


class LQRJax:
    """See the module docstring."""

    def __init__(self, dims: int = 1, dt: float = 0.1, q_pos: float = 1.0, q_vel: float = 0.1, r: float = 0.1,
                 action_bound: float = 5.0, gamma: float = 0.99, max_steps: int = 200, wall: float = 10.0) -> None:
        self.dims = int(check_range("dims", dims, 1, 2, integer=True))
        self.dt = float(check_range("dt", dt, 0.0, 1.0, low_open=True))
        # with no cost on the position there is no target to reach
        self.q_pos = float(check_range("q_pos", q_pos, 0.0, low_open=True))
        self.q_vel = float(check_range("q_vel", q_vel, 0.0))
        self.r = float(check_range("r", r, 0.0, None, low_open=True))
        self.action_bound = float(check_range("action_bound", action_bound, 0.0, None, low_open=True))
        self.gamma = float(check_range("gamma", gamma, 0.0, 1.0, low_open=True))
        self.max_steps = int(check_range("max_steps", max_steps, 1, None, integer=True))
        self.wall = float(check_range("wall", wall, 1.0, None))
        d, dt = self.dims, self.dt
        eye = np.eye(d)
        self.A = np.block([[eye, dt * eye], [np.zeros((d, d)), eye]])
        self.B = np.vstack([0.5 * dt ** 2 * eye, dt * eye])
        self.Q = np.diag([self.q_pos] * d + [self.q_vel] * d)
        self.R = self.r * eye

    @property
    def name(self) -> str:
        return "lqr"

    @property
    def default_params(self) -> LQRParams:
        return LQRParams(max_steps_in_episode=self.max_steps)

    def action_space(self, params: LQRParams | None = None) -> Box:
        return Box(-self.action_bound, self.action_bound, (self.dims,))

    def observation_space(self, params: LQRParams | None = None) -> Box:
        return Box(-np.inf, np.inf, (2 * self.dims,))

    def start_second_moment(self) -> np.ndarray:
        """E[x0 x0']: positions uniform on [−1, 1] (variance 1/3), velocities 0."""
        return np.diag([1.0 / 3.0] * self.dims + [0.0] * self.dims)

    def exact_solution(self, gamma: float | None = None):
        from qlearn.planning.lqr import solve_lqr

        return solve_lqr(self.A, self.B, self.Q, self.R, self.gamma if gamma is None else gamma,
                         self.start_second_moment())

    def reset(self, key: jax.Array, params: LQRParams | None = None):
        p = jax.random.uniform(key, (self.dims,), jnp.float32, -1.0, 1.0)
        x = jnp.concatenate([p, jnp.zeros((self.dims,), jnp.float32)])
        return x, LQRState(x, jnp.zeros((), jnp.int32))

    def step(self, key: jax.Array, state: LQRState, action: Any, params: LQRParams | None = None):
        params = params or self.default_params
        u = jnp.clip(jnp.asarray(action, jnp.float32).reshape(self.dims), -self.action_bound, self.action_bound)
        A, B = jnp.asarray(self.A, jnp.float32), jnp.asarray(self.B, jnp.float32)
        Q, R = jnp.asarray(self.Q, jnp.float32), jnp.asarray(self.R, jnp.float32)
        x = state.x
        reward = -(x @ Q @ x + u @ R @ u)
        nxt = A @ x + B @ u
        d = self.dims  # a wall at |p| = wall stops the mass (the optimal policy never goes near it)
        hit = jnp.abs(nxt[:d]) > self.wall
        nxt = jnp.concatenate([jnp.clip(nxt[:d], -self.wall, self.wall), jnp.where(hit, 0.0, nxt[d:])])
        t = state.t + 1
        truncated = t >= params.max_steps_in_episode
        obs0, reset_state = self.reset(key, params)
        out_state = jax.tree.map(lambda a, b: jnp.where(truncated, a, b), reset_state, LQRState(nxt, t))
        obs = jnp.where(truncated, obs0, nxt)
        terminated = jnp.zeros((), bool)
        info = {"terminated": terminated, "truncated": truncated, "final_observation": nxt}
        return obs, out_state, reward, terminated, truncated, info


def make_lqr(**kwargs: Any) -> tuple[LQRJax, LQRParams]:
    env = LQRJax(**kwargs)
    return env, env.default_params
