"""What the options learners share (Sutton, Precup & Singh 1999): acting with options.

The agent chooses among options (``qlearn.options``) only at decision points — the start of an
episode and the step after its option terminated — by the exploration rule over the values
Q(s, ·) of the options available in s (its initiation set); in between, the executing option's
policy picks every primitive action. Termination is drawn on arrival: the option stops in s'
with probability β_o(s') (one extra uniform per step), and always when the episode ends.

One uniform samples the pair (option, action) from the joint distribution
P(o | s)·π_o(a | s), where P(o | s) is one-hot on the executing option between decisions, so
acting costs what it costs the flat learners. The option is the learner's carry (−1 at a
decision point); the options' arrays — initiation (S, O), policy (S, O, A), termination (S, O),
laid out by state so each step reads one row — are arguments of the compiled program (in
``hyper()``), so a different option set of the same shape compiles nothing.

``run.q`` is (seeds, S, O) with −inf where an option cannot start; ``run.greedy_choices()`` the
greedy option per state; ``run.greedy_policy()`` the greedy option's action in every state (the
greedy policy with interruption, §5 of the paper). The learned policy the shell evaluates is the
greedy option policy without interruption (each option run to its termination): exactly from the
option models (``greedy_values``) and by sampled episodes of it (``sample_greedy_returns``).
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
from qlearn.errors import QLearnError, unknown_name


@dataclass(frozen=True)
class OptionsConfig(TabularConfig):
    """The shared tabular hyperparameters, and which options the agent chooses among."""

    options: Any = field(default="hallway", metadata={"help": "The options: a named set built from the env (hallway) or an Options object."})
    primitives: bool = field(default=True, metadata={"help": "Also offer the primitive actions, as one-step options."})

    def __post_init__(self) -> None:
        super().__post_init__()
        from qlearn.options import NAMED, Options

        if isinstance(self.options, dict):  # the JSON form, from a checkpoint
            object.__setattr__(self, "options", Options.from_json(self.options))
        elif isinstance(self.options, str) and self.options not in NAMED:
            raise unknown_name("option set", self.options, NAMED)
        elif not isinstance(self.options, (str, Options)):
            raise QLearnError(f"options must be an option-set name ({', '.join(NAMED)}) or an Options, "
                              f"got {type(self.options).__name__}.")
        if not isinstance(self.primitives, bool):
            raise QLearnError(f"primitives must be true or false, got {self.primitives!r}.")
        if self.exploration == "ucb":
            raise QLearnError("exploration 'ucb' is not available to the options learners; use epsilon-greedy or softmax.")
        if isinstance(self.alpha, schedules.Polynomial):
            raise QLearnError(f"alpha {self.alpha} (per-visit) is not available to the options learners; give a number or a schedule of time.")

    def options_for(self, env: Any, mdp: Any):
        """The options the agent chooses among in ``env``: built (a named set), the primitives
        appended if asked, and checked against its MDP."""
        from qlearn.planning.options import with_primitives

        return with_primitives(self.options, env, self.primitives).check(mdp)

    def check_env(self, env: Any) -> None:
        """One sentence now if these options do not fit ``env`` (the CLI calls this before it
        writes any file)."""
        self.options_for(env, env.to_mdp())

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        if not isinstance(self.options, str):
            out["options"] = self.options.to_json()
        return out


class OptionLearner(TabularLearner):
    """Acting with options (module docstring); subclasses write ``update``."""

    config_cls = OptionsConfig
    values_in_hyper = True
    extra_uniforms = 1  # does the executing option terminate on arrival in s'?

    def __init__(self, config: OptionsConfig, problem) -> None:
        super().__init__(config, problem)
        if problem.mdp is None:
            raise QLearnError("the options learners need the env's MDP to check their options against.")
        self.options = config.options_for(problem.env if problem.env is not None else problem.mdp, problem.mdp)
        self.O = self.options.num_options

    @property
    def static_key(self) -> tuple:
        return (*super().static_key, self.O)

    def hyper(self) -> dict[str, Any]:
        opts = self.options
        return {
            **super().hyper(),
            "initiation": opts.initiation.T.copy(),  # (S, O)
            "policy": f32(np.transpose(opts.policy, (1, 0, 2))),  # (S, O, A)
            "termination": f32(opts.termination.T),  # (S, O)
        }

    def init_tables(self, hyper) -> dict:
        return {"q": jnp.full((self.rows, self.O), hyper["q_init"], jnp.float32)}

    def init_carry(self) -> Any:
        return {"option": jnp.int32(-1)}

    def policy(self, state: LearnerState, row, mask, hyper, clock):
        """P(o | s)·π_o(a | s) over (option, action) pairs, flattened to (O·A,)."""
        option = state.carry["option"]
        p_option = super().policy(state, row, hyper["initiation"][row], hyper, clock)
        p_option = jnp.where(option >= 0, jax.nn.one_hot(option, self.O, dtype=jnp.float32), p_option)
        return (p_option[:, None] * hyper["policy"][row]).reshape(-1)

    def choose(self, state: LearnerState, row, probs, u):
        j = ex.sample_from_probs(probs, u)
        option, action = j // self.A, j % self.A
        fresh = state.carry["option"] < 0
        carry = {**state.carry, "option": jnp.where(fresh, option, state.carry["option"])}
        return action, self.count_state(LearnerState(state.tables, self.start_option(carry, row, fresh)), row)

    def start_option(self, carry: dict, row, fresh) -> dict:
        """The carry when an option starts in ``row`` (``fresh``); SMDP-Q resets its sums here."""
        return carry

    def option_ends(self, state: LearnerState, step, hyper, draws):
        """Whether the executing option stops on arrival in s': with probability β_o(s'), and
        always when the episode ends."""
        beta = hyper["termination"][step.next_row][state.carry["option"]]
        return step.done | (draws.uniforms[0] < beta)

    def next_value(self, q, step, hyper):
        """max over the options available in s' of Q(s', o); 0 where none is (terminal s')."""
        avail = hyper["initiation"][step.next_row]
        return jnp.where(avail.any(), max_value(q[step.next_row], avail), 0.0)

    # --- what the shell reads ----------------------------------------------------------------
    def q_values(self, tables):
        q = np.asarray(tables["q"], np.float64)
        return np.where(self.options.initiation.T[None], q, -np.inf)

    def choice_mask(self, mdp) -> np.ndarray:
        return self.options.initiation.T

    def greedy_values(self, choices: np.ndarray, mdp, gamma: float, tables: dict | None = None) -> np.ndarray:
        """Exact value of choosing the greedy option at each decision point and running it to
        its termination (no interruption), from the option models (one linear solve per seed);
        over the MDP's time limit where it has one (by as many backups)."""
        from qlearn.planning.options import evaluate_option_policy, option_models

        if mdp.time_limit:
            return np.array([mdp.initial @ evaluate_option_policy(mdp, self.options, gamma, c, horizon=mdp.time_limit)
                             for c in choices])
        model = option_models(mdp, self.options, gamma)
        return np.array([mdp.initial @ evaluate_option_policy(mdp, self.options, gamma, c, model) for c in choices])

    def sample_greedy_returns(self, choices: np.ndarray, mdp, tables: dict, episodes: int, rng: np.random.Generator,
                              gamma: float = 1.0) -> np.ndarray:
        """Episodes of the policy :meth:`greedy_values` evaluates: at each decision point the
        greedy option ``choices[s]`` starts and runs (its policy picking the actions) until it
        terminates with β_o on arrival, or the episode ends; where no option can start, the
        episode stops (its value from there is 0, as in the exact evaluation)."""
        from qlearn.planning.sampling import sample_rows, simulate_with_memory

        opts = self.options
        live = ~mdp.terminal & opts.initiation.any(axis=0)  # (S,): decisions are taken here
        policy, beta = opts.policy, opts.termination  # (O, S, A), (O, S)

        def sample(c):
            def act(s, m, u):
                decide = m < 0
                m = np.where(decide, c[s], m)  # at a decision point the greedy option starts
                a = sample_rows(policy[m, s], u)
                return np.where(decide & ~live[s], -1, a), m

            def observe(s2, m, u):
                return np.where(u < beta[m, s2], -1, m)

            return simulate_with_memory(mdp, lambda s, u: np.full(len(s), -1), act, observe, episodes, rng, gamma)

        return np.stack([sample(np.asarray(c, np.int64)) for c in choices])

    def actions_of(self, choices: np.ndarray) -> np.ndarray:
        greedy = np.argmax(self.options.policy, axis=2)  # (O, S): each option's (most likely) action
        return greedy[choices, np.arange(self.S)]
