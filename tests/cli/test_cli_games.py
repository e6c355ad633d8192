"""``qlearn solve GAME`` and ``qlearn train GAME --algo minimax-q|iql``."""

import json
from pathlib import Path

import numpy as np
import pytest
from test_cli_errors import assert_one_sentence

import qlearn as ql


def test_solve_matrix_games(cli):
    data = cli("solve", "biased-rps", "--json").json()
    np.testing.assert_allclose(data["row"], [1 / 16, 10 / 16, 5 / 16], atol=1e-12)
    data = cli("solve", "chicken", "--json").json()
    assert len(data["nash"]) == 3
    np.testing.assert_allclose(data["correlated"]["utilitarian"]["values"], [5.25, 5.25], atol=1e-8)
    text = cli("solve", "chicken").out
    assert "utilitarian  5.2500, 5.2500" in text and "swerve" in text


@pytest.mark.heavy
def test_solve_soccer_by_shapley(cli):
    data = cli("solve", "littman-soccer", "--json").json()
    assert data["value"][0] == pytest.approx(0.0, abs=1e-9) and data["num_states"] == 763


@pytest.mark.heavy
def test_train_minimax_q_on_soccer_reports_exploitability(cli):
    r = cli("train", "littman-soccer", "--algo", "minimax-q", "--steps", "5000", "--seeds", "2", "--json",
            "--out", "soccer")
    assert r.code == 0, r.err
    data = r.json()
    assert data["game_value"][0] == pytest.approx(0.0, abs=1e-9)
    run = ql.load("soccer")
    np.testing.assert_allclose(data["exploitability"], run.exploitability().gain, atol=1e-12)
    assert json.loads(Path("soccer/config.json").read_text())["algo_kind"] == "games"
    ev = cli("eval", "soccer", "--json").json()
    assert ev["mode"] == "sampled" and ev["exploitability"] == data["exploitability"]  # the extras in either mode
    assert cli("eval", "soccer", "--exact", "--json").json()["greedy_value"] == run.evaluate(exact=True).tolist()


@pytest.mark.parametrize("args, fragments", [
    (("train", "chicken", "--algo", "minimax-q"), ("needs a two-player zero-sum game", "chicken")),
    (("train", "gridworld", "--algo", "iql"), ("need a Markov game", "gridworld")),
    (("train", "chicken", "--algo", "iql", "--opponent", "nobody"), ("Unknown opponent 'nobody'",)),
])
def test_bad_game_input_is_one_sentence(cli, args, fragments):
    r = cli(*args, "--out", "nothing")
    assert_one_sentence(r, *fragments)
    assert not Path("nothing").exists()


def test_train_h_dqn_on_the_chain_runs_its_tabular_twin(cli):
    r = cli("train", "hdqn-chain", "--algo", "h-dqn", "--episodes", "200", "--seeds", "2", "--json", "--no-plots")
    assert r.code == 0, r.err
    assert r.json()["algo"] == "h-q"


def test_sweep_h_dqn_on_the_chain_sweeps_its_tabular_twin(cli):
    r = cli("sweep", "hdqn-chain", "--algo", "h-dqn", "--episodes", "100", "--seeds", "2", "--grid", "gamma=0.9,1",
            "--json", "--no-plots")
    assert r.code == 0, r.err
    assert r.json()["algo"] == "h-q"
