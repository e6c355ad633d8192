"""TD targets and losses for deep Q-learning, as small unbatched functions (rlax style).

Every function works on ONE transition (``_tm1`` = time t-1, ``_t`` = time t); callers ``vmap``
over the batch. Each formula has a hand-computed test in ``tests/deep/test_losses.py``.

- Q-learning target (Watkins 1989; DQN, Mnih et al. 2015): r + γ max_a Q_target(s', a).
- Double DQN (van Hasselt, Guez & Silver 2016): r + γ Q_target(s', argmax_a Q_online(s', a)).
- Dueling aggregation (Wang et al. 2016): Q = V + A - mean(A).
- n-step returns with episode ends inside the window (Sutton 1988; Hessel et al. 2018).
- C51 categorical projection (Bellemare, Dabney & Munos 2017).
- Prioritized-replay importance weights (Schaul et al. 2016).
- Q(λ) returns for PQN (Watkins 1989; Gallici et al. 2024).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def huber_loss(x: jax.Array, delta: float = 1.0) -> jax.Array:
    """Huber loss of a TD error: ½x² inside ``[-delta, delta]``, linear outside (torch's smooth L1)."""
    abs_x = jnp.abs(x)
    quadratic = jnp.minimum(abs_x, delta)
    return 0.5 * quadratic**2 + delta * (abs_x - quadratic)


def squared_loss(x: jax.Array) -> jax.Array:
    """½x²: the mean-squared-error loss of a TD error (gradient = x)."""
    return 0.5 * x**2


def q_learning_target(r_t: jax.Array, discount_t: jax.Array, q_t: jax.Array) -> jax.Array:
    """r_t + discount_t · max_a q_t[a]; ``discount_t`` is γ^n·(1 - terminated), 0 at a terminal."""
    return r_t + discount_t * jnp.max(q_t)


def double_q_target(
    r_t: jax.Array, discount_t: jax.Array, q_t_target: jax.Array, q_t_selector: jax.Array
) -> jax.Array:
    """Double DQN: evaluate with the target net the action the online net prefers at s_t."""
    return r_t + discount_t * q_t_target[jnp.argmax(q_t_selector)]


def dueling_aggregate(value: jax.Array, advantages: jax.Array) -> jax.Array:
    """Q(s, a) = V(s) + A(s, a) - mean_a A(s, a); ``advantages`` has actions on axis 0."""
    return value + advantages - jnp.mean(advantages, axis=0, keepdims=True)


def n_step_transition(
    rewards: jax.Array,
    terminated: jax.Array,
    truncated: jax.Array,
    next_obs: jax.Array,
    gamma: float,
) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Collapse a window of n consecutive one-step transitions into one n-step transition.

    ``rewards[k]``, ``terminated[k]``, ``truncated[k]``, ``next_obs[k]`` describe step t+k of one
    env (``next_obs[k]`` is the true next observation, before any autoreset). The return stops
    at the first step that ends the episode: a termination gives discount 0 (no bootstrap), a
    truncation (time limit) bootstraps from that step's true next observation.
    Returns ``(G, discount, bootstrap_obs)`` with G = Σ_{k<m} γ^k r_{t+k},
    discount = γ^m (1 - terminated_{t+m-1}) and bootstrap_obs = next_obs[m-1].
    """
    n = rewards.shape[0]
    done = jnp.logical_or(terminated, truncated)
    # alive[k]: step t+k still belongs to the episode that started the window.
    ended_before = jnp.concatenate([jnp.zeros((1,), bool), jnp.cumsum(done[:-1]) > 0])
    alive = jnp.logical_not(ended_before)
    powers = gamma ** jnp.arange(n, dtype=rewards.dtype)
    ret = jnp.sum(jnp.where(alive, powers * rewards, 0.0))
    m = jnp.sum(alive)  # steps used, 1..n
    last = m - 1
    discount = gamma ** m.astype(rewards.dtype) * (1.0 - terminated[last].astype(rewards.dtype))
    return ret, discount, next_obs[last]


def categorical_projection(
    support: jax.Array, r_t: jax.Array, discount_t: jax.Array, probs_t: jax.Array
) -> jax.Array:
    """C51: project the distribution of r + discount·Z (atoms ``support``, probabilities
    ``probs_t``) back onto the fixed ``support`` (evenly spaced in [v_min, v_max]).

    Each shifted atom, clipped to [v_min, v_max], splits its mass between the two grid atoms
    around it in proportion to closeness; an atom landing exactly on a grid point gives all its
    mass to that point (Bellemare et al. 2017, Algorithm 1).
    """
    v_min, v_max = support[0], support[-1]
    num_atoms = support.shape[0]
    delta_z = (v_max - v_min) / (num_atoms - 1)
    tz = jnp.clip(r_t + discount_t * support, v_min, v_max)
    # Weight of target atom j on grid point i: max(0, 1 - |tz_j - z_i| / Δz); exact on a grid hit.
    weights = jnp.clip(1.0 - jnp.abs(tz[None, :] - support[:, None]) / delta_z, 0.0, 1.0)
    return weights @ probs_t


def importance_weights(probabilities: jax.Array, size: jax.Array, beta: jax.Array) -> jax.Array:
    """Prioritized replay: w_i = (N·P(i))^-β normalised by the largest weight in the batch."""
    w = (size * probabilities) ** (-beta)
    return w / jnp.max(w)


def q_lambda_returns(
    r_t: jax.Array,
    discount_t: jax.Array,
    q_next_max_t: jax.Array,
    continues_t: jax.Array,
    lambda_: float,
) -> jax.Array:
    """Q(λ) returns over a rollout of T steps (time on axis 0), computed backwards.

    G_t = r_t + discount_t · [(1-λ)·max_a Q(s_{t+1}) + λ·G_{t+1}] while the episode goes on
    (``continues_t`` = 1: step t+1 of the rollout is the next step of the same episode);
    at an episode end (``continues_t`` = 0) or the rollout's last step G_t bootstraps fully:
    G_t = r_t + discount_t · max_a Q(s_{t+1}). ``discount_t`` is γ·(1 - terminated_t), so a
    truncation still bootstraps from its true next observation.
    """

    def backward(g_next, xs):
        r, disc, qn, cont = xs
        mixed = jnp.where(cont > 0, (1.0 - lambda_) * qn + lambda_ * g_next, qn)
        g = r + disc * mixed
        return g, g

    last = r_t[-1] + discount_t[-1] * q_next_max_t[-1]
    _, returns = jax.lax.scan(
        backward, last, (r_t[:-1], discount_t[:-1], q_next_max_t[:-1], continues_t[:-1]), reverse=True
    )
    return jnp.concatenate([returns, last[None]], axis=0)
