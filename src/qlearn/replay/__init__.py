"""Replay buffers as pure functions over a state pytree (flashbax style): uniform, prioritized,
and the rollout of an on-policy learner; ``bundle.Replay`` is what the deep drivers use."""

from qlearn.replay import prioritized, rollout, uniform
from qlearn.replay.bundle import Replay
from qlearn.replay.prioritized import PrioritizedState
from qlearn.replay.rollout import RolloutState
from qlearn.replay.uniform import UniformState

__all__ = ["PrioritizedState", "Replay", "RolloutState", "UniformState", "prioritized", "rollout", "uniform"]
