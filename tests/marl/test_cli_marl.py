"""``qlearn train two-step --algo qmix``, ``--resume``, ``qlearn eval``, ``qlearn list``, bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import qlearn as ql

FLAGS = ("--steps", "600", "--seeds", "2", "--net-arch", "16", "--batch-size", "16", "--learning-starts", "50",
         "--target-update-interval", "50", "--exploration-final-eps", "1", "--learning-rate", "0.005",
         "--no-plots", "--json")


@pytest.mark.heavy
def test_train_resume_eval(cli):
    r = cli("train", "two-step", "--algo", "qmix", *FLAGS, "--out", "run")
    assert r.code == 0, r.err
    data = r.json()
    assert data["optimal_return"] == 8.0 and len(data["greedy_return"]) == 2
    run = ql.load("run")
    np.testing.assert_array_equal(run.greedy_return(), data["greedy_return"])
    assert json.loads(Path("run/config.json").read_text())["algo_kind"] == "marl"
    ev = cli("eval", "run", "--json").json()
    assert ev["greedy_return"] == data["greedy_return"]
    again = cli("train", "--resume", "run", "--json")
    assert again.code == 0 and "complete" in again.err + again.out


def test_list_and_errors(cli):
    listing = cli("list").out
    for name in ("qmix", "vdn", "idqn", "two-step", "coop-corridor"):
        assert name in listing
    r = cli("train", "chicken", "--algo", "qmix", "--steps", "10")
    assert r.code == 2 and r.err.strip().count("\n") == 0 and "pays its agents differently" in r.err
    r = cli("train", "two-step", "--algo", "qmix", "--steps", "10", "--hypernet-layers", "3")
    assert r.code == 2 and "hypernet_layers must be an integer in [1, 2], got 3" in r.err
    r = cli("train", "two-step", "--algo", "vdn", "--mixing-embed-dim", "4")
    assert r.code == 2 and "--mixing-embed-dim" in r.err


def test_a_run_going_wrong_prints_one_warning_line(cli, monkeypatch):
    """A QLearnWarning from the trainer (here a stand-in for the value-bound check) reaches the
    CLI's user as one 'warning:' line on stderr, and the run still finishes."""
    from qlearn.train.marl import trainer as marl

    monkeypatch.setattr(marl, "value_bound_warning", lambda *a: "qmix's values ran away.")
    r = cli("train", "two-step", "--algo", "qmix", *FLAGS, "--out", "run")
    assert r.code == 0, r.err
    assert [line for line in r.err.splitlines() if "warning" in line.lower()] == ["warning: qmix's values ran away."]


def test_eval_samples_a_pettingzoo_run(cli):
    """``qlearn eval`` on a run without an exact oracle (a PettingZoo env) samples its greedy
    joint policy (it used to print nothing: the games' exact shortcut caught every marl run)."""
    r = cli("train", "pettingzoo:two-step", "--algo", "vdn", *FLAGS, "--out", "run")
    assert r.code == 0, r.err
    ev = cli("eval", "run", "--episodes", "5", "--json")
    assert ev.code == 0, ev.err
    data = ev.json()
    run = ql.load("run")
    assert data["mode"] == "sampled" and data["episodes"] == 5
    assert data["return_mean_per_seed"] == run.evaluate(5).tolist()
    assert set(run.evaluate_episodes(5).ravel()) <= {0.0, 1.0, 7.0, 8.0}  # the two-step game's payoffs
    text = cli("eval", "run", "--episodes", "5").out
    assert "Greedy policy over 5 episodes per seed: mean return" in text
    exact = cli("eval", "run", "--exact")
    assert exact.code == 2 and "has none" in exact.err and exact.err.strip().count("\n") == 0
