"""Hierarchical Q-learning with goals, tabular h-DQN (Kulkarni, Narasimhan, Saeedi & Tenenbaum 2016).

"Hierarchical Deep Reinforcement Learning: Integrating Temporal Abstraction and Intrinsic
Motivation", NeurIPS 2016, Algorithm 1, with tables in place of the two networks. Two
Q-learners share the agent:

- the **meta-controller** Q₂(o, g) chooses a goal g (an observation to reach) in observation o,
  ε₂-greedily, and learns from the extrinsic reward F = f₁ + … + f_N collected while the goal
  lasted (N steps, until it is reached or the episode ends), one step of *its* time per goal:
  Q₂(o₀, g) ← Q₂(o₀, g) + α [F + γ max_g' Q₂(o_N, g') − Q₂(o₀, g)]  (no bootstrap at termination);
- the **controller** Q₁(o, g, a) acts toward the goal, ε₁,g-greedily, and learns every step from
  the intrinsic reward r = 1 on reaching g (0 otherwise), the goal's end being its terminal:
  Q₁(o, g, a) ← Q₁(o, g, a) + α [r + γ (1 − reached) max_a' Q₁(o', g, a') − Q₁(o, g, a)].

Exploration as in the paper: ε₂ is a schedule of time (default annealed from 1 to 0.1), and
each goal's controller ε₁,g is annealed by that goal's success: linearly from 1 to
``controller_epsilon`` over the goal's first ``controller_anneal`` attempts, and
``controller_epsilon`` at once while the goal's success rate (a running mean over about
``success_window`` attempts) is above ``success_threshold``.

Observations: the agent sees ``env.observations[s]`` where the env has it (``hdqn-chain``: the
position, not the visited-s6 bit), else the state; the goals are the observations.

On the engine: the carry is the current goal (−1 at a decision point), the observation it
started in and F so far; the tables are Q₂ ``meta`` (O, G), Q₁ ``controller`` (O, G, A), and per
goal its attempts and running success rate. One uniform samples (goal, action) from
P(g | o)·π(a | o, g), P one-hot on the current goal between decisions, so acting costs one random
number as for every learner. ``run.q`` is (seeds, S, A): Q₁ under the meta-controller's greedy
goal in each state; the exact value reported (``run.evaluate(exact=True)``) is the hierarchical
greedy policy's, on (state, goal) pairs (``qlearn.planning.goals``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.tabular.base import LearnerState, TabularConfig, TabularLearner, f32
from qlearn.core import exploration as ex
from qlearn.core import schedules
from qlearn.core.td import max_value
from qlearn.errors import QLearnError, check_range


@dataclass(frozen=True)
class HQConfig(TabularConfig):
    """The shared tabular hyperparameters (``epsilon`` is the meta-controller's ε₂), and the
    controller's success-driven exploration."""

    epsilon: Any = field(default="linear:1,0.1,0.5", metadata={"help": "The meta-controller's ε₂ in [0, 1]: a number or a schedule of time (default: 1 to 0.1 over the first half of the budget)."})
    controller_epsilon: float = field(default=0.1, metadata={"help": "The controller's ε₁,g once goal g is mastered, and the end of its anneal, in [0, 1]."})
    controller_anneal: int = field(default=1000, metadata={"help": "Attempts of a goal over which its controller ε₁,g falls linearly from 1 to controller_epsilon (≥ 1)."})
    success_threshold: float = field(default=0.9, metadata={"help": "Success rate of a goal above which its controller ε₁,g is controller_epsilon, in [0, 1]."})
    success_window: int = field(default=100, metadata={"help": "Attempts the running success rate of a goal averages over (its step is 1/window, ≥ 1)."})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.exploration != "epsilon-greedy":
            raise QLearnError(f"exploration must be 'epsilon-greedy' for h-q (its two levels explore "
                              f"ε-greedily, as in the paper), got {self.exploration!r}.")
        if isinstance(self.alpha, schedules.Polynomial):
            raise QLearnError(f"alpha {self.alpha} (per-visit) is not available to h-q; give a number or a schedule of time.")
        if isinstance(self.epsilon, schedules.Polynomial):
            raise QLearnError(f"epsilon {self.epsilon} (per-state-visit) is not available to h-q; "
                              "give a number or a schedule of time.")
        object.__setattr__(self, "controller_epsilon", check_range("controller_epsilon", self.controller_epsilon, 0.0, 1.0))
        object.__setattr__(self, "controller_anneal",
                           int(check_range("controller_anneal", self.controller_anneal, 1, None, integer=True)))
        object.__setattr__(self, "success_threshold", check_range("success_threshold", self.success_threshold, 0.0, 1.0))
        object.__setattr__(self, "success_window",
                           int(check_range("success_window", self.success_window, 1, None, integer=True)))


def observations_of(env: Any, num_states: int) -> np.ndarray:
    """(S,) what the agent sees in each state: ``env.observations`` where the env has it, else
    the state itself; one sentence if it is not S observations numbered from 0."""
    obs = getattr(env, "observations", None)
    if obs is None:
        return np.arange(num_states)
    obs = np.asarray(obs)
    if obs.shape != (num_states,) or obs.dtype.kind not in "iu" or obs.min() < 0:
        raise QLearnError(f"env.observations must be {num_states} non-negative integers (one per state), "
                          f"got an array of shape {obs.shape} and dtype {obs.dtype}.")
    return obs.astype(np.int32)


class HQ(TabularLearner):
    config_cls = HQConfig
    values_in_hyper = True

    def __init__(self, config: HQConfig, problem) -> None:
        super().__init__(config, problem)
        self.obs = observations_of(problem.env, self.S)
        self.O = int(self.obs.max()) + 1
        self.G = self.O  # the goals: every observation

    @property
    def static_key(self) -> tuple:
        return (*super().static_key, self.O)

    def hyper(self) -> dict[str, Any]:
        c = self.config
        return {**super().hyper(), "obs": self.obs, "controller_epsilon": f32(c.controller_epsilon),
                "controller_anneal": f32(c.controller_anneal), "success_threshold": f32(c.success_threshold),
                "success_rate_step": f32(1.0 / c.success_window)}

    def init_tables(self, hyper) -> dict:
        q0 = hyper["q_init"]
        return {"meta": jnp.full((self.O, self.G), q0, jnp.float32),  # Q₂(o, g)
                "controller": jnp.full((self.O, self.G, self.A), q0, jnp.float32),  # Q₁(o, g, a)
                "attempts": jnp.zeros((self.G,), jnp.int32),  # goals chosen and ended
                "success": jnp.zeros((self.G,), jnp.float32)}  # running success rate per goal

    def init_carry(self) -> Any:
        return {"goal": jnp.int32(-1), "start": jnp.int32(0), "extrinsic": jnp.float32(0.0)}

    # --- acting -----------------------------------------------------------------------------
    def controller_epsilons(self, tables, hyper):
        """(G,) ε₁,g: annealed by each goal's attempts, the floor once its success rate is high."""
        return ex.success_annealed_epsilon(tables["attempts"], tables["success"], hyper["controller_epsilon"],
                                           hyper["controller_anneal"], hyper["success_threshold"])

    def policy(self, state, row, mask, hyper, clock):
        """P(g | o)·π(a | o, g) over (goal, action) pairs, flattened to (G·A,)."""
        tables, goal = state.tables, state.carry["goal"]
        o = hyper["obs"][row]
        p_goal = ex.epsilon_greedy_probs(tables["meta"][o], jnp.ones((self.G,), bool),
                                         self.config.epsilon.at(hyper["epsilon"], clock.time))
        p_goal = jnp.where(goal >= 0, jax.nn.one_hot(goal, self.G, dtype=jnp.float32), p_goal)
        eps = self.controller_epsilons(tables, hyper)
        p_action = ex.epsilon_greedy_probs(tables["controller"][o], jnp.broadcast_to(mask, (self.G, self.A)), eps)
        return (p_goal[:, None] * p_action).reshape(-1)

    def choose(self, state, row, probs, u):
        j = ex.sample_from_probs(probs, u)
        goal, action = j // self.A, j % self.A
        carry = state.carry
        fresh = carry["goal"] < 0
        o = jnp.asarray(self.obs)[row]
        carry = {"goal": jnp.where(fresh, goal, carry["goal"]), "start": jnp.where(fresh, o, carry["start"]),
                 "extrinsic": jnp.where(fresh, 0.0, carry["extrinsic"])}
        return action, LearnerState(state.tables, carry)

    # --- learning ---------------------------------------------------------------------------
    def update(self, state, step, hyper, clock, draws):
        tables, carry = dict(state.tables), state.carry
        alpha = self.step_size(hyper, 1, clock)
        obs = hyper["obs"]
        o, o2, goal = obs[step.row], obs[step.next_row], carry["goal"]
        reached = o2 == goal
        # Controller: intrinsic reward 1 on reaching the goal, which ends its episode.
        q1 = tables["controller"]
        intrinsic = reached.astype(jnp.float32)
        go_on = ~reached & (step.discount > 0)  # neither reached nor terminated
        target1 = intrinsic + jnp.where(go_on, step.discount * max_value(q1[o2, goal], step.next_mask), 0.0)
        tables["controller"] = q1.at[o, goal, step.action].add(alpha * (target1 - q1[o, goal, step.action]))
        # Meta-controller: the extrinsic reward of the whole goal, one γ per goal.
        extrinsic = carry["extrinsic"] + step.reward
        ends = reached | step.done
        q2 = tables["meta"]
        start = carry["start"]
        target2 = extrinsic + step.discount * jnp.max(q2[o2])  # discount 0 once terminated
        tables["meta"] = q2.at[start, goal].add(jnp.where(ends, alpha * (target2 - q2[start, goal]), 0.0))
        # The goal's success statistics, which drive its controller's ε.
        tables["attempts"] = tables["attempts"].at[goal].add(ends.astype(jnp.int32))
        rate = tables["success"]
        tables["success"] = rate.at[goal].add(jnp.where(ends, hyper["success_rate_step"] * (intrinsic - rate[goal]), 0.0))
        carry = {"goal": jnp.where(ends, -1, goal), "start": start, "extrinsic": jnp.where(ends, 0.0, extrinsic)}
        return LearnerState(tables, carry)

    # --- what the shell reads ---------------------------------------------------------------
    def q_values(self, tables):
        """(seeds, S, A): Q₁(o(s), g*, ·) under the meta-controller's greedy goal g* (lowest index)."""
        meta = np.asarray(tables["meta"], np.float64)  # (seeds, O, G)
        ctrl = np.asarray(tables["controller"], np.float64)  # (seeds, O, G, A)
        goal = np.argmax(meta, axis=2)  # (seeds, O)
        seeds = np.arange(meta.shape[0])[:, None]
        q_obs = ctrl[seeds, np.arange(self.O)[None, :], goal]  # (seeds, O, A)
        return q_obs[:, self.obs]

    def greedy_values(self, choices, mdp, gamma, tables=None):
        """Exact value of each seed's hierarchical greedy policy (goals and actions greedy, ties
        split evenly as when acting), from the Markov chain over (state, goal)."""
        from qlearn.planning.goals import goal_greedy_value

        if tables is None:
            raise QLearnError("h-q's exact value needs its tables (a run with its trainer).")
        meta, ctrl = np.asarray(tables["meta"], np.float64), np.asarray(tables["controller"], np.float64)
        return np.array([goal_greedy_value(mdp, self.obs, meta[k], ctrl[k], gamma) for k in range(len(meta))])

    def sample_greedy_returns(self, choices, mdp, tables, episodes, rng, gamma=1.0):
        """Episodes of the policy :meth:`greedy_values` evaluates: the meta-controller's greedy
        goal, kept until an observation equals it (then the next greedy goal there), and the
        controller's greedy action toward it, greedy ties split evenly at both levels."""
        from qlearn.planning.goals import _greedy_probs
        from qlearn.planning.sampling import sample_rows, simulate_with_memory

        meta, ctrl = np.asarray(tables["meta"], np.float64), np.asarray(tables["controller"], np.float64)
        S, A, obs = self.S, self.A, self.obs
        mask = np.broadcast_to(mdp.action_mask[:, None, :], (S, self.G, A))

        def sample(meta, ctrl):
            goal_probs = _greedy_probs(meta)[obs]  # (S, G)
            pi = _greedy_probs(ctrl[obs], mask)  # (S, G, A)

            def start(s, u):
                return sample_rows(goal_probs[s], u)

            def act(s, g, u):
                return sample_rows(pi[s, g], u), g

            def observe(s2, g, u):  # the goal reached: the meta-controller chooses again
                return np.where(obs[s2] == g, sample_rows(goal_probs[s2], u), g)

            return simulate_with_memory(mdp, start, act, observe, episodes, rng, gamma)

        return np.stack([sample(meta[k], ctrl[k]) for k in range(len(meta))])
