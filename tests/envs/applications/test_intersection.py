"""``intersection``: one step of the queueing model by hand, the min-green and lost-time rules,
Webster's plan by hand, the fixed-time plan's exact value against a simulation, and the optimum
above the classical controllers."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.applications import Intersection, baseline_values
from qlearn.envs.applications.intersection import KEEP, SWITCH
from qlearn.errors import QLearnError


def test_one_green_step_by_hand():
    env = Intersection(cap=5, arrivals=(0.3, 0.2), saturation=0.9, min_green=2, lost_time=1)
    mdp = env.to_mdp()
    s = env.index(2, 1, 0, 2)  # queues (2, 1), approach 1 green for 2 steps: serving, free to switch
    nxt = env.index(1, 1, 0, 2)  # one leaves, nobody arrives (the clock stays at its cap)
    assert mdp.transitions[s, KEEP, nxt] == pytest.approx(0.9 * 0.7 * 0.8)
    assert mdp.transitions[s, KEEP, env.index(3, 2, 0, 2)] == pytest.approx(0.1 * 0.3 * 0.2)
    assert mdp.transitions[s, KEEP] @ mdp.rewards[s, KEEP] == pytest.approx(-(2 + 1 - 0.9 + 0.3 + 0.2))
    full = env.index(5, 0, 1, 2)  # queue 1 full and red: an arrival there is turned away at spillback_cost
    assert mdp.transitions[full, KEEP] @ mdp.rewards[full, KEEP] == pytest.approx(-(5 + 0.2 + 20.0 * 0.3))


def test_switching_waits_for_min_green_and_costs_the_lost_time():
    env = Intersection(cap=5, min_green=3, lost_time=2)
    mdp = env.to_mdp()
    assert not mdp.action_mask[env.index(2, 2, 0, 2), SWITCH] and mdp.action_mask[env.index(2, 2, 0, 3), SWITCH]
    s = env.index(2, 2, 0, 3)
    # right after the switch approach 2 is green but in its lost time: nobody leaves
    after = mdp.transitions[s, SWITCH].reshape(6, 6, 2, 4)
    assert after[:, :, 1, 1].sum() == pytest.approx(1.0)
    assert after[:, :2].sum() == 0 and after[:, :, :, :].sum(axis=(0, 2, 3))[1] == 0  # queue 2 cannot drop to 1


def test_webster_plan_by_hand():
    env = ql.make("intersection")
    # y = (1/3, 2/9), Y = 5/9, L = 2: C = (1.5·2 + 5)/(1 - 5/9) = 18; greens 16·(0.6, 0.4) + 1 lost step each
    assert env.webster_phases() == (11, 7)


def test_fixed_time_exact_value_matches_a_simulation_of_the_plan():
    env = Intersection(cap=6, arrivals=(0.25, 0.15), min_green=2)
    exact = baseline_values(env, env.gamma)["fixed-time"]
    d, rng = np.asarray(env.webster_phases()), np.random.default_rng(0)
    n, T, M = 4000, 900, env.clock_max
    q = np.zeros((n, 2), np.int64)
    g = np.zeros(n, np.int64)  # the green approach
    k = np.full(n, M)  # steps since the last switch (the env's clock, capped at M)
    c = np.zeros(n, np.int64)  # the plan's clock: steps into the phase
    total, rows = np.zeros(n), np.arange(n)
    for t in range(T):
        switch = (c + 1 >= d[g]) & (k >= env.min_green)
        g = np.where(switch, 1 - g, g)
        k = np.where(switch, 0, k)
        c = np.where(switch, 0, np.minimum(c + 1, d.max() - 1))
        dep = (k >= env.lost_time) & (rng.random(n) < 0.9)
        q[rows, g] = np.maximum(q[rows, g] - dep, 0)
        q[:, 0] = np.minimum(q[:, 0] + (rng.random(n) < 0.25), env.cap)
        q[:, 1] = np.minimum(q[:, 1] + (rng.random(n) < 0.15), env.cap)
        total -= env.gamma ** t * q.sum(1)
        k = np.minimum(k + 1, M)
    assert total.mean() == pytest.approx(exact, abs=4 * total.std() / np.sqrt(n))


def test_the_optimum_is_exhaustive_service():
    """Once the min green is over: keep the green until its queue is empty, then switch if anyone
    waits on the other side (a short green queue is cleared even against a longer red one)."""
    env = ql.make("intersection")
    policy = ql.solve(env).policy
    free = env.clock >= env.min_green
    green = np.where(env.phase == 0, env.q1, env.q2)
    red = np.where(env.phase == 0, env.q2, env.q1)
    exhaustive = np.where((green == 0) & (red > 0), SWITCH, KEEP)
    np.testing.assert_array_equal(policy[free], exhaustive[free])
    assert np.sum(free & (env.baselines()["max-pressure"] != policy)) == 90


def test_the_optimum_beats_max_pressure_which_beats_fixed_time():
    env = ql.make("intersection")
    optimum = ql.solve(env).value
    values = baseline_values(env, env.gamma)
    assert values["max-pressure"] == values["longest-queue-first"]  # equal saturation rates
    assert values["fixed-time"] < values["max-pressure"] < optimum
    unequal = Intersection(saturation=(0.9, 0.5), arrivals=(0.3, 0.15))
    policies = unequal.baselines()
    assert not np.array_equal(policies["max-pressure"], policies["longest-queue-first"])


@pytest.mark.parametrize("kwargs, words", [
    (dict(arrivals=(1.5, 0.2)), r"arrivals\[0\]"),
    (dict(arrivals=(0.1, 0.2, 0.3)), "arrivals must be one probability or two"),
    (dict(saturation=0.0), r"saturation\[0\] must be a number in \(0\.0, 1\.0\]"),
    (dict(min_green=0), "min_green"),
    (dict(cap=0), "cap"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        Intersection(**kwargs)


def test_an_oversaturated_intersection_has_no_webster_plan():
    env = Intersection(arrivals=(0.6, 0.5), cap=3)
    assert "fixed-time" not in baseline_values(env, env.gamma)
    with pytest.raises(QLearnError, match="exceed what the intersection can serve"):
        env.webster_phases()
