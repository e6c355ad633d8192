"""MAXQ-Q learning (Dietterich 2000, JAIR 13, Table 4) on a task hierarchy (``qlearn.hierarchy``).

The value of task i in state s decomposes as V(i, s) = max_a [V(a, s) + C(i, s, a)] over the
children a available in s, down to the primitives' V(a, s), the expected one-step reward. After
a primitive a in s with reward r:  V(a, s) ← (1 − α) V(a, s) + α r. When a child a of task i,
started in s_a, ends N steps later in s':  C(i, s_a, a) ← (1 − α) C(i, s_a, a) + α γ^N V(i, s')
(0 when task i itself ends in s' or the episode terminates there; a time-limit truncation
bootstraps). Tables are indexed by each task's state abstraction.

On the engine: the carry is the stack of active composite tasks (root at the bottom), the
child slot each has chosen, the state where that child started and the steps since. Acting
descends from the top of the stack to a primitive, each level choosing by the exploration rule
over Q(i, s, ·) = V(·, s) + C(i, s, ·); one uniform samples the whole path (inverse CDF, each
level rescaling the uniform within the bucket it fell in). The update pops every task that
ended in s' (a primitive always; a composite where T_i(s') holds; all of them when the episode
ends), updating each parent's completion on the way, so the stack's top is again a live
composite task. ``run.q`` is (seeds, S, A): for each primitive action the value of the best
path from the root that ends in it (−inf where none can), so its argmax is the hierarchically
greedy action (Dietterich §4.4's polling execution, ``run.greedy_policy()``). The learned
policy the shell evaluates, exactly (``run.evaluate(exact=True)``) and by sampled episodes
(``run.evaluate(episodes=N)``), is the recursively greedy one on the task stack, how the agent
acts (``qlearn.planning.hierarchy``); the polling policy can differ from it, and loop.

Pseudo-rewards (Dietterich §4.3 and Table 4; ``Task(pseudo_reward=...)``): a hierarchy with a
nonzero one keeps two completion tables. The private C̃(i, ·, ·) chooses task i's children,
Q̃(i, s, a) = V(a, s) + C̃(i, s, a), and learns with R̃_i: when a child a of i, started in s_a,
ends N steps later in s',  C̃(i, s_a, a) ← (1 − α) C̃ + α γ^N R̃_i(s') if i ends there (s' ∈ T_i),
else α γ^N [C̃(i, s', a*) + V(a*, s')] with a* = argmax Q̃(i, s', ·). The external C(i, ·, ·)
learns the same way without R̃, γ^N [C(i, s', a*) + V(a*, s')] with the same a*, and gives the
value task i passes up: V(i, s) = V(a*, s) + C(i, s, a*). With no nonzero pseudo-reward the
learner keeps C alone (C̃ would equal C).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax.numpy as jnp
import numpy as np

from qlearn.agents.tabular.base import LearnerState, TabularConfig, TabularLearner
from qlearn.core import exploration as ex
from qlearn.core import schedules
from qlearn.core.td import NEG_INF
from qlearn.errors import QLearnError


@dataclass(frozen=True)
class MaxQConfig(TabularConfig):
    """The shared tabular hyperparameters, and the task hierarchy."""

    hierarchy: Any = field(default="taxi", metadata={"help": "The task hierarchy: a named one built from the env (taxi) or a Hierarchy."})

    def __post_init__(self) -> None:
        super().__post_init__()
        from qlearn.hierarchy import NAMED, Hierarchy

        if isinstance(self.hierarchy, dict):  # read back from a checkpoint
            raise QLearnError(f"this run used the custom hierarchy '{self.hierarchy.get('custom')}', which a "
                              "checkpoint cannot rebuild; pass the Hierarchy object again (hierarchy=...).")
        if isinstance(self.hierarchy, str) and self.hierarchy not in NAMED:
            from qlearn.errors import unknown_name

            raise unknown_name("hierarchy", self.hierarchy, NAMED)
        if not isinstance(self.hierarchy, (str, Hierarchy)):
            raise QLearnError(f"hierarchy must be a name or a Hierarchy, got {type(self.hierarchy).__name__}.")
        if self.exploration == "ucb":
            raise QLearnError("exploration 'ucb' is not available to maxq-q; use epsilon-greedy or softmax.")
        if isinstance(self.alpha, schedules.Polynomial):
            raise QLearnError(f"alpha {self.alpha} (per-visit) is not available to maxq-q; give a number or a schedule of time.")
        for name in ("epsilon", "temperature"):
            if isinstance(getattr(self, name), schedules.Polynomial):
                raise QLearnError(f"{name} {getattr(self, name)} (per-state-visit) is not available to maxq-q; "
                                  "give a number or a schedule of time.")

    def check_env(self, env: Any) -> None:
        from qlearn.hierarchy import resolve

        resolve(self.hierarchy, env)

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        if not isinstance(self.hierarchy, str):  # a custom hierarchy is code: its name is kept
            out["hierarchy"] = {"custom": self.hierarchy.name}
        return out


class MaxQQ(TabularLearner):
    config_cls = MaxQConfig
    values_in_hyper = True

    def __init__(self, config: MaxQConfig, problem) -> None:
        super().__init__(config, problem)
        from qlearn.hierarchy import resolve

        self.hierarchy = resolve(config.hierarchy, problem.env if problem.env is not None else problem.mdp)
        if (self.hierarchy.S, self.hierarchy.A) != (self.S, self.A):
            raise QLearnError(f"the hierarchy is for {self.hierarchy.S} states and {self.hierarchy.A} actions; "
                              f"the env has {self.S} and {self.A}.")
        self.h = self.hierarchy.arrays()
        self.N, self.K = self.h.children.shape
        self.D = self.h.depth
        self.root = self.h.names.index(self.hierarchy.root)
        self.primitive = self.h.action >= 0
        self.pseudo = self.hierarchy.has_pseudo_rewards

    @property
    def static_key(self) -> tuple:
        return (*super().static_key, self.hierarchy.digest())

    def hyper(self) -> dict[str, Any]:
        out = {**super().hyper(), "child_mask": self.h.mask, "abstraction": self.h.abstraction.T.copy(),
               "terminal": self.hierarchy.terminal_array()}
        if self.pseudo:
            out["pseudo_reward"] = self.hierarchy.pseudo_reward_array()
        return out

    def init_tables(self, hyper) -> dict:
        q0 = hyper["q_init"]
        tables = {"v": jnp.full((self.N, self.S), q0, jnp.float32),  # primitives' V(a, abs) (composites unused)
                  "c": jnp.zeros((self.N, self.S, self.K), jnp.float32)}  # C(i, abs, slot)
        if self.pseudo:  # C̃(i, abs, slot): the private completion, with pseudo-rewards
            tables["c_tilde"] = jnp.zeros((self.N, self.S, self.K), jnp.float32)
        return tables

    def init_carry(self) -> Any:
        D = self.D
        return {"stack": jnp.full((D,), self.root, jnp.int32).at[1:].set(-1), "depth": jnp.int32(1),
                "slot": jnp.zeros((D,), jnp.int32), "start": jnp.zeros((D,), jnp.int32),
                "count": jnp.zeros((D,), jnp.int32)}

    # --- values at one state ----------------------------------------------------------------
    def _values(self, tables, s, hyper):
        """V(i, s) for every node and the choice values Q(i, s, k) = V(child_k, s) + C(i, s, k)
        for every composite (masked −inf), bottom-up over the topological order. With
        pseudo-rewards the choice values use C̃ and V(i, s) = V(a*, s) + C(i, s, a*), a* their argmax."""
        abs_s = hyper["abstraction"][s]  # (N,)
        mask = hyper["child_mask"][s]  # (N, K)
        v = [None] * self.N
        v_tilde = [jnp.float32(0.0)] * self.N  # Ṽ(i, s) = max Q̃(i, s, ·), with pseudo-rewards
        q_rows = [None] * self.N
        for i in range(self.N):  # children come first
            if self.primitive[i]:
                v[i] = tables["v"][i, abs_s[i]]
                continue
            kids = self.h.children[i]
            c_row = tables["c"][i, abs_s[i]]
            child_v = jnp.stack([v[int(k)] if k >= 0 else jnp.float32(0.0) for k in kids])
            if self.pseudo:
                q = jnp.where(mask[i], child_v + tables["c_tilde"][i, abs_s[i]], NEG_INF)
                best = jnp.argmax(q)
                v[i] = jnp.where(mask[i].any(), child_v[best] + c_row[best], 0.0)
                v_tilde[i] = jnp.where(mask[i].any(), q[best], 0.0)
            else:
                q = jnp.where(mask[i], child_v + c_row, NEG_INF)
                v[i] = jnp.where(mask[i].any(), jnp.max(q), 0.0)
            q_rows[i] = q
        zero = jnp.full((self.K,), NEG_INF, jnp.float32)
        return jnp.stack(v), jnp.stack([q if q is not None else zero for q in q_rows]), jnp.stack(v_tilde)

    # --- acting -----------------------------------------------------------------------------
    def policy(self, state, row, mask, hyper, clock):
        """(N, K): each composite task's distribution over its children in s (the descent in
        :meth:`choose` reads the rows of the tasks it passes through)."""
        _, q, _ = self._values(state.tables, row, hyper)
        child_mask = hyper["child_mask"][row]
        live = jnp.where(child_mask.any(axis=1, keepdims=True), child_mask, self.h.children >= 0)
        c = self.config
        if c.exploration == "softmax":
            return ex.softmax_probs(jnp.where(live, q, 0.0), live, c.temperature.at(hyper["temperature"], clock.time))
        return ex.epsilon_greedy_probs(jnp.where(live, q, 0.0), live, c.epsilon.at(hyper["epsilon"], clock.time))

    def choose(self, state, row, probs, u):
        carry = dict(state.carry)
        stack, depth = carry["stack"], carry["depth"]
        node = stack[depth - 1]
        children = jnp.asarray(self.h.children)
        primitive = jnp.asarray(self.primitive)
        reached = jnp.bool_(False)
        for _ in range(self.D):
            p = probs[node]
            cdf = jnp.cumsum(p)
            total = cdf[-1]
            k = jnp.minimum(jnp.sum((cdf <= u * total).astype(jnp.int32)), self.K - 1)
            lo = cdf[k] - p[k]
            u_next = jnp.clip((u * total - lo) / jnp.maximum(p[k], 1e-30), 0.0, 1.0 - 2.0**-24)
            child = children[node, k]
            level = depth - 1
            take = ~reached
            carry["slot"] = jnp.where(take, carry["slot"].at[level].set(k), carry["slot"])
            carry["start"] = jnp.where(take, carry["start"].at[level].set(row), carry["start"])
            carry["count"] = jnp.where(take, carry["count"].at[level].set(0), carry["count"])
            push = take & ~primitive[child]
            stack = jnp.where(push, stack.at[jnp.minimum(depth, self.D - 1)].set(child), stack)
            depth = jnp.where(push, depth + 1, depth)
            reached = reached | primitive[child]
            node = jnp.where(push, child, node)
            u = jnp.where(push, u_next, u)
        action = jnp.asarray(self.h.action)[children[stack[depth - 1], carry["slot"][depth - 1]]]
        carry.update(stack=stack, depth=depth)
        return action, LearnerState(state.tables, carry)

    # --- learning ---------------------------------------------------------------------------
    def update(self, state, step, hyper, clock, draws):
        tables, carry = dict(state.tables), dict(state.carry)
        alpha = self.step_size(hyper, 1, clock)
        abstraction = hyper["abstraction"]
        children = jnp.asarray(self.h.children)
        stack, depth = carry["stack"], carry["depth"]
        prim = children[stack[depth - 1], carry["slot"][depth - 1]]
        ps = abstraction[step.row][prim]
        tables["v"] = tables["v"].at[prim, ps].add(alpha * (step.reward - tables["v"][prim, ps]))
        count = carry["count"] + (jnp.arange(self.D) < depth).astype(jnp.int32)
        v_next, _, v_tilde_next = self._values(tables, step.next_row, hyper)
        terminal_next = hyper["terminal"][step.next_row]  # (N,)
        bootstrap = step.discount > 0  # the episode did not terminate in s'
        gamma = hyper["gamma"]
        ended = jnp.bool_(True)  # the child of the level below ended (first: the primitive)
        c = tables["c"]
        if self.pseudo:
            pseudo_next = hyper["pseudo_reward"][step.next_row]  # R̃_i(s'), (N,)
            c_tilde = tables["c_tilde"]
        for level in range(self.D - 1, -1, -1):
            active = level < depth
            do = active & ended
            task = stack[level]
            a_s = abstraction[carry["start"][level]][task]
            slot = carry["slot"][level]
            # Completing a task that ends in s' is worth nothing more: V(i, s') = 0 for s' in T_i.
            go_on = bootstrap & ~terminal_next[task]
            discount = jnp.power(gamma, count[level].astype(jnp.float32))
            if self.pseudo:  # C and C̃ side by side, one vector op: equal targets give equal tables, bit for bit
                # where i ends, C̃ gets only its own pseudo-reward (0 off T_i, checked by the hierarchy)
                target = jnp.where(go_on, discount * jnp.stack([v_next[task], v_tilde_next[task]]),
                                   discount * jnp.stack([jnp.float32(0.0), pseudo_next[task]]))
                old = jnp.stack([c[task, a_s, slot], c_tilde[task, a_s, slot]])
                delta = jnp.where(do, alpha * (target - old), 0.0)
                c = c.at[task, a_s, slot].add(delta[0])
                c_tilde = c_tilde.at[task, a_s, slot].add(delta[1])
            else:
                target = jnp.where(go_on, discount * v_next[task], 0.0)
                old = c[task, a_s, slot]
                c = c.at[task, a_s, slot].add(jnp.where(do, alpha * (target - old), 0.0))
            task_ends = do & (terminal_next[task] | step.done)
            depth = jnp.where(task_ends, level, depth)
            ended = jnp.where(active, task_ends, ended)
        tables["c"] = c
        if self.pseudo:
            tables["c_tilde"] = c_tilde
        fresh = self.init_carry()
        restart = step.done | (depth == 0)
        carry = {k: jnp.where(restart, fresh[k], v) for k, v in
                 {**carry, "stack": stack, "depth": depth, "count": count}.items()}
        return LearnerState(tables, carry)

    # --- what the shell reads ---------------------------------------------------------------
    def q_values(self, tables):
        """(seeds, S, A): the best path value from the root ending in each primitive action (with
        pseudo-rewards: :meth:`_regret_q_values`)."""
        v_tab = np.asarray(tables["v"], np.float64)
        c_tab = np.asarray(tables["c"], np.float64)
        if self.pseudo:
            return self._regret_q_values(v_tab, c_tab, np.asarray(tables["c_tilde"], np.float64))
        a = self.h
        seeds, S = v_tab.shape[0], self.S
        mask = np.transpose(a.mask, (1, 2, 0))  # (N, K, S)
        best = [None] * self.N  # per node: (seeds, S, A) best path value ending in each action
        for i in range(self.N):
            if self.primitive[i]:
                out = np.full((seeds, S, self.A), -np.inf)
                out[:, :, a.action[i]] = v_tab[:, i, a.abstraction[i]]
                best[i] = out
                continue
            out = np.full((seeds, S, self.A), -np.inf)
            c_i = c_tab[:, i, a.abstraction[i]]  # (seeds, S, K)
            live = mask[i]
            live = np.where(live.any(axis=0, keepdims=True), live, (a.children[i] >= 0)[:, None])
            for k, child in enumerate(a.children[i]):
                if child < 0:
                    continue
                cand = c_i[:, :, k, None] + best[child]
                cand = np.where(live[k][None, :, None], cand, -np.inf)
                out = np.maximum(out, cand)
            best[i] = out
        return best[self.root]

    def _regret_q_values(self, v_tab, c_tab, ct_tab):
        """With pseudo-rewards each task chooses by its own Q̃, so path values do not add up to a
        greedy choice. Here Q(s, a) = V(root, s) − the regret, by each task's Q̃, of the choices
        that lead to a: the polling-greedy action gets V(root, s), unreachable actions −inf. With
        C̃ = C this is the best path value of :meth:`q_values`, up to rounding."""
        from qlearn.planning.hierarchy import task_values

        a = self.h
        seeds, S = v_tab.shape[0], self.S
        out = np.empty((seeds, S, self.A))
        for k in range(seeds):
            v, q = task_values(a, v_tab[k], c_tab[k], ct_tab[k])
            regret = [None] * self.N  # per node: (S, A) regret of ending in each action
            for i in range(self.N):
                if self.primitive[i]:
                    regret[i] = np.full((S, self.A), np.inf)
                    regret[i][:, a.action[i]] = 0.0
                    continue
                live = np.isfinite(q[i])  # (S, K)
                live = np.where(live.any(axis=1, keepdims=True), live, (a.children[i] >= 0)[None, :])
                q_i = np.where(np.isfinite(q[i]), q[i], 0.0)
                top = np.max(np.where(live, q_i, -np.inf), axis=1, keepdims=True)
                r = np.full((S, self.A), np.inf)
                for slot, child in enumerate(a.children[i]):
                    if child >= 0:
                        lost = np.where(live[:, slot], top[:, 0] - q_i[:, slot], np.inf)
                        r = np.minimum(r, lost[:, None] + regret[child])
                regret[i] = r
            out[k] = v[self.root][:, None] - regret[self.root]
        return out

    def choice_mask(self, mdp) -> np.ndarray:
        return np.ones((self.S, self.A), bool)

    def greedy_values(self, choices, mdp, gamma, tables=None):
        """Exact value of each seed's recursively greedy policy: how the agent acts, on a stack of
        tasks (``qlearn.planning.hierarchy``); ``run.greedy_policy()`` is the polling one."""
        from qlearn.planning.hierarchy import recursive_greedy_value

        if tables is None:
            raise QLearnError("maxq-q's exact value needs its tables (a run with its trainer).")
        v, c = np.asarray(tables["v"], np.float64), np.asarray(tables["c"], np.float64)
        ct = np.asarray(tables["c_tilde"], np.float64) if self.pseudo else [None] * len(v)
        return np.array([recursive_greedy_value(mdp, self.hierarchy, v[k], c[k], gamma, c_tilde=ct[k])
                         for k in range(len(v))])

    def sample_greedy_returns(self, choices, mdp, tables, episodes, rng, gamma=1.0):
        """Episodes of the policy :meth:`greedy_values` evaluates, the recursively greedy one on
        a stack of tasks (not ``run.greedy_policy()``'s polling actions)."""
        from qlearn.planning.hierarchy import sample_recursive_greedy

        v, c = np.asarray(tables["v"], np.float64), np.asarray(tables["c"], np.float64)
        ct = np.asarray(tables["c_tilde"], np.float64) if self.pseudo else [None] * len(v)
        return np.stack([sample_recursive_greedy(mdp, self.hierarchy, v[k], c[k], episodes, rng, gamma, c_tilde=ct[k])
                         for k in range(len(v))])
