"""The hand-built soccer player (Littman 1994's third opponent, rules ours): its moves by hand,
and its exact win rates with Littman's test protocol (draw w.p. 0.1 per step)."""

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.games.soccer import hand_built_policy, soccer_states
from qlearn.errors import QLearnError
from qlearn.planning.games import shapley

import benchmark_scripts

N, S, E, W, STAND = range(5)
IDX = {s: i for i, s in enumerate(soccer_states())}


def _bench():
    return benchmark_scripts.load("soccer_minimax_q")


def _move(policy, a_cell, b_cell, ball):
    row = policy[IDX[(a_cell, b_cell, ball)]]
    assert row.max() == 1.0
    return int(np.argmax(row))


def test_hand_built_moves_by_hand():
    b = hand_built_policy(agent=1)
    assert _move(b, (2, 0), (1, 3), 1) == E  # in a goal row, the way is free: run for the goal
    assert _move(b, (1, 4), (1, 3), 1) == S  # A blocks: sidestep within the goal rows
    assert _move(b, (3, 3), (0, 2), 1) == S  # outside the goal rows: get into them first
    assert _move(b, (1, 3), (1, 0), 0) == E  # A carries the ball: get in front of it (1, 2)
    assert _move(b, (0, 2), (2, 1), 0) == N  # ... clipped to a goal row: (1, 1)
    assert _move(b, (1, 3), (1, 2), 0) == STAND  # in A's way already: wait for A to run into it
    a = hand_built_policy(agent=0)  # A is B mirrored
    assert _move(a, (1, 1), (2, 4), 0) == W
    assert b.shape == (763, 5) and np.allclose(b[-3:], 0.2)
    with pytest.raises(QLearnError, match="agent must be an integer in"):
        hand_built_policy(agent=2)


@pytest.mark.heavy
def test_hand_built_win_rates_are_sane():
    """P(A wins | a goal), exactly, as benchmarks/soccer_minimax_q.py computes its columns."""
    win_rate = _bench()._win_rate
    g = ql.make("littman-soccer")
    draw = ql.make("littman-soccer", draw_probability=0.1)
    goals = ql.envs.games.MarkovGame(draw.transitions, np.abs(draw.rewards), terminal=draw.terminal,
                                     initial=draw.initial)
    minimax = shapley(g, 0.9).policies[0][None]
    uniform = np.full((1, g.num_states, 5), 0.2)
    hand_b, hand_a = hand_built_policy(agent=1)[None], hand_built_policy(agent=0)[None]
    # the minimax policy beats the hand-built player in most decided games; uniform play almost never
    assert win_rate(draw, goals, minimax, hand_b)[0] == pytest.approx(0.7321, abs=2e-3)
    assert win_rate(draw, goals, uniform, hand_b)[0] == pytest.approx(0.0030, abs=1e-3)
    # the hand-built player against itself: the field is symmetric, 50%
    assert win_rate(draw, goals, hand_a, hand_b)[0] == pytest.approx(0.5, abs=1e-9)
