"""GridWorld dynamics step by step, layouts, parsing and validation."""

import numpy as np
import pytest

from qlearn.envs import GridWorld, make, parse_grid
from qlearn.errors import QLearnError

UP, DOWN, LEFT, RIGHT = 0, 1, 2, 3
INTRO = [[0, 0, 0, 1], [0, -1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]]


def outcomes(env, cell, action):
    """{(row, col): (prob, reward, terminates)} of one move."""
    m = env.to_mdp()
    s = env.state_of(*cell)
    out = {}
    for s2 in np.flatnonzero(m.transitions[s, action] > 0):
        out[env.cell_of(s2)] = (
            round(float(m.transitions[s, action, s2]), 12),
            float(m.rewards[s, action, s2]),
            bool(m.terminates[s, action, s2]),
        )
    return out


def test_introduction_world_semantics():
    env = make("gridworld")
    assert (env.num_states, env.num_actions) == (16, 4)
    assert outcomes(env, (0, 0), UP) == {(0, 0): (1.0, 0.0, False)}  # clipped at the edge
    assert outcomes(env, (0, 0), LEFT) == {(0, 0): (1.0, 0.0, False)}
    assert outcomes(env, (0, 0), RIGHT) == {(0, 1): (1.0, 0.0, False)}
    assert outcomes(env, (0, 1), DOWN) == {(1, 1): (1.0, -1.0, False)}  # the -1 cell does not end it
    assert outcomes(env, (0, 2), RIGHT) == {(0, 3): (1.0, 1.0, True)}  # positive cell ends it
    assert outcomes(env, (3, 3), DOWN) == {(3, 3): (1.0, 0.0, False)}
    m = env.to_mdp()
    assert m.terminal[3] and m.initial[0] == 1.0
    assert env.state_of(2, 1) == 2 * 4 + 1


def test_accepts_lists_arrays_and_strings():
    a = GridWorld(INTRO)
    b = GridWorld(np.array(INTRO))
    c = GridWorld("0,0,0,1;0,-1,0,0;0,0,0,0;0,0,0,0")
    d = GridWorld("0 0 0 1\n0 -1 0 0\n\n0 0 0 0\n0 0 0 0\n")
    for e in (b, c, d):
        np.testing.assert_array_equal(e.to_mdp().transitions, a.to_mdp().transitions)
        np.testing.assert_array_equal(e.to_mdp().rewards, a.to_mdp().rewards)


def test_parse_grid_and_from_file(tmp_path):
    np.testing.assert_array_equal(parse_grid("1, 2;3 ,4"), [[1, 2], [3, 4]])
    np.testing.assert_array_equal(parse_grid("# a comment\n0 1\n2 3\n"), [[0, 1], [2, 3]])
    csv = tmp_path / "g.csv"
    csv.write_text("0,0,0,1\n0,-1,0,0\n0,0,0,0\n0,0,0,0\n")
    env = GridWorld.from_file(csv, time_limit=9)
    assert env.to_mdp().time_limit == 9
    np.testing.assert_array_equal(env.grid, INTRO)
    with pytest.raises(QLearnError, match="cannot read grid file"):
        GridWorld.from_file(tmp_path / "missing.txt")


@pytest.mark.parametrize(
    "grid,match",
    [
        ([[0, 0], [0]], "same length"),
        ("0,0;0", "same length"),
        ("0,x;0,1", "not a number"),
        ([["a", 1], [0, 0]], "numeric"),
        ([], "at least one row"),
        (np.zeros((2, 2, 2)), "2-dimensional"),
        (5, "list of rows"),
        ([[0, float("inf")]], "finite"),
    ],
)
def test_bad_grids(grid, match):
    with pytest.raises(QLearnError, match=match):
        GridWorld(grid)


def test_validation_errors():
    with pytest.raises(QLearnError, match="outside the 4x4 grid"):
        GridWorld(INTRO, start=(4, 0))
    with pytest.raises(QLearnError, match="is a wall"):
        GridWorld(INTRO, walls=[(0, 0)])
    with pytest.raises(QLearnError, match="is terminal"):
        GridWorld(INTRO, start=(0, 3))
    with pytest.raises(QLearnError, match="is a cliff"):
        GridWorld(INTRO, cliffs=[(0, 0)])
    with pytest.raises(QLearnError, match="no goal or terminal cell can be reached"):
        GridWorld(INTRO, walls=[(0, 1), (1, 0)], time_limit=10)
    with pytest.raises(QLearnError, match="give a time_limit"):
        GridWorld([[0, 0], [0, -1]])
    GridWorld([[0, 0], [0, -1]], time_limit=5)  # fine with a time limit
    GridWorld([[0, 0], [0, -1]], continuing=True)  # or declared continuing
    with pytest.raises(QLearnError, match="slip must be a probability"):
        GridWorld(INTRO, slip=1.5)
    with pytest.raises(QLearnError, match="slip_mode"):
        GridWorld(INTRO, slip=0.1, slip_mode="diagonal")
    with pytest.raises(QLearnError, match="either slippery=True or slip"):
        GridWorld(INTRO, slip=0.1, slippery=True)
    with pytest.raises(QLearnError, match="wind must be a list of 4 integers"):
        GridWorld(INTRO, wind=[1, 2])
    with pytest.raises(QLearnError, match="wind must be a list"):
        GridWorld(INTRO, wind=["a", "b", "c", "d"])
    with pytest.raises(QLearnError, match=r"\(row, col\) pairs"):
        GridWorld(INTRO, walls=[(1, 1, 1)])
    with pytest.raises(QLearnError, match="list of"):
        GridWorld(INTRO, walls=5)
    with pytest.raises(QLearnError, match="both a wall and a terminal"):
        GridWorld(INTRO, walls=[(0, 3)])
    with pytest.raises(QLearnError, match="both a wall and a cliff"):
        GridWorld(INTRO, walls=[(2, 2)], cliffs=[(2, 2)])
    with pytest.raises(QLearnError, match="both terminal and a cliff"):
        GridWorld(INTRO, goals=[(3, 3)], cliffs=[(3, 3)])
    with pytest.raises(QLearnError, match="step_reward must be a finite number"):
        GridWorld(INTRO, step_reward="x")
    with pytest.raises(QLearnError, match="edge_reward"):
        GridWorld(INTRO, edge_reward=float("nan"))
    with pytest.raises(QLearnError, match="jumps entries"):
        GridWorld(INTRO, jumps={(0, 1): 5})
    with pytest.raises(QLearnError, match="time_limit"):
        GridWorld(INTRO, time_limit=0)


def test_walls_block_moves():
    env = GridWorld(INTRO, walls=[(0, 1)])
    assert outcomes(env, (0, 0), RIGHT) == {(0, 0): (1.0, 0.0, False)}
    assert env.layout().kind[0, 1] == "#" and env.layout().state_of_cell[0, 1] == -1


def test_slip_other_directions():
    env = GridWorld([[0, 0, 0], [0, 0, 0], [0, 0, 1]], start=(1, 1), slip=0.3)
    out = outcomes(env, (1, 1), RIGHT)
    assert out[(1, 2)][0] == pytest.approx(0.7)
    for cell in [(0, 1), (2, 1), (1, 0)]:
        assert out[cell][0] == pytest.approx(0.1)


def test_slippery_is_frozenlake_perpendicular_thirds():
    env = GridWorld([[0, 0, 0], [0, 0, 0], [0, 0, 1]], start=(1, 1), slippery=True)
    out = outcomes(env, (1, 1), UP)
    assert {c: p for c, (p, _, _) in out.items()} == pytest.approx({(0, 1): 1 / 3, (1, 0): 1 / 3, (1, 2): 1 / 3})
    corner = outcomes(env, (0, 0), LEFT)  # left and up both bump: stay 2/3, down 1/3
    assert {c: p for c, (p, _, _) in corner.items()} == pytest.approx({(0, 0): 2 / 3, (1, 0): 1 / 3})


def test_slip_mean_reward_when_two_moves_land_on_same_cell():
    env = GridWorld([[0, 0, 0], [0, 0, 0], [0, 0, 1]], start=(0, 0), slip=0.5, edge_reward=-1.0)
    out = outcomes(env, (0, 0), UP)  # up (p .5) and left (p 1/6) go off-grid: stay, -1
    assert out[(0, 0)][0] == pytest.approx(0.5 + 1 / 6) and out[(0, 0)][1] == pytest.approx(-1.0)


def test_cliff_teleports_to_start_without_ending():
    env = make("cliffwalking")
    assert outcomes(env, (3, 0), RIGHT) == {(3, 0): (1.0, -100.0, False)}
    assert outcomes(env, (2, 5), DOWN) == {(3, 0): (1.0, -100.0, False)}
    assert outcomes(env, (2, 11), DOWN) == {(3, 11): (1.0, -1.0, True)}
    assert outcomes(env, (2, 3), UP) == {(1, 3): (1.0, -1.0, False)}
    kinds = env.layout().kind
    assert kinds[3, 0] == "S" and kinds[3, 11] == "G" and set(kinds[3, 1:11]) == {"C"}


def test_wind_uses_the_current_column():
    env = make("windy-gridworld")
    # Sutton & Barto Ex. 6.5: from (3,5) (wind 1) moving right lands one row up, in column 6
    assert outcomes(env, (3, 5), RIGHT) == {(2, 6): (1.0, -1.0, False)}
    # from (3,6) (wind 2) moving right -> (1,7), not the goal
    assert outcomes(env, (3, 6), RIGHT) == {(1, 7): (1.0, -1.0, False)}
    assert outcomes(env, (0, 7), UP) == {(0, 7): (1.0, -1.0, False)}  # clipped at the top
    assert outcomes(env, (4, 7), UP) == {(1, 7): (1.0, -1.0, False)}
    assert outcomes(env, (4, 8), LEFT) == {(3, 7): (1.0, -1.0, True)}  # wind 1 in column 8 -> goal


def test_king_moves():
    env = make("windy-gridworld", king_moves=True)
    assert env.num_actions == 8 and len(env.action_names) == 8
    assert outcomes(env, (3, 0), 7) == {(4, 1): (1.0, -1.0, False)}  # down-right, no wind in col 0
    assert outcomes(env, (3, 0), 4) == {(2, 0): (1.0, -1.0, False)}  # up-left clipped at the edge


def test_jumps_and_edge_reward_sutton_barto_3_5():
    env = make("sutton-barto-3.5")
    for a in range(4):
        assert outcomes(env, (0, 1), a) == {(4, 1): (1.0, 10.0, False)}
        assert outcomes(env, (0, 3), a) == {(2, 3): (1.0, 5.0, False)}
    assert outcomes(env, (0, 0), UP) == {(0, 0): (1.0, -1.0, False)}
    assert outcomes(env, (2, 2), UP) == {(1, 2): (1.0, 0.0, False)}
    np.testing.assert_allclose(env.to_mdp().initial, np.full(25, 1 / 25))


def test_sutton_barto_4_1_layout():
    env = make("sutton-barto-4.1")
    m = env.to_mdp()
    assert m.terminal[0] and m.terminal[15] and m.terminal.sum() == 2
    assert (m.initial > 0).sum() == 14
    assert outcomes(env, (0, 1), LEFT) == {(0, 0): (1.0, -1.0, True)}


def test_frozenlake_layout_and_rewards():
    env = make("frozenlake-4x4")
    kinds = env.layout().kind
    assert "".join(kinds[1]) == ".H.H" and kinds[0, 0] == "S" and kinds[3, 3] == "G"
    nonslip = make("frozenlake-4x4", slippery=False)
    assert outcomes(nonslip, (3, 2), RIGHT) == {(3, 3): (1.0, 1.0, True)}
    assert outcomes(nonslip, (0, 1), DOWN) == {(1, 1): (1.0, 0.0, True)}  # hole: ends with 0


def test_intro_layout_kinds_and_text_render():
    env = make("gridworld")
    lay = env.layout()
    assert lay.shape == (4, 4)
    assert lay.kind[0, 0] == "S" and lay.kind[0, 3] == "G" and lay.kind[1, 1] == "-"
    assert lay.values[1, 1] == -1
    assert env.render_text(5).splitlines()[1] == ".A.."


def test_multiple_start_cells():
    env = GridWorld(INTRO, start=[(0, 0), (3, 3)])
    m = env.to_mdp()
    assert m.initial[0] == m.initial[15] == 0.5
    assert env.spec["kwargs"]["start"] == [[0, 0], [3, 3]]


def test_parse_grid_needs_text():
    with pytest.raises(QLearnError, match="must be a string"):
        parse_grid(5)
