"""Terminal drawings of grid policies and values, checked character by character."""

import numpy as np

from qlearn.envs.protocol import GridLayout
from qlearn.viz.text import render_policy, render_policy_table, render_q_table, render_values


def intro_layout() -> GridLayout:
    kind = np.array([list("S..G"), list(".-.."), list("...."), list("....")])
    return GridLayout(np.arange(16).reshape(4, 4), kind, np.array([[0, 0, 0, 1], [0, -1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]], float))


def test_policy_arrows_start_goal_and_penalty():
    policy = np.array([3, 3, 3, 0, 0, 0, 0, 0, 1, 1, 2, 2, 0, 0, 0, 0])
    text = render_policy(intro_layout(), policy)
    assert text.splitlines()[:4] == [
        "[→] →  →  G",
        " ↑ (↑) ↑  ↑",
        " ↓  ↓  ←  ←",
        " ↑  ↑  ↑  ↑",
    ]
    assert "start" in text and "G goal" in text and "penalty -1" in text


def test_walls_holes_and_missing_states():
    kind = np.array([list("S#H"), list("..G")])
    soc = np.array([[0, -1, 2], [3, 4, 5]])
    layout = GridLayout(soc, kind, np.zeros((2, 3)))
    text = render_policy(layout, np.array([1, 0, 0, 3, 3, 0]))
    assert text.splitlines()[:2] == ["[↓] #  H", " →  →  G"]
    assert "# wall" in text and "H hole" in text


def test_king_move_arrows():
    kind = np.array([list("S.G")])
    layout = GridLayout(np.arange(3).reshape(1, 3), kind, np.zeros((1, 3)))
    arrows = ("↑", "↓", "←", "→", "↖", "↗", "↙", "↘")
    assert render_policy(layout, np.array([7, 5, 0]), arrows=arrows).splitlines()[0] == "[↘] ↗  G"


def test_values_grid():
    v = np.linspace(0, 1.5, 16)
    lines = render_values(intro_layout(), v, digits=1).splitlines()
    assert lines[0].split() == ["0.0", "0.1", "0.2", "G"]
    assert lines[3].split()[-1] == "1.5"


def test_q_table_marks_the_best_action_and_skips_terminals():
    q = np.zeros((16, 4))
    q[0] = [0.1, 0.2, 0.3, 0.9]
    text = render_q_table(q, layout=intro_layout())
    rows = text.splitlines()
    assert rows[0].split() == ["state", "up", "down", "left", "right"]
    assert rows[1].split() == ["(0,0)", "0.100", "0.200", "0.300", "0.900*"]
    assert not any(r.startswith("(0,3)") for r in rows)  # the goal: no decision there
    assert len(rows) == 1 + 15


def test_policy_table_for_mdps_without_a_grid():
    assert render_policy_table(np.array([1, 0]), action_names=("left", "right")) == "  0: right    1: left"
