"""What an environment looks like to the rest of qlearn.

JAX environments follow gymnax 1.0: ``reset(key, params) -> (obs, state)`` and
``step(key, state, action, params) -> (obs, state, reward, terminated, truncated, info)``.
Finite environments also expose ``num_states``, ``num_actions`` and ``to_mdp()``; grid worlds
additionally describe their layout with :class:`GridLayout` so plots can draw them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from qlearn.envs.tabular import TabularMDP

# Action order used by every grid world: 0 up, 1 down, 2 left, 3 right (the introduction's).
GRID_ACTIONS = ("up", "down", "left", "right")
GRID_ARROWS = ("↑", "↓", "←", "→")


@dataclass(frozen=True)
class GridLayout:
    """How a grid world's states sit on the grid (for plots and text rendering).

    ``state_of_cell[r, c]`` is the state index of a cell or -1 for a wall. ``kind[r, c]`` is one
    character: ``'.'`` free, ``'S'`` start, ``'G'`` goal (positive terminal), ``'H'`` hole or
    other negative terminal, ``'C'`` cliff, ``'#'`` wall, ``'-'`` a penalty cell that does not
    end the episode. ``values[r, c]`` is the reward written in the cell (0 where none).
    """

    state_of_cell: np.ndarray
    kind: np.ndarray
    values: np.ndarray

    @property
    def shape(self) -> tuple[int, int]:
        return self.state_of_cell.shape  # type: ignore[return-value]


@runtime_checkable
class FiniteEnvironment(Protocol):
    name: str

    @property
    def num_states(self) -> int: ...

    @property
    def num_actions(self) -> int: ...

    def to_mdp(self) -> TabularMDP: ...
