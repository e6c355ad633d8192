"""Episode replay for the ``marl`` family's recurrent agents (``agent="rnn"``) in the jitted driver.

As PyMARL (Rashid et al. 2018, §4; Samvelyan et al. 2019), the learner trains on whole
episodes: the carry accumulates the episode in progress in fixed-length arrays of length T (the
episode limit, :func:`episode_limit`), and when it ends the episode — padded with zeros, its
``mask`` 1 on its steps — is written into a ring of ``buffer_size`` episodes (the uniform replay
ring with one episode per slot). Gradient steps sample ``batch_size`` episodes. They are due on
the same env-step clock as for mlp agents (``learning_starts``, ``train_freq`` and
``target_update_interval`` count env steps; a gradient step also waits until the ring holds
``batch_size`` episodes), so ``train_freq`` = the episode length is PyMARL's once per episode.
Acting keeps each agent's GRU hidden state and last action in the carry (``AgentMemory``), zeroed
when an episode starts.

:func:`greedy_evaluator` gives the greedy return of recurrent agents on a built-in task: the
state no longer fixes the agents' actions (their history does), so the joint policy is played
out — exactly from every start state when the game's transitions are deterministic (every
built-in task's), else as the mean of :data:`MONTE_CARLO_EPISODES` sampled episodes.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.marl.learner import AgentMemory, EpisodeBatch, LearnerState, MarlLearner, Problem
from qlearn.errors import QLearnError
from qlearn.replay import uniform
from qlearn.train.marl.step import train_step

MONTE_CARLO_EPISODES = 1000


class EpisodeCarry(NamedTuple):
    learner: LearnerState
    buffer: uniform.UniformState  # a ring of EpisodeBatch items, one episode per slot
    env_state: Any
    obs: jax.Array  # (n, obs_dim)
    gstate: jax.Array  # (state_dim,)
    episode_return: jax.Array
    episode_length: jax.Array  # steps of the episode in progress: where its next step is written
    memory: AgentMemory  # the agents' hidden states and last actions in this episode
    episode: EpisodeBatch  # the episode in progress, unbatched, zeros past its current step


def episode_limit(config: Any, env: Any) -> int:
    """T, the length of the replayed episodes, for a JaxMARL env (its ``max_steps + 1``) or a
    game (its time limit or longest possible episode, ``qlearn.envs.coop.longest_episode``; on a game with
    neither, ``episode_limit``, which the jitted env then cuts its episodes at)."""
    name = getattr(env, "name", type(env).__name__)
    if getattr(env, "jax_marl", False):
        if config.episode_limit:
            raise QLearnError(f"episode_limit is for games whose episodes have no bound; '{name}' ends its "
                              "episodes by itself (max_steps), so leave episode_limit at 0.")
        if env.max_steps is None:
            raise QLearnError(f"agent='rnn' replays whole episodes and needs a bound on their length; '{name}' has "
                              "no max_steps.")
        return int(env.max_steps) + 1  # JaxMARL's MPE tests its step count before incrementing it
    from qlearn.envs.coop import longest_episode

    bound = longest_episode(env)
    if bound is not None and config.episode_limit:
        raise QLearnError(f"episode_limit is for games whose episodes have no bound; '{name}' ends within "
                          f"{bound} steps, so leave episode_limit at 0.")
    if bound is None and not config.episode_limit:
        raise QLearnError(f"agent='rnn' replays whole episodes, and '{name}' has no time limit and no bound on "
                          "its episodes; set episode_limit to the longest episode to replay (e.g. episode_limit=50).")
    return int(bound or config.episode_limit)


def empty_episode(problem: Problem, T: int) -> EpisodeBatch:
    n, d, s = problem.n_agents, problem.obs_dim, problem.state_dim
    z = jnp.zeros
    return EpisodeBatch(z((T + 1, n, d)), z((T + 1, s)), z((T, n), jnp.int32), z((T,)), z((T,)), z((T,)))


def record_step(episode: EpisodeBatch, t, obs, gstate, actions, reward, discount, next_obs, next_gstate):
    """The episode in progress with step ``t`` written (and what it reached at ``t + 1``)."""
    return EpisodeBatch(episode.obs.at[t].set(obs).at[t + 1].set(next_obs),
                        episode.state.at[t].set(gstate).at[t + 1].set(next_gstate),
                        episode.actions.at[t].set(actions), episode.reward.at[t].set(reward),
                        episode.discount.at[t].set(discount), episode.mask.at[t].set(1.0))


def make_episode_driver(learner: MarlLearner, env: Any, T: int, build):
    """``init_one(key) -> EpisodeCarry`` and ``chunk_one(...)``, one seed's, as
    ``marl.make_jax_driver`` vmaps them (same arguments and summary as the mlp driver's)."""
    problem, c = learner.problem, learner.config

    def init_one(key):
        k_learner, k_env = jax.random.split(key)
        env_state, obs, gs = env.reset(k_env)
        empty = empty_episode(problem, T)
        buffer = uniform.init(empty, c.buffer_size)
        return EpisodeCarry(learner.init(k_learner), buffer, env_state, obs, gs, jnp.zeros(()),
                            jnp.zeros((), jnp.int32), learner.start_memory(), empty)

    def chunk_one(carry: EpisodeCarry, run_key, values, chunk_index, start_step, length):
        keys = jax.random.split(jax.random.fold_in(run_key, chunk_index), (length, 3))
        learner_ = build(values)
        start = learner.start_memory()
        empty = empty_episode(problem, T)

        def body(cr: EpisodeCarry, xs):
            k, step = xs
            memory, actions = learner_.act_recurrent(cr.learner.params, cr.memory, cr.obs, k[0], step)
            env_state, obs, gs, reward, term, trunc, next_obs, next_gs = env.step(k[1], cr.env_state, actions)
            discount = learner_.config.gamma * (1.0 - term.astype(jnp.float32))
            episode = record_step(cr.episode, cr.episode_length, cr.obs, cr.gstate, actions, reward, discount,
                                  next_obs, next_gs)
            done = jnp.logical_or(term, trunc)
            buffer = uniform.add(cr.buffer, jax.tree.map(lambda x: x[None], episode), valid=done)
            ls, metrics, trained = train_step(learner_, cr.learner, buffer, k[2], step)
            ret, n = cr.episode_return + reward, cr.episode_length + 1
            out = dict(done=done, episode_return=ret, episode_length=n, trained=trained, reward_abs=jnp.abs(reward),
                       **metrics)
            fresh = lambda now, new: jnp.where(done, new, now)  # noqa: E731  (a new episode starts)
            new = EpisodeCarry(ls, buffer, env_state, obs, gs, fresh(ret, 0.0), fresh(n, 0),
                               jax.tree.map(fresh, memory, start), jax.tree.map(fresh, episode, empty))
            return new, out

        return jax.lax.scan(body, carry, (keys, start_step + jnp.arange(length)))

    return init_one, chunk_one


def _deterministic(game) -> bool:
    S = game.num_states
    return bool(np.all(np.isclose(game.transitions.reshape(S, -1, S).max(-1), 1.0)))


def greedy_return_method(game) -> str:
    if _deterministic(game):
        return "exact: the greedy policy played from every start state (deterministic transitions)"
    return f"Monte-Carlo: the mean of {MONTE_CARLO_EPISODES} greedy episodes"


def greedy_evaluator(learner: MarlLearner, env: Any, game, gamma: float, T: int):
    """A jitted ``params (seeds, ...) -> (seeds,)``: each seed's expected team return of its
    agents' greedy policies (either agent kind) played over T steps, as the module docstring says."""
    if _deterministic(game):
        starts = np.flatnonzero(game.initial > 0)
        weights = jnp.asarray(game.initial[starts], jnp.float32)
    else:
        starts = None
        weights = jnp.full((MONTE_CARLO_EPISODES,), 1.0 / MONTE_CARLO_EPISODES)
    keys = jax.random.split(jax.random.PRNGKey(10_000), len(weights))
    first = jnp.asarray(np.zeros(len(weights)) if starts is None else starts, jnp.int32)

    def episode(params, key, s):
        state, obs, _ = env.reset(key) if starts is None else env.start_at(s)

        def body(c, xs):
            k, t = xs
            state, obs, memory, total, live = c
            memory, actions = learner.greedy_step(params, memory, obs)
            state, obs, _, reward, term, trunc, _, _ = env.step(k, state, actions)
            total = total + jnp.where(live, gamma ** t * reward, 0.0)
            return (state, obs, memory, total, live & ~(term | trunc)), None

        xs = (jax.random.split(jax.random.fold_in(key, 1), T), jnp.arange(T, dtype=jnp.float32))
        init = (state, obs, learner.start_memory(), jnp.zeros(()), jnp.ones((), bool))
        return jax.lax.scan(body, init, xs)[0][3]

    per_seed = jax.jit(jax.vmap(lambda p: jnp.sum(weights * jax.vmap(lambda k, s: episode(p, k, s))(keys, first))))
    return lambda params: np.asarray(per_seed(params), np.float64)
