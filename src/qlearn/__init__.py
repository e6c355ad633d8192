"""qlearn: the Q-learning family done right, fast, and checked against the truth."""

from __future__ import annotations

from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError

__version__ = "0.1.0"

__all__ = ["QLearnError", "TabularMDP", "__version__"]
