"""Exact option models and SMDP value iteration (Sutton, Precup & Singh 1999, §3–4).

The model of option o (Markov, as in ``qlearn.options``) is its multi-time discounted reward and
discounted transition:

    R(s, o)     = E[r₁ + γ r₂ + … + γ^(k−1) r_k],    P(s' | s, o) = Σ_k γ^k Pr(o ends in s' after k steps),

which satisfy, with M_o(s, s') = Σ_a π_o(a|s) p(s'|s, a)·(1 − terminates) and D = diag(1 − β_o),

    R_o = r_o + γ M_o D R_o,          P_o = γ M_o diag(β_o) + γ M_o D P_o,

so each is one linear solve with the matrix I − γ M_o D. A transition that ends the episode
contributes its reward and no mass to P (the value after it is 0). A primitive action's model is
r(s, a) and γ p(·|s, a)·(1 − terminates), the MDP's own.

SMDP value iteration over the options available in each state (its initiation set):

    Q(s, o) = R(s, o) + Σ_s' P(s' | s, o) V(s'),     V(s) = max over o with s ∈ I_o of Q(s, o),

with Q = −inf for unavailable options and 0 in terminal states, as for ``value_iteration``,
and 0 in states where no option can start (unreachable ones, such as a grid's walls).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from qlearn.errors import QLearnError, check_range
from qlearn.planning._common import as_mdp, check_gamma
from qlearn.planning.value_iteration import Solution, _tables


class OptionModel(NamedTuple):
    reward: np.ndarray  # (O, S): R(s, o)
    transition: np.ndarray  # (O, S, S): discounted P(s' | s, o)


@dataclass(frozen=True, eq=False)
class OptionSolution(Solution):
    """A :class:`Solution` over options: ``q`` (S, O), ``policy`` (S,) the best option per state;
    ``options`` the Options solved over and ``model`` their :class:`OptionModel`."""

    options: Any = None
    model: OptionModel | None = None


def option_models(env_or_mdp: Any, options: Any, gamma: float) -> OptionModel:
    """R(s, o) and discounted P(s' | s, o) of every option, exactly (module docstring)."""
    mdp = as_mdp(env_or_mdp)
    options = _options(options, env_or_mdp, mdp, cover=False)
    gamma = check_gamma(gamma)
    r, C = _tables(mdp)  # terminal rows zeroed: no decision, no reward, no continuation there
    S, A = r.shape
    C = C.reshape(S, A, S)
    O = options.num_options
    R, P = np.zeros((O, S)), np.zeros((O, S, S))
    eye = np.eye(S)
    for o in range(O):
        pi = options.policy[o]
        M = np.einsum("sa,sap->sp", pi, C)
        beta = options.termination[o]
        lhs = eye - gamma * M * (1.0 - beta)[None, :]
        rhs = np.column_stack([(pi * r).sum(axis=1), gamma * M * beta[None, :]])
        try:
            sol = np.linalg.solve(lhs, rhs)
        except np.linalg.LinAlgError:
            raise QLearnError(
                f"option '{options.names[o]}' has no finite model at gamma={gamma:g}: it can run forever "
                "without discounting; use gamma < 1."
            ) from None
        R[o], P[o] = sol[:, 0], sol[:, 1:]
    return OptionModel(R, P)


def smdp_value_iteration(env_or_mdp: Any, options: Any, gamma: float, tol: float = 1e-10,
                         max_iterations: int = 100_000) -> OptionSolution:
    """Optimal option values Q*(s, o) over ``options`` by value iteration on their models."""
    mdp = as_mdp(env_or_mdp)
    options = _options(options, env_or_mdp, mdp)
    tol = check_range("tol", tol, 0.0, None, low_open=True)
    max_iterations = int(check_range("max_iterations", max_iterations, 1, None, integer=True))
    model = option_models(mdp, options, gamma)
    avail = options.initiation.T  # (S, O)
    R, P = model.reward.T, np.transpose(model.transition, (1, 0, 2))  # (S, O), (S, O, S)
    V = np.zeros(mdp.num_states)
    none = ~avail.any(axis=1)

    def backup(V: np.ndarray) -> np.ndarray:
        Q = np.where(avail, R + P @ V, -np.inf)
        Q[mdp.terminal | none] = 0.0  # no decision there: value 0 (unreachable states such as walls)
        return Q

    for it in range(1, max_iterations + 1):
        Q = backup(V)
        Vn = Q.max(axis=1)
        delta = float(np.max(np.abs(Vn - V)))
        V = Vn
        if delta <= tol:
            break
    else:
        raise QLearnError(
            f"SMDP value iteration on '{mdp.name}' did not converge within max_iterations={max_iterations}; "
            "raise max_iterations or lower gamma."
        )
    Q = backup(V)
    return OptionSolution(q=Q, v=V, policy=np.argmax(Q, axis=1).astype(np.int64), value=float(mdp.initial @ V),
                          gamma=float(gamma), horizon=None, iterations=it, options=options, model=model)


def evaluate_option_policy(env_or_mdp: Any, options: Any, gamma: float, policy: Any,
                           model: OptionModel | None = None, horizon: int | None = None) -> np.ndarray:
    """V(s) of choosing option ``policy[s]`` in every state and running it to termination
    (V = R_μ + P_μ V, one linear solve); 0 in terminal states and where no option can start.
    ``model``: these options' :func:`option_models` at ``gamma``, if already computed.
    ``horizon``: the value over that many primitive steps instead (the episode cut there, as by
    a time limit, even inside an option), by as many backups of the pair (state, executing option)."""
    mdp = as_mdp(env_or_mdp)
    options = _options(options, env_or_mdp, mdp)
    gamma = check_gamma(gamma)
    mu = np.asarray(policy, dtype=np.int64)
    S = mdp.num_states
    if mu.shape != (S,) or np.any(mu < 0) or np.any(mu >= options.num_options):
        raise QLearnError(f"option policy must give one option in [0, {options.num_options}) per state ({S}).")
    live = ~mdp.terminal & options.initiation.any(axis=0)  # decisions are taken here (0 elsewhere)
    if np.any(~options.initiation[mu, np.arange(S)] & live):
        s = int(np.flatnonzero(~options.initiation[mu, np.arange(S)] & live)[0])
        raise QLearnError(f"option policy picks option '{options.names[mu[s]]}' in state {s}, outside its initiation set.")
    if horizon is not None:
        return _option_policy_over(mdp, options, gamma, mu, live, int(check_range("horizon", horizon, 1, None,
                                                                                   integer=True)))
    if model is None:
        model = option_models(mdp, options, gamma)
    R = np.where(live, model.reward[mu, np.arange(S)], 0.0)
    P = np.where(live[:, None], model.transition[mu, np.arange(S)], 0.0)
    try:
        return np.linalg.solve(np.eye(S) - P, R)
    except np.linalg.LinAlgError:
        raise QLearnError(
            f"this option policy can run forever (from some state) without ending the episode, so its value at "
            f"gamma={gamma:g} is undefined; use gamma < 1 or an env with a time limit."
        ) from None


def _option_policy_over(mdp, options, gamma: float, mu: np.ndarray, live: np.ndarray, horizon: int) -> np.ndarray:
    """V(s) over ``horizon`` steps of the option policy ``mu``: with W_k(o, s) the value of
    executing o in s with k steps left, W_k = r_o + γ M_o [(1 − β_o) W_(k−1)(o, ·) + β_o V_(k−1)]
    and V_k(s) = W_k(μ(s), s) where a decision is taken (0 elsewhere)."""
    r, C = _tables(mdp)
    S, A = r.shape
    C = C.reshape(S, A, S)
    pi, beta = options.policy, options.termination  # (O, S, A), (O, S)
    M = np.einsum("osa,sap->osp", pi, C)
    r_pi = (pi * r[None]).sum(axis=2)  # (O, S)
    states = np.arange(S)
    W = np.zeros(r_pi.shape)
    V = np.zeros(S)
    for _ in range(horizon):
        arrive = (1.0 - beta) * W + beta * V[None, :]  # the value on arrival in s', by option
        W = r_pi + gamma * np.matmul(M, arrive[:, :, None])[:, :, 0]
        V = np.where(live, W[mu, states], 0.0)
    return V


def end_states(env_or_mdp: Any, options: Any) -> np.ndarray:
    """(O, S, S): the probability that option o, started in s, ends in s' — by β or by the end of
    the episode (undiscounted; every checked option ends with probability 1). With
    B_end(s, s') = Σ_a π(a|s) p(s'|s, a)·(terminates + (1 − terminates) β(s')) and B_run the rest,
    E = B_end + B_run E."""
    mdp = as_mdp(env_or_mdp)
    options = _options(options, env_or_mdp, mdp, cover=False)
    P, T = mdp.transitions, mdp.terminates.astype(float)
    S = mdp.num_states
    out = np.zeros((options.num_options, S, S))
    for o in range(options.num_options):
        pi, beta = options.policy[o], options.termination[o]
        end = np.einsum("sa,sap->sp", pi, P * (T + (1.0 - T) * beta[None, None, :]))
        run = np.einsum("sa,sap->sp", pi, P * (1.0 - T) * (1.0 - beta)[None, None, :])
        out[o] = np.linalg.solve(np.eye(S) - run, end)
    return out


def with_primitives(options: Any, env: Any, primitives: bool) -> Any:
    """``options`` (a name, an Options or its JSON form) resolved against ``env``, with the
    primitive actions appended when ``primitives`` is true."""
    from qlearn.options import primitive_options, resolve

    resolved = resolve(options, env)
    return resolved + primitive_options(env) if primitives else resolved


def _options(options: Any, env: Any, mdp, cover: bool = True):
    from qlearn.options import resolve

    return resolve(options, env).check(mdp, cover=cover)
