"""A PettingZoo ``ParallelEnv`` as the marl family's host loop sees it (``qlearn.train.marl.host``).

``PettingZooEnv`` wraps one env (or a factory of them, one per seed): its agents, their sizes
(every agent the same ``Discrete`` action space and observation size; a ``Discrete``
observation becomes a one-hot), the global state (``env.state()`` where the env has one, else
the agents' observations side by side) and the most steps an episode lasts. ``from_name``
builds it from ``"pettingzoo:MODULE"`` or ``"pettingzoo:GAME"`` (``qlearn.envs.games.pettingzoo``).
Needs the ``multiagent`` extra.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np

from qlearn.errors import QLearnError


def _space_size(space) -> int:
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        return int(space.n)
    if isinstance(space, spaces.Box):
        return int(np.prod(space.shape))
    raise QLearnError(f"marl algorithms need Box or Discrete observations, got {space}.")


def _flat(space, x) -> np.ndarray:
    from gymnasium import spaces

    if isinstance(space, spaces.Discrete):
        out = np.zeros(int(space.n), np.float32)
        out[int(x) - int(space.start)] = 1.0
        return out
    return np.asarray(x, np.float32).reshape(-1)


class PettingZooEnv:
    """A PettingZoo ``ParallelEnv`` (a factory of them, one per seed) as the host loop sees it."""

    host = True

    def __init__(self, env: Any, name: str | None = None, factory=None):
        self.proto = env
        self.factory = factory or (lambda: copy.deepcopy(env))
        self.spec_name = name
        self.name = name or getattr(env, "metadata", {}).get("name", type(env).__name__)
        self.agents = list(env.possible_agents)

    @classmethod
    def from_name(cls, name: str) -> PettingZooEnv:
        from qlearn.envs.games.pettingzoo import parallel_env_factory

        make = parallel_env_factory(name)
        return cls(make(), name, factory=make)

    @classmethod
    def from_env(cls, env: Any) -> PettingZooEnv:
        """A ParallelEnv object; one made by ``qlearn.make("pettingzoo:...")`` keeps its name (so a
        checkpoint of its run restores by name) and is rebuilt by name per seed, others are copied."""
        from qlearn.envs.games.pettingzoo import NAME_ATTRIBUTE

        name = getattr(env, NAME_ATTRIBUTE, None)
        return cls.from_name(name) if isinstance(name, str) else cls(env)

    def check(self, algo: str) -> None:
        from gymnasium import spaces

        if len(self.agents) < 2:
            raise QLearnError(f"{algo} needs at least 2 agents; '{self.name}' has {len(self.agents)}.")
        acts = [self.proto.action_space(a) for a in self.agents]
        if not all(isinstance(s, spaces.Discrete) for s in acts) or len({int(s.n) for s in acts}) != 1:
            raise QLearnError(f"{algo} needs every agent to have the same Discrete action space; '{self.name}' has "
                              f"{', '.join(str(s) for s in acts)}.")
        sizes = {_space_size(self.proto.observation_space(a)) for a in self.agents}
        if len(sizes) != 1:
            raise QLearnError(f"{algo} needs every agent's observation to have the same size; '{self.name}' has "
                              f"sizes {sorted(sizes)}.")

    def sizes(self) -> tuple[int, int, int, int]:
        """(agents, actions per agent, observation size, global state size): the learners' Problem."""
        env = self.factory()
        env.reset(seed=0)
        n = len(self.agents)
        d = _space_size(self.proto.observation_space(self.agents[0]))
        state = self._state(env, np.zeros((n, d), np.float32))
        return n, int(self.proto.action_space(self.agents[0]).n), d, int(state.size)

    def observations(self, obs: dict) -> np.ndarray:
        d = _space_size(self.proto.observation_space(self.agents[0]))
        out = np.zeros((len(self.agents), d), np.float32)
        for i, a in enumerate(self.agents):
            if a in obs:
                out[i] = _flat(self.proto.observation_space(a), obs[a])
        return out

    @staticmethod
    def _state(env, obs: np.ndarray) -> np.ndarray:
        try:
            return np.asarray(env.state(), np.float32).reshape(-1)
        except (NotImplementedError, AttributeError):
            return obs.reshape(-1)

    def episode_bound(self) -> int | None:
        """The most steps an episode lasts, where the env says: a game export's time limit or
        longest episode (``qlearn.envs.coop.longest_episode``), else the env's ``max_cycles`` (MPE's)."""
        from qlearn.envs.coop import longest_episode

        game = getattr(self.proto, "game", None)
        if game is not None:
            bound, limit = longest_episode(game), getattr(self.proto, "limit", None)
            return limit if bound is None else bound if limit is None else min(bound, limit)
        cycles = getattr(getattr(self.proto, "unwrapped", self.proto), "max_cycles", None)
        return int(cycles) if isinstance(cycles, int) and cycles > 0 else None
