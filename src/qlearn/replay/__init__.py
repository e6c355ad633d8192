"""Replay buffers as pure functions over a state pytree (flashbax style): uniform and prioritized."""

from qlearn.replay import prioritized, uniform
from qlearn.replay.prioritized import PrioritizedState
from qlearn.replay.uniform import UniformState

__all__ = ["PrioritizedState", "UniformState", "prioritized", "uniform"]
