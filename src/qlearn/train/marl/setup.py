"""What a ``marl`` run is built from (as ``deep.setup`` for the deep family): the backend layout,
the env (a built-in cooperative game, a MarkovGame, ``pettingzoo:MODULE``, ``jaxmarl:NAME``), the
env check the CLI makes before it writes a file, the Config and the learner."""

from __future__ import annotations

from typing import Any


from qlearn.agents.marl.learner import MarlLearner, Problem
from qlearn.envs.coop import check_cooperative

MARL_FORMAT = 1


def prepare_for_marl(seeds: int = 1) -> bool:
    """One device with a one-thread pool (the seeds are vmapped inside one program), unless
    the backend runs already or the user chose a layout (``qlearn.backend``)."""
    from qlearn.backend import prepare_for_deep

    return prepare_for_deep(1)


def resolve_marl_env(env: Any) -> Any:
    """A name or an env object -> the game (built-in cooperative tasks, any MarkovGame) or the
    PettingZoo host env (``"pettingzoo:MODULE"``, a ``ParallelEnv``); one sentence otherwise."""
    if isinstance(env, str) and env.startswith("jaxmarl:"):
        from qlearn.envs.jaxmarl_adapter import JaxMarlEnv

        return JaxMarlEnv(env[len("jaxmarl:"):])
    if isinstance(env, str) and env.startswith("pettingzoo:"):
        from qlearn.envs.pettingzoo_adapter import PettingZooEnv

        return PettingZooEnv.from_name(env)
    if isinstance(env, str):
        from qlearn.envs.registry import make

        env = make(env)
    if hasattr(env, "possible_agents") and hasattr(env, "step") and not hasattr(env, "to_game"):
        from qlearn.envs.pettingzoo_adapter import PettingZooEnv

        return PettingZooEnv.from_env(env)
    return env


def check_marl_env(algo: str, config: Any, env: Any) -> None:
    """What the CLI checks before it writes a file: a cooperative multi-agent env (and, for
    recurrent agents, a bound on the length of the episodes they replay)."""
    recurrent = getattr(config, "agent", "mlp") == "rnn"
    if getattr(env, "host", False):
        env.check(algo)
        if recurrent:
            from qlearn.train.marl.host import host_episode_limit

            host_episode_limit(config, env)
        return
    if not getattr(env, "jax_marl", False):  # a JaxMARL env checked itself when it was built
        env = check_cooperative(algo, env)
    if recurrent:
        from qlearn.train.marl.episodes import episode_limit

        episode_limit(config, env)  # one sentence where no episode length bounds the replay


def learner_for(algo: str, config: Any, problem: Problem, total_steps: int) -> MarlLearner:
    from qlearn.agents.registry import get_algo

    return get_algo(algo).learner(config, problem, total_steps)


def make_config(algo: str, hyperparameters: dict) -> Any:
    from qlearn.agents.registry import make_config as registry_make_config

    return registry_make_config(algo, hyperparameters)
