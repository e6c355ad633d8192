"""Taxi (Dietterich 2000, "Hierarchical Reinforcement Learning with the MAXQ Value Function
Decomposition", JAIR 13), built in numpy to match Gymnasium's ``Taxi-v4`` (``Taxi-v3`` before
Gymnasium 1.3) ``P`` table exactly (``gymnasium/envs/toy_text/taxi.py``, dry dynamics).

5x5 grid with walls, four pick-up/drop-off locations R(0,0), G(0,4), Y(4,0), B(4,3).
State = ``((taxi_row * 5 + taxi_col) * 5 + passenger_location) * 4 + destination`` (500
states; passenger location 4 = in the taxi). Actions (Gymnasium's order): 0 south, 1 north,
2 east, 3 west, 4 pickup, 5 dropoff. Rewards: -1 per step, +20 for a successful drop-off
(which ends the episode), -10 for an illegal pickup or drop-off. Dropping the passenger at
another of the four locations is legal (-1) and leaves them there. Start: uniform over the 300
states with the passenger at a location other than the destination. Time limit 200.
Termination is per transition (the ``(S, A, S)`` form), exactly as in Gymnasium's ``P``.
"""

from __future__ import annotations

import numpy as np

from qlearn.envs.finite import FiniteEnv
from qlearn.envs.tabular import TabularMDP

MAP = [
    "+---------+",
    "|R: | : :G|",
    "| : | : : |",
    "| : : : : |",
    "| | : | : |",
    "|Y| : |B: |",
    "+---------+",
]
LOCS = [(0, 0), (0, 4), (4, 0), (4, 3)]
TAXI_ACTIONS = ("south", "north", "east", "west", "pickup", "dropoff")


def encode(row: int, col: int, pass_loc: int, dest: int) -> int:
    return ((row * 5 + col) * 5 + pass_loc) * 4 + dest


def decode(s: int) -> tuple[int, int, int, int]:
    s, dest = divmod(int(s), 4)
    s, pass_loc = divmod(s, 5)
    row, col = divmod(s, 5)
    return row, col, pass_loc, dest


def taxi_mdp(time_limit: int | None = 200, name: str = "taxi") -> TabularMDP:
    """The Taxi MDP as arrays."""
    desc = np.asarray(MAP, dtype="c")
    S, A = 500, 6
    P = np.zeros((S, A, S))
    R = np.zeros((S, A, S))
    T = np.zeros((S, A, S), dtype=bool)
    init = np.zeros(S)
    for row in range(5):
        for col in range(5):
            for p in range(5):
                for d in range(4):
                    s = encode(row, col, p, d)
                    if p < 4 and p != d:
                        init[s] += 1
                    for a in range(A):
                        nr, nc, np_, rew, term = row, col, p, -1.0, False
                        if a == 0:
                            nr = min(row + 1, 4)
                        elif a == 1:
                            nr = max(row - 1, 0)
                        elif a == 2:
                            if desc[1 + row, 2 * col + 2] == b":":
                                nc = min(col + 1, 4)
                        elif a == 3:
                            if desc[1 + row, 2 * col] == b":":
                                nc = max(col - 1, 0)
                        elif a == 4:
                            if p < 4 and (row, col) == LOCS[p]:
                                np_ = 4
                            else:
                                rew = -10.0
                        else:
                            if p == 4 and (row, col) == LOCS[d]:
                                np_, rew, term = d, 20.0, True
                            elif p == 4 and (row, col) in LOCS:
                                np_ = LOCS.index((row, col))
                            else:
                                rew = -10.0
                        s2 = encode(nr, nc, np_, d)
                        P[s, a, s2] = 1.0
                        R[s, a, s2] = rew
                        T[s, a, s2] = term
    init /= init.sum()
    return TabularMDP(P, R, terminal=T, initial=init, time_limit=time_limit, name=name)


class Taxi(FiniteEnv):
    """Gymnasium's Taxi as a :class:`FiniteEnv` (see the module docstring)."""

    action_names = TAXI_ACTIONS

    def __init__(self, time_limit: int | None = 200, name: str = "taxi"):
        super().__init__(taxi_mdp(time_limit, name), name=name, spec={"name": "taxi", "kwargs": {"time_limit": time_limit}})

    def render_text(self, s: int) -> str:
        row, col, p, d = decode(s)
        out = [list(line) for line in MAP]
        out[1 + row][2 * col + 1] = "T" if p == 4 else "t"
        where = "in taxi" if p == 4 else "RGYB"[p]
        return "\n".join("".join(line) for line in out) + f"\npassenger: {where}, destination: {'RGYB'[d]}\n"
