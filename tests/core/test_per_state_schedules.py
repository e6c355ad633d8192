"""Per-visit ε and temperature: ε(s) = 1/n(s)^ω, n(s) the agent's decisions in s (this one included)."""

import jax.numpy as jnp
import numpy as np
import pytest

import qlearn as ql
from qlearn.agents.tabular.base import Clock, LearnerState
from qlearn.envs.tabular import TabularMDP
from qlearn.errors import QLearnError
from qlearn.train.tabular.trainer import TabularTrainer


def _trainer(env, algo, **kw):
    return TabularTrainer(env, algo, **kw)


def test_counts_only_when_read():
    assert "ns" not in _trainer("gridworld", "q-learning", steps=10, epsilon=0.1).state.learner.tables
    assert "ns" in _trainer("gridworld", "q-learning", steps=10, epsilon="poly:0.5").state.learner.tables
    assert "ns" in _trainer("gridworld", "sarsa", steps=10, exploration="softmax",
                            temperature="poly:1").state.learner.tables


def test_policy_uses_one_over_n_to_the_omega():
    tr = _trainer("gridworld", "q-learning", steps=10, epsilon="poly:0.5")
    learner, hyper = tr.learner, tr.learner.hyper()
    state = learner.init(hyper)
    q = state.tables["q"].at[3, 2].set(1.0)
    ns = state.tables["ns"].at[3].set(8)  # 8 earlier decisions in state 3: this is the 9th, ε = 1/3
    state = LearnerState({**state.tables, "q": q, "ns": ns}, state.carry)
    probs = learner.policy(state, 3, jnp.ones(4, bool), hyper, Clock(jnp.float32(0), jnp.float32(10)))
    eps = 1.0 / 3.0
    np.testing.assert_allclose(probs, [eps / 4] * 2 + [1 - eps + eps / 4] + [eps / 4], rtol=1e-6)
    # choose counts the decision
    _, state2 = learner.choose(state, 3, probs, 0.5)
    assert int(state2.tables["ns"][3]) == 9 and int(state2.tables["ns"].sum()) == 9


@pytest.mark.parametrize("algo", ["q-learning", "sarsa", "double-q", "expected-sarsa"])
def test_state_counts_match_a_hand_count(algo):
    run = ql.train("gridworld", algo, steps=3000, seeds=2, epsilon="poly:0.5", record_transitions=True)
    ns = np.asarray(run.trainer.state.learner.tables["ns"])
    for k in range(2):
        hand = np.bincount(run.transitions["obs"][k], minlength=16)
        np.testing.assert_array_equal(ns[k], hand)


def test_action_frequencies_follow_epsilon_of_n():
    """One state, action 0 pays 1 and action 1 pays −1 (α = 1): from the second decision on the
    greedy action is 0, so action 1 is taken at the n-th decision with probability ε(n)/2."""
    mdp = TabularMDP(np.ones((1, 2, 1)), [[1.0, -1.0]])
    seeds, T, omega = 3000, 64, 0.5
    run = ql.train(mdp, "q-learning", steps=T, seeds=seeds, alpha=1.0, gamma=0.0, epsilon=f"poly:{omega}",
                   record_transitions=True, chunk_size=T)
    took1 = run.transitions["action"] == 1  # (seeds, T): decision n = t + 1
    for n in (1, 4, 16, 64):
        p = 0.5 if n == 1 else 0.5 / n ** omega
        freq = took1[:, n - 1].mean()
        assert abs(freq - p) < 5 * np.sqrt(p * (1 - p) / seeds), (n, freq, p)


def test_poly_epsilon_validation():
    with pytest.raises(QLearnError, match="omega"):
        ql.train("gridworld", "q-learning", steps=10, epsilon="poly:1.5", seeds=1)
    with pytest.raises(QLearnError, match="per-visit"):
        ql.train("matching-pennies", "minimax-q", steps=10, epsilon="poly:0.5", seeds=1)


def test_options_learners_count_every_step_they_act():
    run = ql.train("four-rooms", "smdp-q", steps=1500, seeds=1, epsilon="poly:0.5", record_transitions=True)
    ns = np.asarray(run.trainer.state.learner.tables["ns"])[0]
    np.testing.assert_array_equal(ns, np.bincount(run.transitions["obs"][0], minlength=ns.shape[0]))
