"""Training deep Q-agents: the jitted driver, the trainer, ``train_deep`` and :class:`DeepRun`.

For a JAX env (a gymnax name such as ``"CartPole-v1"`` or a MinAtar game) a whole chunk of
training — acting, env steps, storing, learning, target updates — is one ``lax.scan``, and
one compiled program trains every seed: the seeds split over the CPU devices (``shard_map``)
and run one after another inside each (``lax.map``). Gymnasium envs
(``"gymnasium:CartPole-v1"`` or a ``gymnasium.Env`` object) go through the host loop in
``qlearn.train.host`` with the same agent functions.

Randomness: seed ``i`` of ``seeds`` uses key ``i`` of ``jax.random.split(PRNGKey(seed), seeds)``;
chunk ``c`` draws from ``fold_in(run_key, c)``, so a run restored from a checkpoint continues
bit for bit (JAX envs) and different seeds are different runs.
"""

from __future__ import annotations

import ast
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from qlearn.agents.deep import DEEP
from qlearn.agents.deep.common import config_dict
from qlearn.agents.deep.protocol import DeepAgent, Transition
from qlearn.agents.registry import get_algo
from qlearn.backend import prepare_for_deep, seed_devices
from qlearn.envs import jax_envs
from qlearn.envs.spec import Discrete, EnvSpec
from qlearn.errors import QLearnError, check_range, unknown_name
from qlearn.io.checkpoint import flatten_tree, load_checkpoint, save_checkpoint, unflatten_tree
from qlearn.train import deep_step

DEFAULT_CHUNK_STEPS = 10_000
# 2: the agent state is (actor, learner, replay) (deep_step.AgentState); 1: one agent state with
# params, target params, optimizer state, buffer and window or rollout (read, converted by the
# agent's upgrade_v1)
DEEP_FORMAT = 2

# XLA options for every program the deep drivers compile (e.g. the fast tests set
# {"xla_backend_optimization_level": 0}: tiny runs are dominated by compile time).
COMPILER_OPTIONS: dict = {}


def _options_key() -> tuple:
    return tuple(sorted((k, str(v)) for k, v in COMPILER_OPTIONS.items()))


def jit(fun, **kwargs):
    """``jax.jit`` with :data:`COMPILER_OPTIONS`."""
    return jax.jit(fun, compiler_options=dict(COMPILER_OPTIONS) or None, **kwargs)


def jit_once(fun, **kwargs):
    """``jax.jit`` for programs that run once per run (initialisation, key derivation): compiled
    without XLA's backend optimisations, which cost more compile time (≈ 0.4 s of 1 s for the DQN
    init here) than they could save in a single call."""
    return jax.jit(fun, compiler_options={**COMPILER_OPTIONS, "xla_backend_optimization_level": 0}, **kwargs)


# ----------------------------------------------------------------------------------------------
# configuration


def make_config(algo: str, hyperparameters: dict[str, Any]) -> Any:
    """The algorithm's Config from keyword hyperparameters (RL Zoo spellings accepted)."""
    entry = get_algo(algo)
    if entry.family is not DEEP:
        raise QLearnError(f"algo '{algo}' is a {entry.kind} algorithm, not a deep one.")
    hp = dict(hyperparameters)
    hp.pop("policy", None)  # RL Zoo: "MlpPolicy" / "CnnPolicy"; the torso follows the observation
    if "n_envs" in hp:
        hp["num_envs"] = hp.pop("n_envs")
    policy_kwargs = hp.pop("policy_kwargs", None)
    if policy_kwargs is not None:
        hp.update(_parse_policy_kwargs(policy_kwargs))
    names = [f.name for f in fields(entry.config_cls)]
    for key in hp:
        if key not in names:
            raise unknown_name(f"hyperparameter of {algo}", key, names)
    if isinstance(hp.get("net_arch"), list):
        hp["net_arch"] = tuple(hp["net_arch"])
    try:
        return entry.config_cls(**hp)
    except TypeError as e:  # pragma: no cover - guarded by the name check above
        raise QLearnError(f"bad hyperparameters for {algo}: {e}.") from None


def _parse_policy_kwargs(value: Any) -> dict[str, Any]:
    """RL Zoo writes ``policy_kwargs: "dict(net_arch=[256, 256])"``; only net_arch is used."""
    if isinstance(value, str):
        try:
            node = ast.parse(value, mode="eval").body
            if isinstance(node, ast.Call) and getattr(node.func, "id", None) == "dict" and not node.args:
                value = {kw.arg: ast.literal_eval(kw.value) for kw in node.keywords}
            else:
                value = ast.literal_eval(value)
        except (SyntaxError, ValueError):
            raise QLearnError(f"policy_kwargs must be a dict such as dict(net_arch=[64, 64]), got {value!r}.") from None
    if not isinstance(value, dict):
        raise QLearnError(f"policy_kwargs must be a dict such as dict(net_arch=[64, 64]), got {value!r}.")
    extra = set(value) - {"net_arch"}
    if extra:
        raise QLearnError(f"policy_kwargs supports only net_arch, got {sorted(extra)}.")
    return {"net_arch": tuple(value["net_arch"])} if "net_arch" in value else {}


def build_agent(algo: str, config: Any, spec: EnvSpec, total_env_steps: int) -> DeepAgent:
    return get_algo(algo).learner(config, spec, total_env_steps)


# ----------------------------------------------------------------------------------------------
# the jitted driver


class DriverCarry(NamedTuple):
    agent: Any
    env_state: Any
    obs: jax.Array  # (num_envs, ...)
    episode_return: jax.Array  # (num_envs,) running return of the current episodes
    episode_length: jax.Array  # (num_envs,)


def _chunk_summary(outs: dict, agent: DeepAgent, step_end: jax.Array, params) -> dict:
    metrics = outs["metrics"]
    trained = metrics.pop("trained")
    return {
        "learner": deep_step.chunk_means(metrics, trained),
        "exploration": agent.actor.exploration(step_end),
        "gradient_rounds": jnp.sum(trained),
        "finite": jnp.logical_and(deep_step.all_finite(params), deep_step.all_finite(metrics)),
        "done": outs["done"],
        "episode_return": outs["episode_return"],
        "episode_length": outs["episode_length"],
    }


def make_jax_driver(agent: DeepAgent, env: Any, env_params: Any, num_envs: int, single_seed: bool = False,
                    devices: tuple = ()):
    """``init(seed_keys) -> carry`` and ``run(carry, run_keys, chunk_index, start_step, length)``,
    both over a leading seed axis; with several ``devices`` the seeds are split over them."""

    def init_one(key):
        k_agent, k_env = jax.random.split(key)
        obs, env_state = jax.vmap(env.reset, (0, None))(jax.random.split(k_env, num_envs), env_params)
        zeros = jnp.zeros((num_envs,), jnp.float32)
        state = deep_step.init_state(agent, k_agent)
        return DriverCarry(state, env_state, obs, zeros, jnp.zeros((num_envs,), jnp.int32))

    def chunk_one(carry: DriverCarry, run_key, chunk_index, start_step, length):
        keys = jax.random.split(jax.random.fold_in(run_key, chunk_index), (length, 3))

        def body(c: DriverCarry, xs):
            k, step = xs
            action, agent_state = deep_step.act(agent, c.agent, c.obs, k[0], step)
            obs, env_state, reward, terminated, truncated, info = jax.vmap(env.step, (0, 0, 0, None))(
                jax.random.split(k[1], num_envs), c.env_state, action, env_params
            )
            reward = reward.astype(jnp.float32)
            tr = Transition(c.obs, action, reward, terminated, truncated, info["final_observation"])
            agent_state, metrics = deep_step.observe(agent, agent_state, tr, k[2], step)
            done = jnp.logical_or(terminated, truncated)
            ret = c.episode_return + reward
            length_ = c.episode_length + 1
            out = dict(metrics=metrics, done=done, episode_return=ret, episode_length=length_)
            new = DriverCarry(
                agent_state, env_state, obs, jnp.where(done, 0.0, ret), jnp.where(done, 0, length_)
            )
            return new, out

        steps = start_step + jnp.arange(length)
        carry, outs = jax.lax.scan(body, carry, (keys, steps))
        params = agent.learner.actor_params(carry.agent.learner)
        return carry, _chunk_summary(outs, agent, start_step + length, params)

    if single_seed:  # no seed axis inside the program (plain matmuls instead of batched ones)
        add = lambda tree: jax.tree.map(lambda x: x[None], tree)  # noqa: E731

        def init(keys):
            return add(init_one(keys[0]))

        def run(carry, run_keys, chunk_index, start_step, length):
            carry, summary = chunk_one(jax.tree.map(lambda x: x[0], carry), run_keys[0], chunk_index, start_step, length)
            return add(carry), add(summary)

        return jit_once(init), jit(run, static_argnums=(4,))
    # Seeds run one after another (lax.map), each as the single-seed program, rather than
    # vmapped: XLA's batched matmuls on a CPU were slower than the seeds in turn (10 DQN seeds:
    # 15.4 s per 10k-step chunk vmapped), and a seed's numbers then do not depend on how many
    # seeds share its device.
    def init(keys):
        return jax.lax.map(init_one, keys)

    def run(carry, run_keys, chunk_index, start_step, length):
        return jax.lax.map(lambda ck: chunk_one(ck[0], ck[1], chunk_index, start_step, length), (carry, run_keys))
    if len(devices) > 1:  # the seeds split over the devices, each device runs its share
        from jax.sharding import Mesh, PartitionSpec

        mesh, seeds_axis, replicated = Mesh(np.array(devices), ("seeds",)), PartitionSpec("seeds"), PartitionSpec()
        init = jax.shard_map(init, mesh=mesh, in_specs=seeds_axis, out_specs=seeds_axis, check_vma=False)
        run = jax.shard_map(
            run, mesh=mesh, in_specs=(seeds_axis, seeds_axis, replicated, replicated, None),
            out_specs=seeds_axis, check_vma=False,
        )
    return jit_once(init), jit(run, static_argnums=(4,))


def make_greedy_evaluator(agent: DeepAgent, env: Any, env_params: Any, max_steps: int):
    """``evaluate(params_per_seed, key, episodes) -> (seeds, episodes)`` greedy returns (jitted)."""

    def episode(params, key):
        k_reset, k_steps = jax.random.split(key)
        obs, state = env.reset(k_reset, env_params)

        def body(c, k):
            obs, state, ret, alive = c
            action = agent.greedy_action(params, obs[None])[0]
            obs, state, reward, terminated, truncated, _ = env.step(k, state, action, env_params)
            ret = ret + jnp.where(alive, reward, 0.0)
            alive = jnp.logical_and(alive, jnp.logical_not(jnp.logical_or(terminated, truncated)))
            return (obs, state, ret, alive), None

        init = (obs, state, jnp.zeros(()), jnp.ones((), bool))
        (_, _, ret, _), _ = jax.lax.scan(body, init, jax.random.split(k_steps, max_steps))
        return ret

    def per_seed(params, key, episodes):
        return jax.vmap(episode, (None, 0))(params, jax.random.split(key, episodes))

    return jit(jax.vmap(per_seed, (0, 0, None)), static_argnums=(2,))


def _derive_keys_impl(seed, seeds: int):
    """Seed i of ``seeds`` gets key i of split(PRNGKey(seed), seeds), cut into (init, run) keys."""
    seed_keys = jax.random.split(jax.random.PRNGKey(seed), seeds)
    both = jax.vmap(jax.random.split)(seed_keys)
    return both[:, 0], both[:, 1]


_derive_keys = jit_once(_derive_keys_impl, static_argnums=1)


_DRIVER_CACHE: dict = {}
_OBS_CACHE: dict = {}
_EVAL_CACHE: dict = {}
_DRIVER_CACHE_SIZE = 8


def _cached_jax_driver(algo: str, config: Any, handle: Any, total_env_steps: int, single_seed: bool = False,
                       seeds: int = 1):
    """Reuse the compiled programs of an identical earlier run (same algo, config, env, length):
    repeated runs, restores and sweeps over seeds then skip compilation."""
    devices = () if single_seed else tuple(seed_devices(seeds))
    key = (algo, config, handle.name, total_env_steps, single_seed, len(devices), _options_key())
    if handle.name is None:
        key = None
    if key is not None and key in _DRIVER_CACHE:
        return _DRIVER_CACHE[key]
    agent = build_agent(algo, config, handle.spec, total_env_steps)
    entry = (agent, *make_jax_driver(agent, handle.jax_env, handle.jax_params, config.num_envs, single_seed, devices))
    if key is not None:
        if len(_DRIVER_CACHE) >= _DRIVER_CACHE_SIZE:
            _DRIVER_CACHE.pop(next(iter(_DRIVER_CACHE)))
        _DRIVER_CACHE[key] = entry
    return entry


# ----------------------------------------------------------------------------------------------
# env resolution


@dataclass
class EnvHandle:
    kind: str  # "jax" or "gymnasium"
    name: str | None  # a name that rebuilds it ("CartPole-v1", "gymnasium:CartPole-v1"), None for objects
    spec: EnvSpec
    jax_env: Any = None
    jax_params: Any = None
    gym_env: Any = None  # the gymnasium.Env object, when one was given


def resolve_env(env: Any) -> EnvHandle:
    if isinstance(env, EnvHandle):
        return env
    if isinstance(env, str):
        if env.startswith("gymnasium:"):
            from qlearn.train.host import make_single

            gym_id = env[len("gymnasium:"):]
            return EnvHandle("gymnasium", env, EnvSpec.from_gymnasium(make_single(gym_id, None), env))
        jenv, params = jax_envs.make_jax_env(env)
        return EnvHandle("jax", env, EnvSpec.from_gymnax(jenv, params, env), jenv, params)
    if isinstance(env, jax_envs.JaxEnv):
        # a name rebuilds it when it has no arguments; otherwise it is an object (env= on load)
        return EnvHandle("jax", None if env.kwargs else env.name, EnvSpec.from_gymnax(env.env, env.params, repr(env)),
                         env.env, env.params)
    try:
        import gymnasium
    except ImportError:  # pragma: no cover
        gymnasium = None
    if gymnasium is not None and isinstance(env, gymnasium.Env):
        label = getattr(getattr(env, "spec", None), "id", None) or type(env).__name__
        return EnvHandle("gymnasium", None, EnvSpec.from_gymnasium(env, label), gym_env=env)
    raise QLearnError(
        "env must be a JAX env name such as 'CartPole-v1' (or qlearn.make of one), 'gymnasium:ID' or a gymnasium.Env, "
        f"got {type(env).__name__}."
    )


# ----------------------------------------------------------------------------------------------
# the trainer


def _float(x: Any) -> float | None:
    x = float(x)
    return None if math.isnan(x) else x


class DeepTrainer:
    """Chunked training of a deep agent over ``seeds`` seeds.

    ``run_chunk() -> dict`` runs one chunk (``chunk_steps`` env steps per seed) and returns its
    metrics; ``done``; ``step`` (env steps per seed so far); ``checkpoint(dir)``;
    ``DeepTrainer.restore(dir, env=None)``; ``result() -> DeepRun``; ``train()`` runs to the end.
    """

    def __init__(
        self,
        env: Any,
        algo: str = "dqn",
        *,
        steps: int | None = None,
        seeds: int = 1,
        seed: int = 0,
        callback: Callable[[Any, dict], Any] | None = None,
        chunk_steps: int | None = None,
        **hyperparameters: Any,
    ) -> None:
        prepare_for_deep(seeds if isinstance(seeds, int) else 1)  # before anything starts the backend (qlearn.backend)
        if steps is None:
            steps = hyperparameters.pop("n_timesteps", None)
        else:
            hyperparameters.pop("n_timesteps", None)
        if steps is None:
            raise QLearnError("steps must be given for deep algorithms (env steps per seed), got None.")
        self.steps = check_range("steps", steps, 1, integer=True)
        self.seeds = check_range("seeds", seeds, 1, integer=True)
        self.seed = check_range("seed", seed, 0, integer=True)
        chunk_steps = DEFAULT_CHUNK_STEPS if chunk_steps is None else chunk_steps
        self.chunk_steps = check_range("chunk_steps", chunk_steps, 1, integer=True)
        if callback is not None and not callable(callback):
            raise QLearnError(f"callback must be callable or None, got {callback!r}.")
        self.callback = callback
        self.algo = algo
        self.config = make_config(algo, hyperparameters)
        self.env = resolve_env(env)
        self.num_envs = self.config.num_envs
        # Equal chunks, so one compiled program serves the whole run: the run is rounded up to
        # a whole number of chunks (by less than one vector step per chunk).
        total_vec = -(-self.steps // self.num_envs)
        num_chunks = -(-total_vec // max(self.chunk_steps // self.num_envs, 1))
        self.vec_chunk = -(-total_vec // num_chunks)
        self.total_vec_steps = self.vec_chunk * num_chunks
        self.agent = build_agent(algo, self.config, self.env.spec, self.total_vec_steps * self.num_envs)
        self.vec_step = 0
        self.chunk_index = 0
        self.metrics: list[dict] = []
        self._returns: list[list[np.ndarray]] = [[] for _ in range(self.seeds)]
        self._lengths: list[list[np.ndarray]] = [[] for _ in range(self.seeds)]
        self.wall_seconds = 0.0
        self.stopped = False
        init_keys, self.run_keys = _derive_keys(self.seed, self.seeds)
        if self.env.kind == "jax":
            # one seed compiles without the seed axis (≈ 20 % faster here); its numbers differ
            # in the last bits from seed 0 of a multi-seed run
            self.agent, self._init, self._run = _cached_jax_driver(
                algo, self.config, self.env, self.total_vec_steps * self.num_envs, self.seeds == 1, self.seeds
            )
            self.carry = self._init(init_keys)
            self.host = None
        else:
            from qlearn.train.host import HostDriver

            self.host = HostDriver(self.agent, self.env, self.seeds, self.num_envs, self.seed)
            self.carry = self.host.init(init_keys)

    # -- progress ------------------------------------------------------------------------------
    @property
    def step(self) -> int:
        """Env steps per seed done so far."""
        return self.vec_step * self.num_envs

    @property
    def done(self) -> bool:
        return self.stopped or self.vec_step >= self.total_vec_steps

    def run_chunk(self) -> dict:
        if self.done:
            raise QLearnError(f"training is finished ({self.step} of {self.steps} steps); nothing left to run.")
        start = time.perf_counter()
        length = min(self.vec_chunk, self.total_vec_steps - self.vec_step)
        if self.host is None:
            carry, summary = self._run(self.carry, self.run_keys, self.chunk_index, self.vec_step, length)
            summary = jax.device_get(summary)
        else:
            carry, summary = self.host.run(self.carry, self.run_keys, self.chunk_index, self.vec_step, length)
        if not bool(np.all(summary["finite"])):
            bad = [i for i in range(self.seeds) if not summary["finite"][i]]
            raise QLearnError(
                f"training diverged between env steps {self.step} and {(self.vec_step + length) * self.num_envs}: "
                f"the loss or the network weights became NaN or infinite (seed index {bad[0]}); "
                "lower learning_rate or set max_grad_norm."
            )
        self.carry = carry
        self.vec_step += length
        self.chunk_index += 1
        chunk_returns = []
        for s in range(self.seeds):
            done = np.asarray(summary["done"][s])
            self._returns[s].append(np.asarray(summary["episode_return"][s])[done])
            self._lengths[s].append(np.asarray(summary["episode_length"][s])[done])
            chunk_returns.append(self._returns[s][-1])
        self.wall_seconds += time.perf_counter() - start
        all_returns = np.concatenate(chunk_returns) if chunk_returns else np.zeros(0)
        # whatever the learner reports (mean over the chunk's rounds, then over seeds), the
        # actor's schedules, the episodes; per seed too
        learned = {k: np.asarray(v) for k, v in summary["learner"].items()}
        metrics = {
            "chunk": self.chunk_index,  # 1-based, as the tabular trainer and the CLI count
            "step": self.step,
            **{k: _float(np.nanmean(v)) if np.any(np.isfinite(v)) else None for k, v in learned.items()},
            **{k: _float(np.mean(v)) for k, v in summary["exploration"].items()},
            "episodes": int(all_returns.size),
            "return_mean": _float(all_returns.mean()) if all_returns.size else None,
            "return_per_seed": [_float(r.mean()) if r.size else None for r in chunk_returns],
            **{f"{k}_per_seed": [_float(x) for x in v] for k, v in learned.items()},
            "wall_seconds": self.wall_seconds,
        }
        self.metrics.append(metrics)
        if self.callback is not None and self.callback(self, metrics) is False:
            self.stopped = True
        return metrics

    def train(self) -> DeepRun:
        while not self.done:
            self.run_chunk()
        return self.result()

    def run(self, callback: Callable[[Any, dict], Any] | None = None) -> DeepRun:
        """Train to the end (``callback(trainer, metrics)`` after each chunk; False stops)."""
        if callback is not None:
            if not callable(callback):
                raise QLearnError(f"callback must be callable or None, got {callback!r}.")
            self.callback = callback
        return self.train()

    @classmethod
    def load_run(cls, directory, meta: dict, arrays: dict) -> DeepRun:
        """The run in a checkpoint directory (``qlearn.load``)."""
        return load_deep(directory)

    # -- results -------------------------------------------------------------------------------
    def episode_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rets = [np.concatenate(r) if r else np.zeros(0, np.float32) for r in self._returns]
        lens = [np.concatenate(x) if x else np.zeros(0, np.int32) for x in self._lengths]
        counts = np.array([r.size for r in rets], np.int64)
        width = int(counts.max()) if counts.size else 0
        R = np.full((self.seeds, width), np.nan, np.float32)
        L = np.full((self.seeds, width), -1, np.int64)
        for s in range(self.seeds):
            R[s, : counts[s]] = rets[s]
            L[s, : counts[s]] = lens[s]
        return R, L, counts

    def result(self) -> DeepRun:
        R, L, counts = self.episode_arrays()
        params = jax.device_get(self.agent.learner.actor_params(self.carry.agent.learner))
        return DeepRun(
            algo=self.algo,
            config=config_dict(self.config),
            env=self.env.name,
            env_spec=self.env.spec,
            seeds=self.seeds,
            seed=self.seed,
            steps=self.step,
            params=params,
            episode_returns=R,
            episode_lengths=L,
            num_episodes=counts,
            metrics=list(self.metrics),
            wall_seconds=self.wall_seconds,
            _env_handle=self.env,
        )

    # -- checkpoints ---------------------------------------------------------------------------
    def _meta(self) -> dict:
        return {
            "kind": "deep",
            "content": "trainer",
            "deep_format": DEEP_FORMAT,
            "algo": self.algo,
            "config": config_dict(self.config),
            "env": self.env.name,
            "driver": self.env.kind,
            "env_spec": self.env.spec.to_json(),
            "seeds": self.seeds,
            "seed": self.seed,
            "steps": self.steps,
            "step": self.step,
            "vec_step": self.vec_step,
            "chunk_index": self.chunk_index,
            "chunk_steps": self.chunk_steps,
            "metrics": self.metrics,
            "wall_seconds": self.wall_seconds,
        }

    def checkpoint(self, directory) -> None:
        """Save everything needed to resume: params, optimizer state, target params, replay buffer,
        env state (JAX envs), RNG keys, step and the episodes so far."""
        R, L, counts = self.episode_arrays()
        carry = self.carry if self.host is None else self.carry.agent
        arrays = flatten_tree(carry, "carry/")
        arrays.update({"run_keys": np.asarray(self.run_keys), "returns": R, "lengths": L, "counts": counts})
        if self.host is not None:  # the envs themselves are rebuilt by replaying their actions
            arrays.update({
                "host/actions": self.host.action_log(), "host/obs": np.asarray(self.carry.obs),
                "host/episode_return": self.carry.episode_return, "host/episode_length": self.carry.episode_length,
            })
        save_checkpoint(directory, self._meta(), arrays)

    @classmethod
    def restore(cls, directory, env: Any = None, callback=None) -> DeepTrainer:
        """Rebuild a trainer from :meth:`checkpoint`; pass ``env`` when it was an object."""
        meta, arrays = load_checkpoint(directory)
        prepare_for_deep(int(meta.get("seeds", 1)))
        if meta.get("kind") != "deep" or meta.get("content") != "trainer":
            raise QLearnError(f"'{directory}' holds no deep-training checkpoint.")
        if env is None:
            env = meta["env"]
            if env is None:
                raise QLearnError("this checkpoint was trained on a gymnasium.Env object; pass env= to restore it.")
        hp = dict(meta["config"])
        trainer = cls(
            env, meta["algo"], steps=meta["steps"], seeds=meta["seeds"], seed=meta["seed"],
            callback=callback, chunk_steps=meta["chunk_steps"], **hp,
        )
        if meta.get("deep_format", 1) == 1 and trainer.agent.upgrade_v1 is not None:
            prefix = "carry/agent/" if trainer.host is None else "carry/"
            arrays = trainer.agent.upgrade_v1(dict(arrays), prefix, int(meta["vec_step"]))
        if trainer.host is None:
            trainer.carry = jax.tree.map(jnp.asarray, unflatten_tree(trainer.carry, arrays, "carry/"))
        else:
            agent = jax.tree.map(jnp.asarray, unflatten_tree(trainer.carry.agent, arrays, "carry/"))
            trainer.carry = trainer.carry._replace(agent=agent)
            if "host/actions" in arrays:  # older checkpoints: the envs simply start afresh
                trainer.carry = trainer.host.replay(trainer.carry, arrays["host/actions"], arrays["host/obs"])._replace(
                    episode_return=np.array(arrays["host/episode_return"]),
                    episode_length=np.array(arrays["host/episode_length"]),
                )
        trainer.run_keys = jnp.asarray(arrays["run_keys"])
        trainer.vec_step = int(meta["vec_step"])
        trainer.chunk_index = int(meta["chunk_index"])
        trainer.metrics = list(meta["metrics"])
        trainer.wall_seconds = float(meta["wall_seconds"])
        for s in range(trainer.seeds):
            n = int(arrays["counts"][s])
            trainer._returns[s] = [arrays["returns"][s, :n]]
            trainer._lengths[s] = [arrays["lengths"][s, :n]]
        return trainer


def _spec_from_meta(meta: dict) -> EnvSpec:
    """The env spec a checkpoint recorded; checkpoints before the env spec stored ``env_info``
    (observation shape and dtype, number of discrete actions)."""
    if "env_spec" in meta:
        return EnvSpec.from_json(meta["env_spec"])
    info = meta["env_info"]
    return EnvSpec(tuple(info["obs_shape"]), info["obs_dtype"], Discrete(int(info["num_actions"])), meta.get("env"))


# ----------------------------------------------------------------------------------------------
# the result


@dataclass
class DeepRun:
    """The result of deep training: network params per seed, episodes, metrics.

    ``params`` is the online network's parameter pytree with a leading seed axis (numpy);
    ``episode_returns`` / ``episode_lengths`` are (seeds, E) padded with NaN / -1;
    ``metrics`` has one dict per chunk (step, loss, q_mean, epsilon, episodes, return_mean, ...).
    """

    algo: str
    config: dict
    env: str | None
    env_spec: EnvSpec
    seeds: int
    seed: int
    steps: int
    params: Any
    episode_returns: np.ndarray
    episode_lengths: np.ndarray
    num_episodes: np.ndarray
    metrics: list = field(default_factory=list)
    wall_seconds: float = 0.0
    _env_handle: Any = field(default=None, repr=False)
    _cache: dict = field(default_factory=dict, repr=False)

    kind = "deep"

    # -- acting --------------------------------------------------------------------------------
    def _agent(self) -> DeepAgent:
        if "agent" not in self._cache:
            config = make_config(self.algo, self.config)
            self._cache["agent"] = build_agent(self.algo, config, self.env_spec, max(self.steps, 1))
        return self._cache["agent"]

    def _seed_params(self, seed_index: int):
        seed_index = check_range("seed_index", seed_index, 0, self.seeds - 1, integer=True)
        return jax.tree.map(lambda x: x[seed_index], self.params)

    def _on_obs(self, name: str, obs: Any, seed_index: int) -> np.ndarray:
        """The agent's jitted function ``name`` (greedy_action, q_values) on one observation or a
        batch of them."""
        obs = np.asarray(obs, dtype=self.env_spec.obs_dtype)
        shape = self.env_spec.obs_shape
        if obs.shape == shape:
            single = True
            obs = obs[None]
        elif obs.shape[1:] == shape:
            single = False
        else:
            raise QLearnError(
                f"obs must have shape {shape} or (batch, {', '.join(map(str, shape))}), got {obs.shape}."
            )
        fun = getattr(self._agent(), name)
        if fun is None:
            raise QLearnError(f"{self.algo} has no Q-values to show; use predict(obs) for its actions.")
        key = (name, self.algo, make_config(self.algo, self.config), self.env_spec, _options_key())
        if key not in _OBS_CACHE:
            if len(_OBS_CACHE) >= _DRIVER_CACHE_SIZE:
                _OBS_CACHE.pop(next(iter(_OBS_CACHE)))
            _OBS_CACHE[key] = jit(fun)
        out = np.asarray(_OBS_CACHE[key](self._seed_params(seed_index), obs))
        return out[0] if single else out

    def q_values(self, obs: Any, seed_index: int = 0) -> np.ndarray:
        """Q-values for one observation (actions,) or a batch (batch, actions)."""
        return self._on_obs("q_values", obs, seed_index)

    def predict(self, obs: Any, seed_index: int = 0) -> Any:
        """The agent's greedy action for one observation or a batch (an int, or an int array, for
        Discrete actions)."""
        a = self._on_obs("greedy_action", obs, seed_index)
        return int(a) if a.ndim == 0 and np.issubdtype(a.dtype, np.integer) else a

    # -- evaluation ----------------------------------------------------------------------------
    def evaluate(self, episodes: int | None = None, seed: int | None = None) -> np.ndarray:
        """Greedy returns, shape (seeds, episodes) numpy (20 episodes unless told)."""
        return evaluate_deep(self, 20 if episodes is None else episodes, seed=seed)

    # -- saving --------------------------------------------------------------------------------
    def save(self, directory) -> None:
        meta = {
            "kind": "deep",
            "content": "run",
            "deep_format": DEEP_FORMAT,
            "algo": self.algo,
            "config": self.config,
            "env": self.env,
            "env_spec": self.env_spec.to_json(),
            "seeds": self.seeds,
            "seed": self.seed,
            "steps": self.steps,
            "step": self.steps,
            "metrics": self.metrics,
            "wall_seconds": self.wall_seconds,
        }
        arrays = flatten_tree(self.params, "params/")
        arrays.update(
            {"returns": self.episode_returns, "lengths": self.episode_lengths, "counts": self.num_episodes}
        )
        save_checkpoint(directory, meta, arrays)


def load_deep(directory, env: Any = None) -> DeepRun:
    """Load a :class:`DeepRun` saved by ``DeepRun.save`` or a ``DeepTrainer.checkpoint``."""
    meta, arrays = load_checkpoint(directory)
    prepare_for_deep(int(meta.get("seeds", 1)))
    if meta.get("kind") != "deep":
        raise QLearnError(f"'{directory}' holds a {meta.get('kind')!r} checkpoint, not a deep run.")
    if meta.get("content") == "trainer":
        return DeepTrainer.restore(directory, env=env).result()
    run = DeepRun(
        algo=meta["algo"], config=meta["config"], env=meta["env"], env_spec=_spec_from_meta(meta),
        seeds=int(meta["seeds"]), seed=int(meta["seed"]), steps=int(meta["steps"]), params=None,
        episode_returns=arrays["returns"], episode_lengths=arrays["lengths"], num_episodes=arrays["counts"],
        metrics=list(meta["metrics"]), wall_seconds=float(meta["wall_seconds"]),
    )
    agent = run._agent()
    keys = jax.ShapeDtypeStruct((run.seeds, 2), jnp.uint32)
    template = jax.eval_shape(jax.vmap(lambda k: agent.learner.actor_params(agent.learner.init(k))), keys)  # structure only
    run.params = unflatten_tree(template, arrays, "params/")
    if env is not None:
        run._env_handle = resolve_env(env)
    return run


def evaluate_deep(run: DeepRun, episodes: int = 20, seed: int | None = None) -> np.ndarray:
    """Greedy returns of every seed's network: numpy (seeds, episodes)."""
    episodes = check_range("episodes", episodes, 1, integer=True)
    eval_seed = run.seed + 1_000_003 if seed is None else check_range("seed", seed, 0, integer=True)
    handle = run._env_handle
    if handle is None:
        if run.env is None:
            raise QLearnError("this run was trained on a gymnasium.Env object; load it with env= to evaluate it.")
        handle = run._env_handle = resolve_env(run.env)
    if handle.kind == "jax":
        key = (run.algo, make_config(run.algo, run.config), handle.name, _options_key())
        if key not in _EVAL_CACHE:
            max_steps = int(getattr(handle.jax_params, "max_steps_in_episode", 1000))
            if len(_EVAL_CACHE) >= _DRIVER_CACHE_SIZE:
                _EVAL_CACHE.pop(next(iter(_EVAL_CACHE)))
            _EVAL_CACHE[key] = make_greedy_evaluator(run._agent(), handle.jax_env, handle.jax_params, max_steps)
        keys = jax.random.split(jax.random.PRNGKey(eval_seed), run.seeds)
        return np.asarray(_EVAL_CACHE[key](run.params, keys, episodes))
    from qlearn.train.host import evaluate_gymnasium

    return evaluate_gymnasium(run, handle, episodes, eval_seed)


def train_deep(
    env: Any,
    algo: str = "dqn",
    *,
    steps: int | None = None,
    seeds: int = 1,
    seed: int = 0,
    callback: Callable[[Any, dict], Any] | None = None,
    chunk_steps: int | None = None,
    **hyperparameters: Any,
) -> DeepRun:
    """Train a deep Q-agent; see the module docstring. Returns a :class:`DeepRun`."""
    trainer = DeepTrainer(
        env, algo, steps=steps, seeds=seeds, seed=seed, callback=callback, chunk_steps=chunk_steps,
        **hyperparameters,
    )
    return trainer.train()
