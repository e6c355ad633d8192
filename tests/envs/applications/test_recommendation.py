"""``recommendation``: RecSim's long-term satisfaction model made finite — the choice model and
one click by hand, the decomposition SlateQ relies on holding exactly, and the optimum above the
myopic recommender."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.applications import Recommendation, baseline_values
from qlearn.errors import QLearnError


def test_the_choice_model_and_one_click_by_hand():
    env = ql.make("recommendation")
    assert list(env.clickbait) == [0.0, 0.25, 0.5, 0.75, 1.0, 0.0] and env.num_actions == 15
    a = env.action_names.index("0+4")  # kale and chocolate side by side
    z = np.exp(0.0) + np.exp(2.0) + np.exp(2.0 * 0.5)
    np.testing.assert_allclose(env.choice[a, [0, 4, 6]], [1 / z, np.exp(2.0) / z, np.exp(1.0) / z])
    mdp = env.to_mdp()
    s = int(np.argmax(mdp.initial))  # npe 0, no click yet
    # clicking kale (doc 0) moves npe to 0.7·0 − 2(0 − ½) = 1, halfway between the points 2/3 and 4/3
    lo, hi = env.index(6, 0), env.index(7, 0)
    assert env.npe[6] == pytest.approx(2 / 3) and env.npe[7] == pytest.approx(4 / 3)
    np.testing.assert_allclose(mdp.transitions[s, a, [lo, hi]], [0.5 / z, 0.5 / z])
    assert mdp.rewards[s, a, lo] == pytest.approx(4.0 / (1 + np.exp(-1.0)))  # σ(1)·kale_mean
    assert mdp.transitions[s, a, s] == pytest.approx(np.exp(1.0) / z) and mdp.rewards[s, a, s] == 0.0  # no click


def test_slate_values_decompose_over_the_clicked_document_exactly():
    """Q*(s, A) = Σ_i P(i | A)·Q̄*(s, i), Q̄*(s, i) the value of the user clicking i: the
    assumption of SlateQ (Ie et al. 2019, Proposition 1) holds in this env."""
    env = ql.make("recommendation")
    sol = ql.solve(env)
    D = env.num_docs
    qbar = np.zeros((env.num_states, D + 1))
    for b in range(len(env.npe)):
        for last in range(D + 1):
            s = env.index(b, last)
            for doc in range(D):
                new = env.memory * env.npe[b] - 2 * (env.clickbait[doc] - 0.5)
                qbar[s, doc] = env.engagement(doc, new) + env.gamma * sum(
                    w * sol.v[env.index(nb, doc)] for nb, w in env._interpolate(new))
            qbar[s, D] = env.gamma * sol.v[env.index(b, D)]
    choice, _ = env.slate_model()
    np.testing.assert_allclose(qbar @ choice.T, sol.q, atol=1e-9)


def test_the_optimum_shows_less_clickbait_than_the_myopic_recommender():
    env = ql.make("recommendation")
    sol = ql.solve(env)
    values = baseline_values(env, env.gamma)
    assert values["random"] < values["myopic"] < sol.value - 4  # 22.0 < 31.0 < 35.9
    myopic = env.baselines()["myopic"]
    for b in range(len(env.npe)):  # at every satisfaction level the optimum shows less clickbait
        s = env.index(b, env.num_docs)
        mean_c = [env.clickbait[list(env.slates[p[s]])].mean() for p in (sol.policy, myopic)]
        assert mean_c[0] <= mean_c[1]
        if env.npe[b] >= -1.0:  # from a neutral user up, strictly: 0.12 against 0.38 at npe 0
            assert mean_c[0] < mean_c[1]


@pytest.mark.parametrize("kwargs, words", [
    (dict(slate=7), "slate"),
    (dict(memory=1.0), r"memory must be a number in \[0\.0, 1\.0\), got 1\.0"),
    (dict(choc_mean=0), r"choc_mean must be a number in \(0\.0"),
    (dict(bins=1), "bins"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        Recommendation(**kwargs)
