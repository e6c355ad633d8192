"""Temporal-difference targets for the tabular learners (unbatched, broadcast over leading axes).

Names follow rlax: ``r_t`` the reward of the transition, ``discount_t`` = γ·(1 − terminated_t),
``q_t`` the action values of the next state, ``mask_t`` its allowed actions.
"""

from __future__ import annotations

import jax.numpy as jnp

from qlearn.core.exploration import NEG_INF, greedy_ties, sample_from_probs, uniform_over


def max_value(q_t, mask_t):
    return jnp.max(jnp.where(mask_t, q_t, NEG_INF), axis=-1)


def q_learning_target(r_t, discount_t, q_t, mask_t):
    """Watkins (1989): r + γ max_a' Q(s', a')."""
    return r_t + discount_t * jnp.where(discount_t > 0, max_value(q_t, mask_t), 0.0)


def double_q_target(r_t, discount_t, q_select_t, q_eval_t, mask_t, u_tie=None):
    """van Hasselt (2010): r + γ Q_B(s', argmax_a Q_A(s', a)).

    Ties in the argmax are broken by the uniform ``u_tie`` (uniformly at random among them);
    without it, toward the lowest index.
    """
    if u_tie is None:
        a_star = jnp.argmax(jnp.where(mask_t, q_select_t, NEG_INF), axis=-1)
    else:
        a_star = sample_from_probs(uniform_over(greedy_ties(q_select_t, mask_t)), u_tie)
    v = jnp.take_along_axis(q_eval_t, a_star[..., None], axis=-1)[..., 0]
    return r_t + discount_t * v


def sarsa_target(r_t, discount_t, q_t, a_t):
    """Rummery & Niranjan (1994): r + γ Q(s', a') with a' the action actually taken next."""
    v = jnp.take_along_axis(q_t, a_t[..., None], axis=-1)[..., 0]
    return r_t + discount_t * v


def expected_sarsa_target(r_t, discount_t, q_t, probs_t):
    """van Seijen et al. (2009): r + γ Σ_a' π(a'|s') Q(s', a')."""
    v = jnp.sum(jnp.where(probs_t > 0, probs_t * q_t, 0.0), axis=-1)
    return r_t + discount_t * v
