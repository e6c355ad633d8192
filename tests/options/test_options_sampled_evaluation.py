"""The options learners' two evaluations agree (issue 31, item 3): ``run.evaluate(episodes=N)``
samples the policy ``run.evaluate(exact=True)`` computes — the greedy option at each decision
point, run to its termination — not the greedy action table ``run.greedy_policy()``."""

import numpy as np
import pytest
from options_chain import chain_mdp, with_primitives

import qlearn as ql
from qlearn.agents.tabular import SMDPQ
from qlearn.agents.tabular.base import Problem, TabularLearner
from qlearn.errors import QLearnError
from qlearn.planning.options import evaluate_option_policy

Z = 4.0  # standard errors


def assert_sampled_matches_exact(run, episodes, gamma):
    """Per seed: the mean sampled return lies within Z standard errors of the exact value."""
    exact = run.evaluate(exact=True, gamma=gamma)
    returns = run.evaluate_episodes(episodes, gamma=gamma)
    mean = run.evaluate(episodes=episodes, gamma=gamma)
    np.testing.assert_array_equal(mean, returns.mean(axis=1))  # the same episodes (the same eval seed)
    se = returns.std(axis=1, ddof=1) / np.sqrt(episodes)
    assert np.all(np.abs(mean - exact) <= Z * se + 1e-9), (exact, mean, se)
    return exact, mean, se


@pytest.mark.parametrize("algo, primitives", [("smdp-q", True), ("smdp-q", False), ("intra-option-q", True)])
def test_sampled_evaluation_of_the_hallway_options_matches_the_exact_one(algo, primitives):
    """Four rooms, no time limit, so discounted (undiscounted, the return is 1 whenever the goal is
    reached, and a greedy option policy that can run forever has no undiscounted value)."""
    env = ql.make("four-rooms")
    run = ql.train(env, algo=algo, options=ql.options.hallway_options(env), primitives=primitives, episodes=100,
                   seeds=2)
    exact, _, se = assert_sampled_matches_exact(run, 500, 0.9)
    assert np.all(se > 0) and np.all(exact > 0)


def test_undiscounted_under_a_time_limit_the_exact_value_is_over_the_limit():
    """With a time limit the exact value is over it (an option is cut there too), as the episodes are."""
    env = ql.make("four-rooms", time_limit=30)
    run = ql.train(env, algo="smdp-q", options="hallway", primitives=True, episodes=100, seeds=2)
    exact, _, _ = assert_sampled_matches_exact(run, 1000, 1.0)
    assert np.all((exact > 0.05) & (exact < 0.95))  # the goal within 30 steps: neither sure nor hopeless


def chain_learner(time_limit=None):
    mdp = chain_mdp()
    if time_limit:
        mdp = ql.TabularMDP(mdp.transitions, mdp.rewards, terminal=mdp.terminal, time_limit=time_limit, name="chain")
    learner = SMDPQ(SMDPQ.config_cls(options=with_primitives(mdp), primitives=False), Problem(4, 2, None, 100, 0,
                                                                                                env=mdp, mdp=mdp))
    return learner, mdp


# options [right-to-2, left, right]: right-to-2 in 0, left in 1, right in 2
CHOICES = np.array([[0, 1, 2, 0]])


def test_options_run_to_termination_where_the_interrupting_table_loops():
    """From 0, right-to-2 runs 0 → 1 → 2 (rewards 1, 2), then right pays 4: return 7. The greedy
    action table (interruption: the option in 1 is 'left') goes right, left, right, ... forever."""
    learner, mdp = chain_learner()
    rng = np.random.default_rng(0)
    assert learner.greedy_values(CHOICES, mdp, 1.0) == pytest.approx([7.0])
    np.testing.assert_array_equal(learner.sample_greedy_returns(CHOICES, mdp, {}, 20, rng, 1.0), 7.0)
    np.testing.assert_allclose(learner.sample_greedy_returns(CHOICES, mdp, {}, 5, rng, 0.5), 1 + 0.5 * 2 + 0.25 * 4)
    flat = TabularLearner.sample_greedy_returns(learner, CHOICES, mdp, {}, 5, rng, 1.0)
    np.testing.assert_array_equal(flat, 5_000.0)  # 1 + 0 per two steps, cut at 10,000 steps
    # A time limit of 2 cuts the option: 1 + 2, exactly and sampled.
    learner, mdp = chain_learner(time_limit=2)
    assert learner.greedy_values(CHOICES, mdp, 1.0) == pytest.approx([3.0])
    np.testing.assert_array_equal(learner.sample_greedy_returns(CHOICES, mdp, {}, 5, rng, 1.0), 3.0)


def test_the_value_over_a_long_horizon_is_the_unbounded_one():
    env = ql.make("four-rooms")
    options = ql.options.hallway_options(env) + ql.options.primitive_options(env)
    solution = ql.solve(env, gamma=0.9, options=options)
    unbounded = evaluate_option_policy(env, options, 0.9, solution.policy)
    np.testing.assert_allclose(evaluate_option_policy(env, options, 0.9, solution.policy, horizon=400), unbounded,
                               atol=1e-12)
    np.testing.assert_allclose(unbounded, solution.v, atol=1e-9)


def test_an_option_policy_that_never_ends_has_no_undiscounted_value():
    """'left' in 0 stays in 0 forever: at γ = 1 one sentence, not numpy's 'Singular matrix'."""
    mdp = chain_mdp()
    with pytest.raises(QLearnError, match="can run forever"):
        evaluate_option_policy(mdp, with_primitives(mdp), 1.0, [1, 1, 2, 0])
    assert evaluate_option_policy(mdp, with_primitives(mdp), 1.0, [1, 1, 2, 0], horizon=10)[0] == 0.0
