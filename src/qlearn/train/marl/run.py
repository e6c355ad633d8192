"""The ``marl`` family's run: :class:`MarlRun` (``qlearn.train`` returns it for IQL / VDN / QMIX),
its checkpoint format, and the exact and sampled evaluations of its greedy joint policy."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.marl.learner import MarlLearner, Problem
from qlearn.envs.coop import CoopJaxEnv
from qlearn.planning.coop import joint_optimum, joint_policy_value
from qlearn.errors import QLearnError, check_range
from qlearn.io.checkpoint import flatten_tree, save_checkpoint, unflatten_tree
from qlearn.train.run import RunBase, undiscounted_only

from qlearn.train.marl.setup import MARL_FORMAT, learner_for, make_config, resolve_marl_env


def config_dict(config: Any) -> dict:
    from qlearn.agents.deep.common import config_dict as as_dict

    return as_dict(config)


def game_arrays(game) -> dict:
    arrays = {"game/transitions": game.transitions, "game/rewards": game.rewards,
              "game/terminates": game.terminates, "game/initial": game.initial}
    if getattr(game, "observations", None) is not None:  # a partially observed task (cue-memory)
        arrays["game/observations"] = game.observations
    return arrays


def env_from_meta(meta: dict, arrays: dict) -> Any:
    if meta.get("driver") in ("host", "jaxmarl"):
        if not (meta.get("env_spec") or {}).get("name"):
            raise QLearnError("this checkpoint was trained on an env object; pass env= to restore it.")
        return meta["env_spec"]["name"]
    from qlearn.envs.games import MarkovGame

    game = MarkovGame(arrays["game/transitions"], arrays["game/rewards"], terminal=arrays["game/terminates"],
                      initial=arrays["game/initial"], time_limit=meta.get("time_limit"), name=meta["env"])
    if meta.get("env_spec"):
        object.__setattr__(game, "spec", meta["env_spec"])
    if "game/observations" in arrays:
        object.__setattr__(game, "observations", np.asarray(arrays["game/observations"]))
    return game


def greedy_actions(learner: MarlLearner, env: CoopJaxEnv, params) -> np.ndarray:
    """Every seed's greedy action per agent in every state, (seeds, S, n)."""
    obs, _ = env.all_observations()  # (S, n, S)
    return np.asarray(jax.vmap(lambda p: learner.greedy(p, obs))(params))


def greedy_returns(learner: MarlLearner, env: CoopJaxEnv, game, params, gamma: float) -> np.ndarray:
    """The exact expected team return of each seed's greedy joint policy, (seeds,)."""
    acts = greedy_actions(learner, env, params)
    return np.array([joint_policy_value(game, a, gamma) for a in acts])


@dataclass
class MarlRun(RunBase):
    """What ``qlearn.train`` returns for IQL / VDN / QMIX.

    ``params``: ``{"agent": ..., "mixer": ...}`` with a leading seed axis; ``episode_returns`` /
    ``episode_lengths`` (seeds, E) team returns, padded with NaN / -1; ``metrics`` one dict per
    chunk (loss, q_tot_mean, epsilon, return_mean, and on the built-in tasks greedy_return: the
    team return of each seed's greedy joint policy at the end of that chunk).
    On a finite task (``game`` set): ``greedy_policy()`` (seeds, S, n) greedy actions,
    ``greedy_return(gamma=1)`` exact per seed, ``optimal_return(gamma=1)`` the joint optimum,
    ``q_tot(seed_index)`` Q_tot of every state and joint action, and ``evaluate(exact=True)`` =
    ``greedy_return`` at the run's γ (the Run contract, ``qlearn.train.contract``).
    Recurrent agents (``agent="rnn"``) act on their history, not the state: ``greedy_return``
    plays their greedy policies out (``greedy_return_method`` says how: exactly from every start
    state on the built-in tasks, whose transitions are deterministic), and the methods of a
    policy of the state or of one observation (``greedy_policy``, ``q_tot``, ``q_values``, ``predict``)
    raise a one-sentence error.
    """

    algo: str
    config: dict
    env: str
    seeds: int
    seed: int
    steps: int
    params: Any
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    num_episodes: np.ndarray
    metrics: list = field(default_factory=list)
    wall_seconds: float = 0.0
    game: Any = None
    problem: Problem | None = None
    trainer: Any = field(default=None, repr=False)
    _host_env: Any = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    kind = "marl"

    @property
    def learner(self) -> MarlLearner:
        if "learner" not in self._cache:
            config = make_config(self.algo, self.config)
            self._cache["learner"] = learner_for(self.algo, config, self.problem, max(self.steps, 1))
        return self._cache["learner"]

    @property
    def recurrent(self) -> bool:
        return self.config.get("agent", "mlp") == "rnn"

    @property
    def jax_env(self) -> Any:
        if "env" not in self._cache:
            if self.game is not None:
                limit = self.config.get("episode_limit") or None  # rnn on a game without a bound
                self._cache["env"] = CoopJaxEnv(self.game, self.algo, time_limit=limit)
            elif self.env.startswith("jaxmarl:"):
                self._cache["env"] = resolve_marl_env(self.env)
            else:
                raise QLearnError(f"run on '{self.env}' has no finite task; this needs a built-in cooperative game.")
        return self._cache["env"]

    def _finite(self) -> None:
        if self.game is None:
            raise QLearnError(f"run on '{self.env}' has no finite task and no exact oracle; use "
                              "run.evaluate(episodes) for greedy returns.")

    def _stationary(self, what: str) -> None:
        if self.recurrent:
            raise QLearnError(f"{what} needs agents that act on the current observation, and these are recurrent "
                              "(agent='rnn': their actions depend on the action-observation history); use "
                              "run.greedy_return() or run.evaluate() for the greedy joint policy's return.")

    def _seed(self, seed_index: int):
        seed_index = check_range("seed_index", seed_index, 0, self.seeds - 1, integer=True)
        return jax.tree.map(lambda x: x[seed_index], self.params)

    def _as_obs(self, obs: Any) -> np.ndarray:
        p = self.problem
        if self.game is not None and np.ndim(obs) == 0:  # a state index of the finite task
            s = check_range("obs", obs, 0, p.state_dim - 1, integer=True)
            return np.asarray(self.jax_env.observe(s)[0])
        obs = np.asarray(obs, np.float32)
        if obs.shape[-2:] != (p.n_agents, p.obs_dim):
            raise QLearnError(f"obs must be (n_agents, obs_dim) = ({p.n_agents}, {p.obs_dim}) per step (or a state "
                              f"index of a built-in task), got shape {obs.shape}.")
        return obs

    def q_values(self, obs: Any, seed_index: int = 0) -> np.ndarray:
        """Every agent's Q-values (..., n, A) for observations (..., n, obs_dim) or a state index."""
        self._stationary("q_values")
        return np.asarray(self.learner.q_values(self._seed(seed_index), self._as_obs(obs)))

    def predict(self, obs: Any, seed_index: int = 0) -> np.ndarray:
        """Each agent's greedy action (..., n) (decentralised: each on its own Q_a)."""
        self._stationary("predict")
        return np.asarray(self.learner.greedy(self._seed(seed_index), self._as_obs(obs)))

    def greedy_policy(self) -> np.ndarray:
        """(seeds, S, n): each seed's greedy action per agent in every state of the task."""
        self._finite()
        self._stationary("greedy_policy()")
        return greedy_actions(self.learner, self.jax_env, self.params)

    def q_tot(self, seed_index: int = 0) -> np.ndarray:
        """Q_tot(s, u_1, ..., u_n) of every state and joint action (S, A, ..., A); for IQL the
        agents' values side by side, (S, A, ..., A, n)."""
        self._finite()
        self._stationary("q_tot()")
        p, env = self.problem, self.jax_env
        params = self._seed(seed_index)
        obs, gs = env.all_observations()
        q = self.learner.q_values(params, obs)  # (S, n, A)
        joint = np.array(np.unravel_index(np.arange(p.num_actions ** p.n_agents), (p.num_actions,) * p.n_agents)).T
        chosen = q[:, jnp.arange(p.n_agents)[None, :], joint]  # (S, J, n)
        out = self.learner.mix(params, chosen, jnp.broadcast_to(gs[:, None, :], chosen.shape[:2] + gs.shape[-1:]))
        return np.asarray(out).reshape((p.state_dim,) + (p.num_actions,) * p.n_agents + out.shape[2:])

    def greedy_return(self, gamma: float = 1.0) -> np.ndarray:
        """The expected team return of each seed's greedy joint policy, (seeds,): exact by policy
        evaluation for mlp agents; for rnn agents as ``greedy_return_method`` says."""
        self._finite()
        if not self.recurrent:
            return greedy_returns(self.learner, self.jax_env, self.game, self.params, gamma)
        key = ("greedy", float(gamma))
        if key not in self._cache:
            from qlearn.train.marl.episodes import episode_limit, greedy_evaluator

            T = episode_limit(make_config(self.algo, self.config), self.game)
            self._cache[key] = greedy_evaluator(self.learner, self.jax_env, self.game, gamma, T)
        return self._cache[key](self.params)

    @property
    def greedy_return_method(self) -> str:
        """How :meth:`greedy_return` is computed."""
        self._finite()
        if not self.recurrent:
            return "exact: policy evaluation of the greedy joint policy of the state"
        from qlearn.train.marl.episodes import greedy_return_method

        return greedy_return_method(self.game)

    def optimal_return(self, gamma: float = 1.0) -> float:
        """The joint optimum (value iteration on the joint-action MDP): the best return of agents
        that see the state, an upper bound for agents that see less (``cue-memory``'s 1 is
        reached by recurrent agents)."""
        self._finite()
        return joint_optimum(self.jax_env.game, gamma)

    default_eval_episodes = 20

    def _exact_values(self, gamma: float) -> np.ndarray:
        """The exact team return of each seed's greedy joint policy on a built-in task."""
        if self.game is None:
            return super()._exact_values(gamma)
        return self.greedy_return(gamma)

    def _sample_returns(self, episodes: int, gamma: float, seed: int) -> np.ndarray:
        """Greedy team returns (seeds, episodes), undiscounted: the jitted player on a JAX env
        (a built-in task or JaxMARL), the host loop on a PettingZoo env."""
        undiscounted_only(self.algo, gamma)
        if self.game is not None or self.env.startswith("jaxmarl:"):
            return evaluate_jax(self, episodes, seed)
        from qlearn.train.marl.host import evaluate_host

        env = self._host_env or resolve_marl_env(self.env)
        return evaluate_host(self, env, episodes, seed)

    def _summary_extra(self) -> tuple[dict, list[str]]:
        if self.game is None:
            return {}, []
        values = self.greedy_return(1.0)
        best = self.optimal_return(1.0)
        hits = int(np.sum(np.abs(values - best) < 1e-6))
        return ({"greedy_return": values.tolist(), "greedy_return_mean": float(values.mean()),
                 "optimal_return": best, "seeds_optimal": hits},
                [f"Team return of the greedy joint policy ({self.greedy_return_method}): mean {values.mean():.4f} "
                 "over seeds "
                 f"(optimum {best:.4f}, value iteration on the joint MDP); optimal in {hits} of {self.seeds} seeds."])

    def save(self, directory) -> None:
        meta = {"kind": "marl", "content": "run", "marl_format": MARL_FORMAT, "algo": self.algo, "config": self.config,
                "env": self.env, "env_spec": getattr(self.game, "spec", None) if self.game is not None else
                {"name": self.env}, "seeds": self.seeds,
                "seed": self.seed, "steps": self.steps, "metrics": self.metrics, "wall_seconds": self.wall_seconds,
                "problem": list(self.problem), "time_limit": getattr(self.game, "time_limit", None)}
        arrays = flatten_tree(self.params, "params/")
        arrays.update({"returns": self.episode_returns, "lengths": self.episode_lengths, "counts": self.num_episodes})
        if self.game is not None:
            arrays.update(game_arrays(self.game))
        save_checkpoint(directory, meta, arrays)


def run_from_checkpoint(meta: dict, arrays: dict) -> MarlRun:
    game = env_from_meta({**meta, "driver": "jax"}, arrays) if "game/transitions" in arrays else None
    run = MarlRun(algo=meta["algo"], config=meta["config"], env=meta["env"], seeds=int(meta["seeds"]),
                  seed=int(meta["seed"]), steps=int(meta["steps"]), params=None, episode_returns=arrays["returns"],
                  episode_lengths=arrays["lengths"], num_episodes=arrays["counts"], metrics=list(meta["metrics"]),
                  wall_seconds=float(meta["wall_seconds"]), game=game, problem=Problem(*meta["problem"]))
    keys = jax.ShapeDtypeStruct((run.seeds, 2), jnp.uint32)
    template = jax.eval_shape(jax.vmap(lambda k: run.learner.init(k).params), keys)
    run.params = unflatten_tree(template, arrays, "params/")
    return run


def evaluate_jax(run: MarlRun, episodes: int, seed: int | None = None, max_steps: int = 1000) -> np.ndarray:
    """Greedy team returns (seeds, episodes) on a JAX env without an oracle (JaxMARL): every
    seed's agents act greedily for ``episodes`` episodes (each cut at ``max_steps`` steps or ended
    by the env), all in one jitted program. A JaxMARL env with a ``max_steps`` ends its episodes
    itself after ``max_steps + 1`` steps (MPE tests its step count before incrementing it), so that
    many are played: one step fewer would leave out the last step's reward."""
    episodes = check_range("episodes", episodes, 1, integer=True)
    env, learner = run.jax_env, run.learner
    own = getattr(env, "max_steps", None)
    horizon = int(max_steps if own is None else min(max_steps, int(own) + 1))

    def episode(params, key):
        state, obs, _ = env.reset(key)

        def body(c, k):
            state, obs, memory, total, live = c
            memory, actions = learner.greedy_step(params, memory, obs)  # rnn: the GRUs' hidden states
            state, obs, _, reward, term, trunc, _, _ = env.step(k, state, actions)
            total = total + jnp.where(live, reward, 0.0)
            return (state, obs, memory, total, live & ~(term | trunc)), None

        keys = jax.random.split(jax.random.fold_in(key, 1), horizon)
        init = (state, obs, learner.start_memory(), jnp.zeros(()), jnp.ones((), bool))
        (_, _, _, total, _), _ = jax.lax.scan(body, init, keys)
        return total

    keys = jax.random.split(jax.random.PRNGKey(10_000 if seed is None else int(seed)), episodes)
    per_seed = jax.jit(jax.vmap(lambda p: jax.vmap(lambda k: episode(p, k))(keys)))
    return np.asarray(per_seed(run.params))
