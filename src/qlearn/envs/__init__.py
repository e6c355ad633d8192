"""Environments: finite MDPs as data, built-in grid worlds and classics, Gymnasium interop."""

from qlearn.envs.classic import MaximizationBias, RiverSwim
from qlearn.envs.finite import FiniteEnv, FiniteState
from qlearn.envs.grid import GridWorld, parse_grid
from qlearn.envs.gymnasium import FiniteGymnasiumEnv, from_gymnasium, make_gymnasium
from qlearn.envs.protocol import GRID_ACTIONS, GRID_ARROWS, FiniteEnvironment, GridLayout
from qlearn.envs.registry import list_envs, make, register
from qlearn.envs.tabular import TabularMDP
from qlearn.envs.taxi import Taxi

__all__ = [
    "FiniteEnv", "FiniteState", "FiniteEnvironment", "FiniteGymnasiumEnv", "GRID_ACTIONS", "GRID_ARROWS",
    "GridLayout", "GridWorld", "MaximizationBias", "RiverSwim", "TabularMDP", "Taxi", "from_gymnasium",
    "list_envs", "make", "make_gymnasium", "parse_grid", "register",
]
