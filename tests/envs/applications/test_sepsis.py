"""``icu-sepsis``: the published values (Choudhary, Gupta & Thomas 2024: random 0.78, expert
0.78, optimal 0.88) from the package's shipped dynamics, and one sentence without the package."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError

HAVE_SEPSIS = importlib.util.find_spec("icu_sepsis") is not None


@pytest.mark.skipif(not HAVE_SEPSIS, reason="needs the apps extra (icu-sepsis)")
def test_the_papers_three_values():
    from qlearn.envs.applications import baseline_values

    env = ql.make("icu-sepsis")
    assert (env.num_states, env.num_actions, env.gamma) == (716, 25, 1.0)
    solution = ql.solve(env)
    values = baseline_values(env, env.gamma)
    assert solution.value == pytest.approx(0.8751, abs=1e-4)
    assert values["random"] == pytest.approx(0.7801, abs=1e-4)
    assert values["expert"] == pytest.approx(0.7818, abs=1e-4)
    assert round(solution.value, 2) == 0.88 and round(values["random"], 2) == round(values["expert"], 2) == 0.78
    np.testing.assert_allclose(env.baselines()["expert"].sum(1), 1.0)


def test_without_the_package_one_sentence(monkeypatch):
    from qlearn.envs.applications import sepsis

    monkeypatch.setattr(sepsis.importlib.util, "find_spec", lambda name: None)
    with pytest.raises(QLearnError, match=r'pip install "qlearn\[apps\]"'):
        ql.make("icu-sepsis")
