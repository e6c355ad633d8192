"""MAXQ-Q with pseudo-rewards (Dietterich 2000, §4.3 and Table 4): hand-computed updates of the
two completion tables, a pseudo-reward that changes which exit a subtask learns to take (the
threshold computed by hand), bit-identity with all-zero pseudo-rewards, validation, and a
checkpoint written before pseudo-rewards existed."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import qlearn as ql
from qlearn.errors import QLearnError
from qlearn.hierarchy import Hierarchy, Task, taxi_hierarchy

FIXTURES = Path(__file__).parent / "fixtures"
GAMMA = 0.9
LEFT, RIGHT, FINISH = 0, 1, 2


def corridor(pseudo_left: float | None, start: int = 3):
    """States 0..4 in a row and 5 (terminal). left/right move one cell for −1; 'finish' ends the
    episode from an end of the row, +10 at 0 and 0 at 4 (−5 and no move elsewhere). The subtask
    'leave' walks until it reaches an end (0 or 4); it gets the pseudo-reward ``pseudo_left`` for
    leaving at 0. The root chooses 'leave' and, at an end, 'finish'."""
    S, A = 6, 3
    P, R = np.zeros((S, A, S)), np.zeros((S, A, S))
    for s in range(5):
        for a, nxt in ((LEFT, max(s - 1, 0)), (RIGHT, min(s + 1, 4))):
            P[s, a, nxt], R[s, a, nxt] = 1.0, -1.0
        if s in (0, 4):
            P[s, FINISH, 5], R[s, FINISH, 5] = 1.0, 10.0 if s == 0 else 0.0
        else:
            P[s, FINISH, s], R[s, FINISH, s] = 1.0, -5.0
    P[5, :, 5] = 1.0
    terminal = np.eye(S, dtype=bool)[5]
    mdp = ql.TabularMDP(P, R, terminal=terminal, initial=np.eye(S)[start], time_limit=50, name="corridor")
    ends = np.isin(np.arange(S), [0, 4, 5])
    pseudo = None if pseudo_left is None else np.where(np.arange(S) == 0, pseudo_left, 0.0)
    zeros = np.zeros(S, np.int32)
    h = Hierarchy([
        Task("left", action=LEFT, abstraction=zeros), Task("right", action=RIGHT, abstraction=zeros),
        Task("finish", action=FINISH),
        Task("leave", children=("left", "right"), terminal=ends, pseudo_reward=pseudo),
        Task("root", children=("leave", "finish"), available={"finish": np.isin(np.arange(S), [0, 4])}),
    ], "root", S, A, name="corridor")
    return mdp, h


def tables_of(run):
    return {k: np.asarray(v)[0] for k, v in run.trainer.state.learner.tables.items()}


def test_hand_computed_updates_keep_the_pseudo_reward_out_of_c():
    """From state 1, α = 0.5, γ = 0.9, ε = 0, V = 0 at first, R̃_leave(0) = 10. Steps: left (to 0:
    leave ends), finish (+10), then, the next episode, left again (now no tie: Q̃ = −0.5 + 4.5)
    and finish."""
    mdp, h = corridor(10.0, start=1)
    run = ql.train(mdp, "maxq-q", hierarchy=h, steps=4, alpha=0.5, gamma=GAMMA, epsilon=0.0, q_init=0.0,
                   record_transitions=True, seed=2, seeds=1)  # seed 2 breaks the first tie to the left
    np.testing.assert_array_equal(run.transitions["action"][0], [LEFT, FINISH, LEFT, FINISH])
    names = run.trainer.learner.h.names
    leave, root, left, finish = (names.index(n) for n in ("leave", "root", "left", "finish"))
    t = tables_of(run)
    assert t["v"][left, 0] == pytest.approx(-0.75)  # 0 → −0.5 → −0.75
    assert t["v"][finish, 0] == pytest.approx(7.5)  # 0 → 5 → 7.5
    # leave ended in 0, where R̃ = 10: C̃'s target is γ R̃ = 9, twice: 0 → 4.5 → 6.75; C's is 0.
    assert t["c_tilde"][leave, 1, 0] == pytest.approx(6.75)
    assert t["c"][leave, 1, 0] == 0.0
    # The root's completion after leave (1 step from 1): 0.5 · 0.9 · V(root, 0), V(root, 0) = 0 then 5.
    assert t["c"][root, 1, 0] == pytest.approx(2.25)
    assert t["c_tilde"][root, 1, 0] == pytest.approx(2.25)
    # run.q at state 1: V(root, 1) = V(leave, 1) + C(root, 1, leave) = (−0.75 + 0) + 2.25 on the
    # greedy action; 'right' loses Q̃(leave, 1, left) − Q̃(leave, 1, right) = (−0.75 + 6.75) − 0;
    # finish is unavailable there.
    np.testing.assert_allclose(run.q[0, 1], [1.5, 1.5 - 6.0, -np.inf])


def exit_and_value(pseudo_left):
    mdp, h = corridor(pseudo_left)
    run = ql.train(mdp, "maxq-q", hierarchy=h, steps=6_000, seeds=2, alpha=0.5, gamma=GAMMA, epsilon=0.2, seed=1)
    return mdp, run, run.q[:, 3].argmax(axis=1), run.evaluate(exact=True)


def test_a_pseudo_reward_changes_which_exit_the_subtask_learns():
    """From 3, leaving right costs −1 and leaving left −1 − γ − γ² with R̃ γ³ on top, so 'leave'
    prefers left when R̃ > (γ + γ²) / γ³ = 2.3457. The MDP's return of the two policies: right then
    finish −1; left then finish −1 − 0.9 − 0.81 + 0.729 · 10 = 4.58 (recursively optimal = −1)."""
    threshold = (GAMMA + GAMMA**2) / GAMMA**3
    assert threshold == pytest.approx(2.3457, abs=1e-4)
    left_value = -1 - GAMMA - GAMMA**2 + GAMMA**3 * 10
    for pseudo, action, value in ((None, RIGHT, -1.0), (2.0, RIGHT, -1.0), (3.0, LEFT, left_value)):
        mdp, run, chosen, exact = exit_and_value(pseudo)
        np.testing.assert_array_equal(chosen, [action, action], err_msg=f"pseudo-reward {pseudo}")
        np.testing.assert_allclose(exact, value, rtol=1e-6, err_msg=f"pseudo-reward {pseudo}")
    # Learned C̃ of leave at 3 for left is the discounted pseudo-reward path: −γ − γ² + γ³ R̃ = −0.523 (R̃ = 3).
    names = run.trainer.learner.h.names
    t = tables_of(run)
    assert t["c_tilde"][names.index("leave"), 3, 0] == pytest.approx(-GAMMA - GAMMA**2 + 3 * GAMMA**3, abs=1e-4)
    assert t["c"][names.index("leave"), 3, 0] == pytest.approx(-GAMMA - GAMMA**2, abs=1e-4)


def with_zero_pseudo_rewards(h: Hierarchy, cls=Hierarchy) -> Hierarchy:
    tasks = [t if t.primitive or t.name == h.root else dataclasses.replace(t, pseudo_reward=np.zeros(h.S))
             for t in h.tasks.values()]
    return cls(tasks, h.root, h.S, h.A, name=h.name + "-zero")


class TwoTables(Hierarchy):
    """A hierarchy whose (all-zero) pseudo-rewards still make MAXQ-Q keep C̃: the two-table program."""

    has_pseudo_rewards = True


def test_zero_pseudo_rewards_reduce_to_todays_learner():
    """All-zero pseudo-rewards run today's one-table program: the same numbers bit for bit. Forced
    to keep C̃ anyway, the two-table program takes the same actions (same V tables and returns, bit
    for bit), keeps C̃ = C bit for bit (both updated by one vector op), and gives today's C up to
    XLA's fusion (FMA) choices, a few ulps; without jit it is bit for bit (checked once by hand:
    400 Taxi steps under jax.disable_jit, too slow for the suite)."""
    env = ql.make("taxi")
    plain = taxi_hierarchy(env)
    zero, forced = with_zero_pseudo_rewards(plain), with_zero_pseudo_rewards(plain, TwoTables)
    assert not zero.has_pseudo_rewards and not plain.has_pseudo_rewards
    common = dict(steps=3_000, seeds=2, seed=4, alpha=0.5, epsilon=0.1, gamma=0.95)
    a, b, c = (ql.train("taxi", "maxq-q", hierarchy=h, **common) for h in (plain, zero, forced))
    ta, tb, tc = (r.trainer.state.learner.tables for r in (a, b, c))
    assert set(tb) == {"v", "c"} and set(tc) == {"v", "c", "c_tilde"}
    for k in ("v", "c"):
        np.testing.assert_array_equal(np.asarray(ta[k]), np.asarray(tb[k]))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(np.asarray(ta["v"]), np.asarray(tc["v"]))
    np.testing.assert_array_equal(a.episode_returns, c.episode_returns)
    np.testing.assert_array_equal(np.asarray(tc["c_tilde"]), np.asarray(tc["c"]))
    np.testing.assert_allclose(np.asarray(tc["c"]), np.asarray(ta["c"]), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(c.q, a.q, rtol=1e-5, atol=1e-5)  # the regret form of run.q
    np.testing.assert_array_equal(a.evaluate(exact=True), c.evaluate(exact=True))


def test_checkpoint_written_before_pseudo_rewards_loads_and_training_is_unchanged():
    """``fixtures/maxq_taxi_v1``: ``ql.train("taxi", "maxq-q", steps=3000, seeds=2, seed=5, alpha=0.5,
    epsilon=0.1, gamma=0.95).save(...)`` at commit 9b7c8d7, before pseudo-rewards; expected q and
    exact values beside it. It loads, and the same run trained by today's code gives the same q."""
    back = ql.load(FIXTURES / "maxq_taxi_v1")
    assert "return_mean" in back.metrics[0] and "mean_return" not in back.metrics[0]  # in today's schema
    again = ql.train("taxi", "maxq-q", steps=3000, seeds=2, seed=5, alpha=0.5, epsilon=0.1, gamma=0.95)
    with np.load(FIXTURES / "maxq_taxi_v1_expected.npz") as expected:
        np.testing.assert_array_equal(back.q, expected["q"])
        # the exact values are float64 linear solves: the last bits depend on the machine's BLAS
        np.testing.assert_allclose(back.evaluate(exact=True), expected["exact"], rtol=1e-12)
        np.testing.assert_array_equal(again.q, expected["q"])


def test_bad_pseudo_rewards_are_one_sentence():
    S, A = 6, 3
    ends = np.isin(np.arange(S), [0, 4])
    kids = [Task("l", action=0), Task("r", action=1)]

    def build(**kw):
        return Hierarchy([*kids, Task("root", children=("l", "r"), **kw)], "root", S, A)

    with pytest.raises(QLearnError, match=r"pseudo_reward must be \(6,\) numbers, got shape \(5,\)"):
        build(terminal=ends, pseudo_reward=np.zeros(5))
    with pytest.raises(QLearnError, match="pseudo_reward must be finite, got nan in state 0"):
        build(terminal=ends, pseudo_reward=np.where(ends, np.nan, 0.0))
    with pytest.raises(QLearnError, match="pseudo_reward is 1.0 in state 2, where the task does not terminate"):
        build(terminal=ends, pseudo_reward=np.where(np.arange(S) == 2, 1.0, 0.0))
    with pytest.raises(QLearnError, match="pseudo_reward is 1.0 in state 0, where the task does not terminate"):
        build(pseudo_reward=np.ones(S))  # no terminal predicate: it never terminates
    with pytest.raises(QLearnError, match="primitive task 'l' cannot have a pseudo-reward"):
        Hierarchy([Task("l", action=0, pseudo_reward=np.zeros(S)), Task("root", children=("l",))], "root", S, A)
