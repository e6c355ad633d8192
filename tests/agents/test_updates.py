"""Hand-computed single updates for every tabular learner, through the learner protocol, jitted
and not; and a learner written in this file, trained by ``qlearn.train`` without touching the
engine."""

from dataclasses import dataclass

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents import registry
from qlearn.agents.tabular import DoubleQ, ExpectedSarsa, QLearning, Sarsa, UCBQ, register_tabular
from qlearn.agents.tabular.base import Clock, Draws, LearnerState, Problem, Step, TabularConfig, TabularLearner

Q = jnp.array([[1.0, 2.0], [3.0, 5.0]])
MASK = jnp.ones(2, bool)
CLOCK = Clock(jnp.float32(0.0), jnp.float32(100.0))


def step(**kw):
    base = dict(row=0, action=1, reward=1.0, discount=0.5, next_row=1, next_mask=MASK, next_t=1, done=False)
    base.update(kw)
    return Step(**{k: jnp.asarray(v) for k, v in base.items()})


def make(cls, horizon=None, **hp):
    problem = Problem(num_states=2, num_actions=2, time_limit=horizon, budget_steps=100, budget_episodes=0)
    learner = cls(cls.config_cls(**hp), problem)
    return learner, jax.tree.map(jnp.asarray, learner.hyper())


def update(learner, hyper, tables, carry=(), coin=0.0, uniforms=(0.5,), jit=False, **kw):
    def f(tables, carry, st):
        return learner.update(LearnerState(tables, carry), st, hyper, CLOCK,
                              Draws(jnp.float32(coin), tuple(jnp.float32(u) for u in uniforms)))

    return (jax.jit(f) if jit else f)(tables, carry, step(**kw))


@pytest.mark.parametrize("jit", [False, True])
def test_q_learning(jit):
    learner, hyper = make(QLearning, alpha=0.1)
    out = update(learner, hyper, {"q": Q}, jit=jit).tables["q"]
    # target = 1 + 0.5 * max(3, 5) = 3.5;  Q(0,1) = 2 + 0.1 * (3.5 - 2) = 2.15
    np.testing.assert_allclose(np.asarray(out), [[1.0, 2.15], [3.0, 5.0]], rtol=1e-6)


def test_q_learning_terminal_does_not_bootstrap_and_mask_is_respected():
    learner, hyper = make(QLearning, alpha=0.5)
    out = update(learner, hyper, {"q": Q}, discount=0.0).tables["q"]
    np.testing.assert_allclose(float(out[0, 1]), 2 + 0.5 * (1 - 2))
    learner, hyper = make(QLearning, alpha=0.1)
    out = update(learner, hyper, {"q": Q}, next_mask=jnp.array([True, False])).tables["q"]
    # max over allowed actions of s' is 3 -> target 2.5 -> 2.05
    np.testing.assert_allclose(float(out[0, 1]), 2.05, rtol=1e-6)


def test_per_visit_step_size_counts_the_visit():
    learner, hyper = make(QLearning, alpha="poly:1")
    n = jnp.zeros((2, 2), jnp.int32).at[0, 1].set(3)  # the 4th visit: α = 1/4
    out = update(learner, hyper, {"q": Q, "n": n}).tables
    assert int(out["n"][0, 1]) == 4
    np.testing.assert_allclose(float(out["q"][0, 1]), 2 + 0.25 * (3.5 - 2), rtol=1e-6)


def test_sarsa_uses_the_next_action_it_will_take():
    # ε = 1: the next action is uniform; uniform 0.2 picks action 0, 0.7 action 1
    learner, hyper = make(Sarsa, alpha=0.1, epsilon=1.0)
    out = update(learner, hyper, {"q": Q}, {"pending": jnp.int32(-1)}, uniforms=(0.2,))
    # target = 1 + 0.5 * Q(1, 0) = 2.5 -> 2 + 0.1 * 0.5 = 2.05
    np.testing.assert_allclose(float(out.tables["q"][0, 1]), 2.05, rtol=1e-6)
    assert int(out.carry["pending"]) == 0
    out = update(learner, hyper, {"q": Q}, {"pending": jnp.int32(-1)}, uniforms=(0.7,), done=True)
    np.testing.assert_allclose(float(out.tables["q"][0, 1]), 2 + 0.1 * (1 + 0.5 * 5 - 2), rtol=1e-6)
    assert int(out.carry["pending"]) == -1  # the episode ended: the next action is sampled afresh
    # and acting takes the pending action, whatever the uniform
    state = LearnerState({"q": Q}, {"pending": jnp.int32(1)})
    assert int(learner.choose(state, 0, jnp.array([1.0, 0.0]), jnp.float32(0.0))[0]) == 1


def test_expected_sarsa_uses_policy_expectation():
    # ε = 0.5 at s' = 1 (greedy action 1): π = (0.25, 0.75)
    learner, hyper = make(ExpectedSarsa, alpha=0.1, epsilon=0.5)
    out = update(learner, hyper, {"q": Q}).tables["q"]
    # E = 0.25*3 + 0.75*5 = 4.5; target = 1 + 2.25 = 3.25 -> 2 + 0.1*1.25 = 2.125
    np.testing.assert_allclose(float(out[0, 1]), 2.125, rtol=1e-6)


def test_double_q_updates_one_table_toward_the_other():
    q1 = jnp.array([[1.0, 2.0], [3.0, 5.0]])
    q2 = jnp.array([[0.0, 4.0], [7.0, 1.0]])
    learner, hyper = make(DoubleQ, alpha=0.1)
    # coin < 0.5: update Q1 with a* = argmax Q1(s') = 1, evaluated by Q2(s', 1) = 1
    out = update(learner, hyper, {"q": q1, "q2": q2}, coin=0.0).tables
    np.testing.assert_allclose(float(out["q"][0, 1]), 2 + 0.1 * (1 + 0.5 * 1.0 - 2), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(out["q2"]), np.asarray(q2))
    # coin >= 0.5: update Q2 with a* = argmax Q2(s') = 0, evaluated by Q1(s', 0) = 3
    out = update(learner, hyper, {"q": q1, "q2": q2}, coin=1.0).tables
    np.testing.assert_allclose(float(out["q2"][0, 1]), 4 + 0.1 * (1 + 0.5 * 3.0 - 4), rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(out["q"]), np.asarray(q1))
    np.testing.assert_allclose(np.asarray(learner.acting_values({"q": q1, "q2": q2}, 1)), [10.0, 6.0])


def test_double_q_per_visit_step_size_counts_each_tables_updates():
    learner, hyper = make(DoubleQ, alpha="poly:1")
    q1 = jnp.zeros((2, 2))
    tables = {"q": q1, "q2": q1, "n": jnp.full((2, 2), 3, jnp.int32), "n1": jnp.full((2, 2), 1, jnp.int32)}
    # Q2 is updated (coin 1): its 3rd update (n − n1 = 4 − 1), α = 1/3; target 1 + 0.5·0
    out = update(learner, hyper, tables, coin=1.0).tables
    assert (int(out["n"][0, 1]), int(out["n1"][0, 1])) == (4, 1)
    np.testing.assert_allclose(float(out["q2"][0, 1]), 1 / 3, rtol=1e-6)
    out = update(learner, hyper, tables, coin=0.0).tables  # Q1's 2nd update: α = 1/2
    np.testing.assert_allclose(float(out["q"][0, 1]), 1 / 2, rtol=1e-6)


def test_ucb_q_hoeffding_update():
    H, c, p = 3, 0.5, 0.05
    learner, hyper = make(UCBQ, horizon=H, c=c, p=p, value_bound=3.0, gamma=1.0)
    iota = np.log(2 * 2 * 100 / p)  # ι = log(S·A·T/p) with T the 100-step budget
    q = jnp.full((2 * H, 2), 3.0).at[1 * 2 + 1].set(jnp.array([2.0, 4.0]))  # row h*S + s with S=2
    n = jnp.zeros((2 * H, 2), jnp.int32).at[0, 1].set(1)  # this visit makes t = 2
    kw = dict(row=0, action=1, reward=0.5, discount=1.0, next_row=3)
    out = update(learner, hyper, {"q": q, "n": n}, next_t=1, **kw).tables["q"]
    alpha = (H + 1) / (H + 2)
    bonus = c * np.sqrt(H**3 * iota / 2)
    v_next = min(3.0, 4.0)
    np.testing.assert_allclose(float(out[0, 1]), (1 - alpha) * 3.0 + alpha * (0.5 + v_next + bonus), rtol=1e-6)
    # at the last step V_H = 0
    out = update(learner, hyper, {"q": q, "n": n}, next_t=H, **kw).tables["q"]
    np.testing.assert_allclose(float(out[0, 1]), (1 - alpha) * 3.0 + alpha * (0.5 + bonus), rtol=1e-6)
    assert learner.rows == H * 2 and int(learner.row(jnp.int32(1), jnp.int32(2))) == 2 * 2 + 1


def test_double_q_target_breaks_ties_at_random():
    from qlearn.core.td import double_q_target

    q_select = jnp.array([1.0, 1.0, 0.0])
    q_eval = jnp.array([10.0, 20.0, 30.0])
    mask = jnp.ones(3, bool)
    low = double_q_target(0.0, 1.0, q_select, q_eval, mask, jnp.float32(0.2))
    high = double_q_target(0.0, 1.0, q_select, q_eval, mask, jnp.float32(0.7))
    assert (float(low), float(high)) == (10.0, 20.0)
    assert float(double_q_target(0.0, 1.0, q_select, q_eval, mask)) == 10.0


# --- a learner that exists only in this file -------------------------------------------------


@dataclass(frozen=True)
class MonteCarloishConfig(TabularConfig):
    """Hyperparameters of the test learner: the shared tabular ones."""


class SumOfRewards(TabularLearner):
    """Counts visits and accumulates the rewards seen after each (s, a) in its own table, and
    acts uniformly at random: nothing the engine knows about."""

    config_cls = MonteCarloishConfig

    def init_tables(self, hyper):
        return {"q": jnp.zeros((self.rows, self.A)), "visits": jnp.zeros((self.rows, self.A), jnp.int32)}

    def init_carry(self):
        return {"updates": jnp.int32(0)}

    def policy(self, state, row, mask, hyper, clock):
        return mask / jnp.sum(mask)

    def update(self, state, step, hyper, clock, draws):
        t = state.tables
        tables = {"q": t["q"].at[step.row, step.action].add(step.reward),
                  "visits": t["visits"].at[step.row, step.action].add(1)}
        return LearnerState(tables, {"updates": state.carry["updates"] + 1})


@pytest.fixture
def registered_test_learner():
    register_tabular("sum-of-rewards", SumOfRewards, "test learner")
    yield "sum-of-rewards"
    registry._ALGOS.pop("sum-of-rewards")


def test_a_learner_defined_here_trains_through_ql_train(registered_test_learner, tmp_path):
    # a bandit: one state, two actions paying 1 and 3, one step per episode
    mdp = ql.TabularMDP(np.ones((1, 2, 1)), np.array([[1.0, 3.0]]), time_limit=1)
    run = ql.train(mdp, algo=registered_test_learner, steps=1000, seeds=2, seed=3)
    visits = np.asarray(run.trainer.state.learner.tables["visits"])
    # the table holds exactly reward × visits, and the carry counted every step
    np.testing.assert_allclose(run.q[:, 0], visits[:, 0] * np.array([1.0, 3.0]))
    assert visits.sum(axis=(1, 2)).tolist() == [1000, 1000]
    assert np.asarray(run.trainer.state.learner.carry["updates"]).tolist() == [1000, 1000]
    assert 400 < visits[0, 0, 0] < 600  # uniform acting
    np.testing.assert_array_equal(run.episode_returns.sum(axis=1), run.q.sum(axis=(1, 2)))
    # its state goes through a checkpoint without the engine knowing what is in it
    run.save(tmp_path / "run")
    back = ql.load(tmp_path / "run")
    np.testing.assert_array_equal(back.q, run.q)
    np.testing.assert_array_equal(np.asarray(back.trainer.state.learner.carry["updates"]), [1000, 1000])


def test_double_q_with_ucb_exploration_and_a_constant_step_size():
    """UCB exploration makes Double Q keep visit counts; its constant α must still be read from the
    schedule at the step's time (mutmut: a mutant passing no clock survived, and crashed this
    configuration). Both seeds' greedy policies reach the optimum 0.81 of the 4 x 4 grid (γ 0.9)."""
    import qlearn as ql

    run = ql.train("gridworld", algo="double-q", exploration="ucb", alpha=0.5, steps=20_000, seeds=2)
    optimum = ql.solve("gridworld", gamma=run.config["gamma"]).value
    np.testing.assert_allclose(run.evaluate(exact=True), [optimum, optimum], atol=1e-9)
