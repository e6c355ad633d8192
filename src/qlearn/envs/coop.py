"""Cooperative multi-agent tasks for the deep value-decomposition learners (IQL, VDN, QMIX).

Each task is a finite common-payoff :class:`~qlearn.envs.games.MarkovGame` (every agent gets the
same team reward), so its exact optimum is value iteration on the joint-action MDP and the exact
value of any learned joint policy is a linear solve: the oracles the tests and the benchmark
use. :class:`CoopJaxEnv` runs any such game in JAX for the jitted driver: every agent observes
the state as a one-hot vector, and the mixer gets the same one-hot as the global state.

Built in:

- ``two-step``: the two-step game of Rashid et al. 2018 (QMIX, §6.1 / Fig. 3 of the ICML paper).
  In the first state agent 0's action picks the matrix game of the second step (agent 1's action
  does nothing); state 2A pays 7 for every joint action, state 2B pays ``[[0, 1], [1, 8]]``.
  Rewards are 0 in the first step; every second-step action ends the episode. Optimum 8.
- ``coop-corridor``: a fork and a corridor of ``length`` cells (ours; see docs/algorithms/vdn.md).
  At the fork agent 0 either takes the safe exit (team reward ``safe``, episode over) or enters.
  In corridor cell c every agent must play the cell's key action ``c mod 2``; each agent that
  does not costs the team ``penalty`` (the team reward depends on the partner's action); leaving
  the last cell pays ``goal``. The team reward is a sum of per-agent terms, so VDN's additive
  Q_tot represents Q* exactly; an independent learner trained on exploratory data prices the
  corridor with its partner's exploration penalties and takes the safe exit (``qlearn.planning.coop.iql_fixed_point``
  gives its exact value).
- ``cue-memory``: a memory task (ours; see docs/algorithms/qmix.md). A cue ``c`` ∈ {0, 1} is
  drawn at random; at the first step both agents see it (and the step count), afterwards only
  the step count. After ``delay`` more steps both act on it: the team gets 1 if both play ``c``,
  else 0, and the episode ends (earlier actions do nothing). The optimum is 1; a memoryless
  policy (a function of the current observation, even a stochastic one) sees no cue at the last
  step, so it matches a uniform cue with probability ½ at best: 0.5. Recurrent agents can get 1.
  The mixer's global state is the state one-hot (it sees the cue).

A game may carry per-agent observations: an ``observations`` attribute of shape
``(S, n, obs_dim)`` (``cue-memory`` has one) replaces the state one-hot as what each agent sees.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from qlearn.envs.games.game import MarkovGame
from qlearn.errors import QLearnError, check_range


def two_step_game() -> MarkovGame:
    """Rashid et al. 2018's two-step game: states 0 = first step, 1 = 2A, 2 = 2B; two agents,
    actions A = 0, B = 1."""
    S = 3
    P = np.zeros((S, 2, 2, S))
    R = np.zeros((S, 2, 2))
    P[0, 0, :, 1] = 1.0  # agent 0 plays A: the game of state 2A follows
    P[0, 1, :, 2] = 1.0  # agent 0 plays B: state 2B
    P[1, :, :, 1] = 1.0  # second step: self-loops that terminate
    P[2, :, :, 2] = 1.0
    R[1] = 7.0
    R[2] = [[0.0, 1.0], [1.0, 8.0]]
    terminates = np.zeros(P.shape, bool)
    terminates[1:] = True
    return MarkovGame(P, np.stack([R, R]), terminal=terminates, name="two-step",
                      state_names=("1", "2A", "2B"), action_names=(("A", "B"),) * 2)


def coop_corridor(length: int = 4, penalty: float = 2.0, safe: float = 8.0, goal: float = 10.0) -> MarkovGame:
    """The fork-and-corridor task of the module docstring: state 0 is the fork, 1..length the
    cells; actions 0 and 1 (at the fork agent 0's 0 is the safe exit, 1 enters)."""
    length = int(check_range("length", length, 1, 64, integer=True))
    penalty = check_range("penalty", penalty, 0.0)
    S = length + 1
    P = np.zeros((S, 2, 2, S))
    R = np.zeros((S, 2, 2))
    terminates = np.zeros(P.shape, bool)
    P[0, 0, :, 0] = 1.0
    terminates[0, 0] = True
    R[0, 0] = float(safe)
    P[0, 1, :, 1] = 1.0
    for c in range(1, S):
        key = c % 2
        wrong = (np.arange(2) != key).astype(float)
        R[c] = -penalty * (wrong[:, None] + wrong[None, :])
        nxt = c + 1 if c < length else c
        P[c, :, :, nxt] = 1.0
        if c == length:
            R[c] += float(goal)
            terminates[c] = True
    names = ("fork",) + tuple(f"cell {c}" for c in range(1, S))
    return MarkovGame(P, np.stack([R, R]), terminal=terminates, name="coop-corridor", state_names=names)


def cue_memory(delay: int = 2) -> MarkovGame:
    """The memory task of the module docstring: state ``2 t + c`` is step ``t`` (0..delay) with
    cue ``c``; two agents, actions 0 and 1. Observations: the step as a one-hot, then the cue as
    a one-hot at step 0 only (zeros later)."""
    delay = int(check_range("delay", delay, 1, 64, integer=True))
    S = 2 * (delay + 1)
    P = np.zeros((S, 2, 2, S))
    R = np.zeros((S, 2, 2))
    terminates = np.zeros(P.shape, bool)
    obs = np.zeros((S, 2, delay + 3), np.float32)
    for t in range(delay + 1):
        for c in range(2):
            s = 2 * t + c
            obs[s, :, t] = 1.0
            if t == 0:
                obs[s, :, delay + 1 + c] = 1.0
            if t < delay:
                P[s, :, :, s + 2] = 1.0
            else:
                P[s, :, :, s] = 1.0
                terminates[s] = True
                R[s, c, c] = 1.0
    names = tuple(f"t{t} cue {c}" for t in range(delay + 1) for c in range(2))
    game = MarkovGame(P, np.stack([R, R]), terminal=terminates, initial=np.eye(S)[:2].mean(0), name="cue-memory",
                      state_names=names)
    object.__setattr__(game, "observations", obs)
    return game


def longest_episode(game: MarkovGame) -> int | None:
    """The most steps an episode of ``game`` can last: its time limit, or, when the transitions
    that do not end the episode form no cycle among the states reachable from a start state
    (every episode then ends by itself), the longest path of them plus the ending step; None
    when neither bounds it."""
    S = game.num_states
    moves = ((game.transitions > 0) & ~game.terminates).reshape(S, -1, S).any(1)  # (S, S): s -> s' goes on
    reachable = game.initial > 0
    frontier = reachable.copy()
    while frontier.any():
        frontier = moves[frontier].any(0) & ~reachable
        reachable |= frontier
    moves = moves & reachable[:, None]
    indegree = moves.sum(0)
    order, ready = [], [s for s in range(S) if reachable[s] and indegree[s] == 0]
    while ready:  # Kahn's topological order; states left out lie on a cycle
        s = ready.pop()
        order.append(s)
        for t in np.flatnonzero(moves[s]):
            indegree[t] -= 1
            if indegree[t] == 0:
                ready.append(int(t))
    bound = None
    if len(order) == int(reachable.sum()):
        depth = np.zeros(S, np.int64)  # the most non-ending steps from s
        for s in reversed(order):
            depth[s] = max((depth[t] + 1 for t in np.flatnonzero(moves[s])), default=0)
        bound = 1 + int(depth[game.initial > 0].max())
    if game.time_limit is not None:
        return game.time_limit if bound is None else min(bound, game.time_limit)
    return bound


def is_cooperative(game: MarkovGame) -> bool:
    """True when every agent gets the same reward on every transition (a team game)."""
    return bool(np.allclose(game.rewards, game.rewards[:1], atol=1e-9))


def check_cooperative(algo: str, game: Any) -> MarkovGame:
    """The game of ``game`` if ``algo`` can learn on it; one sentence otherwise."""
    name = getattr(game, "name", type(game).__name__)
    to_game = getattr(game, "to_game", None)
    if to_game is None:
        raise QLearnError(f"{algo} needs a cooperative multi-agent game (e.g. 'two-step', 'coop-corridor', "
                          f"'climbing', or 'pettingzoo:MODULE'), got {name!r}, which is a single-agent env.")
    game = to_game()
    if game.n_agents < 2:
        raise QLearnError(f"{algo} needs at least 2 agents; '{game.name}' has {game.n_agents}.")
    if not is_cooperative(game):
        raise QLearnError(f"{algo} needs a cooperative game (every agent the same reward); '{game.name}' pays "
                          "its agents differently (train it with a games-family algorithm such as nash-q).")
    if len(set(game.num_actions)) != 1:
        raise QLearnError(f"{algo} needs every agent to have the same number of actions; '{game.name}' has "
                          f"{game.num_actions}.")
    return game


class CoopState(NamedTuple):
    s: Any  # int32 state index
    t: Any  # int32 steps in this episode


class CoopJaxEnv:
    """A common-payoff MarkovGame as a pure JAX env with per-agent observations.

    ``reset(key) -> (env_state, obs (n, S), global_state (S,))``;
    ``step(key, env_state, actions (n,)) -> (env_state, obs, global_state, reward, terminated,
    truncated, next_obs, next_global_state)``: the episode restarts by itself after it ends;
    ``next_obs`` / ``next_global_state`` are those of the state reached (before the restart).
    The agents observe the state one-hot, or the game's ``observations`` table where it has one.
    ``time_limit`` cuts episodes after that many steps on a game without a limit of its own.
    """

    def __init__(self, game: MarkovGame, algo: str = "this algorithm", time_limit: int | None = None):
        import jax.numpy as jnp

        self.game = check_cooperative(algo, game)
        g = self.game
        self.name = g.name
        self.n_agents = g.n_agents
        self.num_actions = g.num_actions[0]
        self.num_states = g.num_states
        table = getattr(g, "observations", None)
        self._obs = None if table is None else jnp.asarray(table, jnp.float32)
        self.obs_dim = g.num_states if table is None else int(np.shape(table)[-1])
        self.state_dim = g.num_states
        S = g.num_states
        self._cum = jnp.asarray(np.cumsum(g.transitions.reshape(S, -1, S), -1), jnp.float32)
        self._reward = jnp.asarray(g.rewards[0].reshape(S, -1, S), jnp.float32)
        self._term = jnp.asarray(g.terminates.reshape(S, -1, S))
        self._init = jnp.asarray(np.cumsum(g.initial), jnp.float32)
        limit = g.time_limit if g.time_limit is not None else time_limit
        self.max_steps = longest_episode(g) if limit is None else limit  # None: unbounded
        self._limit = limit if limit is not None else 2**30
        self._strides = jnp.asarray(np.cumprod((1,) + g.num_actions[::-1])[:-1][::-1].copy(), jnp.int32)

    def observe(self, s):
        """(obs (n, obs_dim), global state (S,)) of state index ``s``: the one-hot state for
        everyone, or the game's observations of ``s``."""
        import jax
        import jax.numpy as jnp

        one_hot = jax.nn.one_hot(s, self.num_states, dtype=jnp.float32)
        if self._obs is not None:
            return self._obs[s], one_hot
        return jnp.broadcast_to(one_hot, (self.n_agents, self.num_states)), one_hot

    def _start(self, key):
        import jax
        import jax.numpy as jnp

        u = jax.random.uniform(key)
        return jnp.minimum(jnp.searchsorted(self._init, u, side="right"), self.num_states - 1).astype(jnp.int32)

    def reset(self, key):
        import jax.numpy as jnp

        s = self._start(key)
        obs, gs = self.observe(s)
        return CoopState(s, jnp.zeros((), jnp.int32)), obs, gs

    def step(self, key, state: CoopState, actions):
        import jax
        import jax.numpy as jnp

        k_move, k_reset = jax.random.split(key)
        joint = jnp.sum(actions.astype(jnp.int32) * self._strides)
        u = jax.random.uniform(k_move)
        cum = self._cum[state.s, joint]
        s2 = jnp.minimum(jnp.searchsorted(cum, u * cum[-1], side="right"), self.num_states - 1).astype(jnp.int32)
        reward = self._reward[state.s, joint, s2]
        terminated = self._term[state.s, joint, s2]
        t2 = state.t + 1
        truncated = jnp.logical_and(~terminated, t2 >= self._limit)
        done = jnp.logical_or(terminated, truncated)
        next_obs, next_gs = self.observe(s2)
        s_new = jnp.where(done, self._start(k_reset), s2)
        obs, gs = self.observe(s_new)
        new = CoopState(s_new, jnp.where(done, 0, t2).astype(jnp.int32))
        return new, obs, gs, reward, terminated, truncated, next_obs, next_gs

    def start_at(self, s):
        """(env_state, obs, global state) of an episode started in state ``s``."""
        import jax.numpy as jnp

        obs, gs = self.observe(s)
        return CoopState(jnp.asarray(s, jnp.int32), jnp.zeros((), jnp.int32)), obs, gs

    def all_observations(self):
        """Every state's (obs (S, n, S), global state (S, S)), for the exact evaluation."""
        import jax
        import jax.numpy as jnp

        return jax.vmap(self.observe)(jnp.arange(self.num_states))


def register_coop() -> None:
    """Register the built-in cooperative tasks with ``qlearn.make`` (kind "game")."""
    from qlearn.envs.games import _named
    from qlearn.envs.registry import register

    register("two-step", _named("two-step", two_step_game),
             "Rashid et al.'s two-step game (QMIX 2018): cooperative, optimum 8; from uniform exploration VDN gets 7.", kind="game")
    register("coop-corridor", _named("coop-corridor", coop_corridor),
             "A fork (safe exit 8) and a 4-cell corridor where each miskeyed agent costs 2 (goal 10): "
             "VDN/QMIX enter, IQL on exploratory data does not.", kind="game")
    register("cue-memory", _named("cue-memory", cue_memory),
             "Both agents see a random cue at the first step only and must both play it 2 steps later: "
             "optimum 1, any memoryless policy 0.5 (train with agent='rnn').", kind="game")
