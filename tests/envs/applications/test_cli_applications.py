"""One command shows baseline, learner and optimum: ``qlearn solve`` and ``qlearn train`` on an
application env print the classical policies' exact values beside the optimum, at the env's own
discount, and refuse a bad parameter with one sentence."""

from __future__ import annotations

import pytest


def test_solve_prints_the_baselines_beside_the_optimum(cli):
    r = cli("solve", "inventory", "--env-arg", "fixed_cost=10", "--json")
    assert r.code == 0, r.err
    out = r.json()
    assert out["gamma"] == 0.99  # the env's own
    assert out["baselines"]["(s,S)"] == pytest.approx(out["optimal_value"], rel=1e-8)
    assert out["baselines"]["base-stock"] < out["optimal_value"] - 100
    text = cli("solve", "american-put").out
    assert "exercise-at-maturity" in text and "% below the optimum" in text and "4.484498" in text


def test_train_prints_the_learner_between_the_baselines_and_the_optimum(cli):
    r = cli("train", "optimal-execution", "--steps", "30000", "--seeds", "2", "--alpha", "poly:0.8", "--quiet",
            "--no-plots", "--out", "run")
    assert r.code == 0, r.err
    assert "twap" in r.out and "almgren-chriss" in r.out and "q-learning (mean over seeds)" in r.out
    import qlearn as ql

    run = ql.load("run")
    summary = run.exact_summary()
    assert summary["gamma"] == 1.0 and set(summary["baselines"]) == {"twap", "almgren-chriss"}


def test_a_bad_parameter_is_one_sentence_and_exit_2(cli):
    r = cli("solve", "american-put", "--env-arg", "strike=0")
    assert r.code == 2 and "strike must be a number in (0.0, inf]" in r.err and "Traceback" not in r.err


def test_solve_lqr_prints_the_riccati_gain(cli):
    r = cli("solve", "lqr", "--json")
    assert r.code == 0, r.err
    out = r.json()
    assert out["gamma"] == 0.99 and out["K"][0] == pytest.approx([2.6527, 2.4228], abs=1e-4)
    assert out["optimal_value"] == pytest.approx(-2.90917, abs=1e-5)
