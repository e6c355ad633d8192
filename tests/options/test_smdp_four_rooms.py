"""SMDP-Q with the primitives against V* on four rooms (issue 31, item 2): what a user should
expect, at a small budget (``benchmarks/smdp_four_rooms.py`` has the curves to 40,000 episodes).

Start (1, 1), γ = 0.9, ε = 0.1, seeds=4, seed=4. SMDP-Q updates Q(s, o) only where o started, so
the values of the primitive route in the upper-left room are learned only at the cells the agent
reached by primitive decisions; with the constant α = 0.1 most of them are never updated for
thousands of episodes, and the greedy option policy takes the hallway option from the start, whose
value is the hallway-only optimum 0.0793 (14.8 % below V*). A step size that starts large and
decays over the budget (``linear:0.5,0.01,1``) gets the primitive route learned.

Measured (2-core VM; `benchmarks/results/smdp_four_rooms.json`): α = 0.1, 2,000 episodes: gap
0.148 in every seed, 60–80 % of the room's cells with the best primitive's Q still 0; linear
α, 10,000 episodes: gap 0.005–0.069 (mean 0.040), 'right' at the start in every seed,
max |Q − Q*| over the primitives at the start 0.001–0.007.
"""

import numpy as np
import pytest

import qlearn as ql

GAMMA = 0.9
KW = dict(algo="smdp-q", options="hallway", primitives=True, seeds=4, seed=4, gamma=GAMMA, epsilon=0.1)


@pytest.fixture(scope="module")
def four_rooms():
    env = ql.make("four-rooms")
    oracle = ql.solve(env, gamma=GAMMA, options="hallway", primitives=True)
    return env, ql.solve(env, gamma=GAMMA).value, oracle


def test_with_a_decaying_step_size_smdp_q_ends_near_v_star(four_rooms):
    env, v_star, oracle = four_rooms
    run = ql.train(env, episodes=10_000, alpha="linear:0.5,0.01,1", **KW)
    gap = (v_star - run.evaluate(exact=True, gamma=GAMMA)) / v_star
    assert np.all(gap < 0.08) and gap.mean() < 0.06, gap  # measured 0.005–0.069, mean 0.040
    start = env.state_of(1, 1)
    assert [oracle.options.names[c] for c in run.greedy_choices()[:, start]] == ["right"] * 4
    prims = slice(8, 12)
    err = np.abs(run.q[:, start, prims] - oracle.q[start, prims]).max(axis=1)
    assert np.all(err < 0.01), err  # measured 0.001–0.007 (Q* there 0.086–0.093)


def test_with_the_constant_default_step_size_smdp_q_stays_on_the_hallway_route(four_rooms):
    env, v_star, oracle = four_rooms
    hallway_only = ql.solve(env, gamma=GAMMA, options="hallway").value  # 0.0793081, 14.8 % below V*
    run = ql.train(env, episodes=2000, alpha=0.1, **KW)
    values = run.evaluate(exact=True, gamma=GAMMA)
    np.testing.assert_allclose(values, hallway_only, rtol=2e-3)  # measured: the gap is 0.148 in every seed
    start = env.state_of(1, 1)
    assert [oracle.options.names[c] for c in run.greedy_choices()[:, start]] == ["room 0 -> hallway 3,6"] * 4
    # why: the primitive route's values were never learned (Q still its initial 0) in most of the room
    room = [env.state_of(*c) for c in env.rooms[0]]
    best = 8 + np.argmax(oracle.q[room, 8:], axis=1)
    untrained = (run.q[:, room, best] == 0.0).mean(axis=1)
    assert np.all(untrained >= 0.5), untrained  # measured 0.60–0.80
