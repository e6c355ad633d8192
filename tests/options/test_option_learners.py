"""SMDP Q-learning and intra-option Q-learning: updates by hand through the learner protocol
(jitted and not), acting with options, and both learners on four rooms in the engine."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from options_chain import chain_mdp, right_to_2, with_primitives

import qlearn as ql
from qlearn.agents.tabular import IntraOptionQ, SMDPQ
from qlearn.agents.tabular.base import Clock, Draws, LearnerState, Problem, Step
from qlearn.errors import QLearnError

CLOCK = Clock(jnp.float32(0.0), jnp.float32(100.0))
GAMMA = 0.9


def make(cls, **hp):
    mdp = chain_mdp()
    problem = Problem(4, 2, None, 100, 0, env=mdp, mdp=mdp)
    learner = cls(cls.config_cls(options=with_primitives(mdp), primitives=False, gamma=GAMMA, **hp), problem)
    return learner, jax.tree.map(jnp.asarray, learner.hyper())


def step(row, reward, next_row, action=1, discount=GAMMA, done=False):
    return Step(jnp.int32(row), jnp.int32(action), jnp.float32(reward), jnp.float32(discount), jnp.int32(next_row),
                jnp.ones(2, bool), jnp.int32(1), jnp.bool_(done))


def run_update(learner, hyper, state, st, u=0.5, jit=False):
    def f(state, st):
        return learner.update(state, st, hyper, CLOCK, Draws(jnp.float32(0.0), (jnp.float32(u),)))

    return (jax.jit(f) if jit else f)(state, st)


# Q over [right-to-2, left, right]; the option cannot start in 2, so its 10 there must be ignored.
Q = jnp.array([[1.0, 0.0, 0.0], [1.0, 2.0, 3.0], [10.0, 3.0, 5.0], [0.0, 0.0, 0.0]])


@pytest.mark.parametrize("jit", [False, True])
def test_smdp_q_update_of_a_two_step_option_by_hand(jit):
    learner, hyper = make(SMDPQ, alpha=0.5)
    state = LearnerState({"q": Q}, learner.init_carry())
    # decide in state 0: ε = 0.1 but the uniform 0.0 lands on the first pair, (option 0, right)
    probs = learner.policy(state, jnp.int32(0), None, hyper, CLOCK)
    action, state = learner.choose(state, jnp.int32(0), probs, jnp.float32(0.0))
    assert int(action) == 1 and int(state.carry["option"]) == 0 and int(state.carry["start"]) == 0
    # step 1: 0 → 1, reward 1; β(1) = 0, so the option runs on and nothing is learned yet
    state = run_update(learner, hyper, state, step(0, 1.0, 1), jit=jit)
    np.testing.assert_array_equal(np.asarray(state.tables["q"]), np.asarray(Q))
    assert int(state.carry["option"]) == 0
    np.testing.assert_allclose([float(state.carry["reward"]), float(state.carry["discount"])], [1.0, 0.9], rtol=1e-6)
    # between decisions the option's policy acts, whatever Q says: right in state 1
    probs = learner.policy(state, jnp.int32(1), None, hyper, CLOCK)
    np.testing.assert_allclose(np.asarray(probs).reshape(3, 2), [[0, 1], [0, 0], [0, 0]])
    # step 2: 1 → 2, reward 2; β(2) = 1: the option ends after k = 2 steps.
    # r = 1 + 0.9·2 = 2.8; γ² = 0.81; max over options available in 2 = max(3, 5) = 5
    # target = 2.8 + 0.81·5 = 6.85; Q(0, o) = 1 + 0.5·(6.85 − 1) = 3.925
    state = run_update(learner, hyper, state, step(1, 2.0, 2), jit=jit)
    q = np.array(state.tables["q"])
    np.testing.assert_allclose(q[0, 0], 3.925, rtol=1e-6)
    q[0, 0] = Q[0, 0]
    np.testing.assert_array_equal(q, np.asarray(Q))  # nothing else changes
    assert int(state.carry["option"]) == -1  # the next step is a decision


def test_smdp_q_terminated_option_does_not_bootstrap():
    learner, hyper = make(SMDPQ, alpha=0.5)
    carry = {"option": jnp.int32(2), "start": jnp.int32(2), "reward": jnp.float32(0.0), "discount": jnp.float32(1.0)}
    state = run_update(learner, hyper, LearnerState({"q": Q}, carry), step(2, 4.0, 3, discount=0.0, done=True))
    np.testing.assert_allclose(float(state.tables["q"][2, 2]), 5 + 0.5 * (4 - 5), rtol=1e-6)
    assert int(state.carry["option"]) == -1


@pytest.mark.parametrize("jit", [False, True])
def test_intra_option_update_by_hand(jit):
    learner, hyper = make(IntraOptionQ, alpha=0.5)
    carry = {"option": jnp.int32(0)}
    # 0 → 1 by right, reward 1. Consistent with right in 0: the option and the primitive right.
    # option: β(1) = 0, U = Q(1, o) = 1 → target 1 + 0.9·1 = 1.9 → 1 + 0.5·0.9 = 1.45
    # right:  β ≡ 1,   U = max over options available in 1 = 3 → target 3.7 → 0 + 0.5·3.7 = 1.85
    # left is not consistent with right: unchanged
    out = run_update(learner, hyper, LearnerState({"q": Q}, carry), step(0, 1.0, 1), jit=jit)
    np.testing.assert_allclose(np.asarray(out.tables["q"][0]), [1.45, 0.0, 1.85], rtol=1e-6)
    np.testing.assert_array_equal(np.asarray(out.tables["q"][1:]), np.asarray(Q[1:]))
    assert int(out.carry["option"]) == 0  # β(1) = 0: still running
    # 1 → 2 by right, reward 2: β(2) = 1 for the option too, U = max(3, 5) = 5 → target 6.5
    # option: 1 + 0.5·5.5 = 3.75; right: 3 + 0.5·3.5 = 4.75; left stays 2
    out = run_update(learner, hyper, LearnerState({"q": Q}, carry), step(1, 2.0, 2), jit=jit)
    np.testing.assert_allclose(np.asarray(out.tables["q"][1]), [3.75, 2.0, 4.75], rtol=1e-6)
    assert int(out.carry["option"]) == -1


def test_termination_is_drawn_with_beta():
    mdp = chain_mdp()
    half = right_to_2()
    beta = np.array(half.termination)
    beta[0, 1] = 0.25
    opts = ql.options.Options(half.initiation, half.policy, beta, half.names)
    learner = SMDPQ(SMDPQ.config_cls(options=opts, primitives=True), Problem(4, 2, None, 100, 0, env=mdp, mdp=mdp))
    hyper = jax.tree.map(jnp.asarray, learner.hyper())
    state = LearnerState(learner.init_tables(hyper), {**learner.init_carry(), "option": jnp.int32(0)})
    ends = [bool(learner.option_ends(state, step(0, 1.0, 1), hyper, Draws(0.0, (jnp.float32(u),)))) for u in (0.2, 0.3)]
    assert ends == [True, False]  # u < β(1) = 0.25 ends it


def test_intra_option_refuses_stochastic_option_policies():
    mdp = chain_mdp()
    opt = right_to_2()
    policy = np.array(opt.policy)
    policy[0, 0] = [0.5, 0.5]
    stochastic = ql.options.Options(opt.initiation, policy, opt.termination)
    with pytest.raises(QLearnError, match="deterministic"):
        IntraOptionQ(IntraOptionQ.config_cls(options=stochastic), Problem(4, 2, None, 100, 0, env=mdp, mdp=mdp))


def test_options_runs_are_deterministic_per_seed_and_differ_across_seeds():
    env = ql.make("four-rooms")
    a = ql.train(env, algo="smdp-q", options="hallway", episodes=40, seeds=3, seed=5)
    b = ql.train(env, algo="smdp-q", options="hallway", episodes=40, seeds=3, seed=5)
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.episode_lengths, b.episode_lengths)
    assert not np.array_equal(a.q[0], a.q[1])
    assert a.q.shape == (3, 169, 12)  # 8 hallway options + 4 primitives
    # in (1, 1) only the upper-left room's two options and the primitives can start
    available = np.isfinite(a.q[:, env.state_of(1, 1)])
    assert available.tolist() == [[True, True] + [False] * 6 + [True] * 4] * 3


def test_user_options_round_trip_through_a_checkpoint(tmp_path):
    env = ql.make("four-rooms")
    hallway = ql.options.hallway_options(env)
    mine = ql.options.Options(hallway.initiation[:2], hallway.policy[:2], hallway.termination[:2], ["a", "b"])
    run = ql.train(env, algo="smdp-q", options=mine, primitives=True, episodes=30, seeds=2)
    run.save(tmp_path / "ck")
    loaded = ql.load(tmp_path / "ck")  # the options travel as JSON arrays, no pickle
    np.testing.assert_array_equal(loaded.q, run.q)
    assert loaded.config["options"]["names"] == ["a", "b"] and loaded.q.shape == (2, 169, 6)


def test_same_shaped_option_sets_share_one_program():
    from qlearn.train.tabular import engine as tabular_engine

    env = ql.make("four-rooms")
    hallway = ql.options.hallway_options(env)
    ql.train(env, algo="intra-option-q", options=hallway, episodes=5, seeds=2)
    n = len(tabular_engine._PROGRAMS)
    flipped = ql.options.Options(hallway.initiation[::-1], hallway.policy[::-1], hallway.termination[::-1])
    run = ql.train(env, algo="intra-option-q", options=flipped, episodes=5, seeds=2)
    assert len(tabular_engine._PROGRAMS) == n
    assert all(p._cache_size() == 1 for p in tabular_engine._PROGRAMS.values())
    assert run.q.shape == (2, 169, 12)


@pytest.mark.parametrize("kwargs, match", [
    ({"options": "hallways"}, "Unknown option set 'hallways'. Did you mean 'hallway'"),
    ({"options": 3}, "options must be an option-set name"),
    ({"exploration": "ucb"}, "not available to the options learners"),
    ({"alpha": "poly:0.8"}, "not available to the options learners"),
    ({"primitives": "yes"}, "primitives must be true or false"),
])
def test_bad_settings_get_one_sentence(kwargs, match):
    with pytest.raises(QLearnError, match=match):
        ql.train("four-rooms", algo="smdp-q", episodes=5, **kwargs)


def test_softmax_over_options_acts_in_the_engine():
    # softmax over the options that can start (the same exploration code as for actions, on their mask)
    run = ql.train("four-rooms", algo="intra-option-q", exploration="softmax", temperature=0.05, episodes=30, seeds=2)
    assert np.isfinite(run.q).any() and run.num_episodes.tolist() == [30, 30]
    assert not np.array_equal(run.q[0], run.q[1])


def test_hallway_options_on_a_world_without_rooms_is_one_sentence():
    with pytest.raises(QLearnError, match="hallway options need a rooms world"):
        ql.train("gridworld", algo="smdp-q", options="hallway", episodes=5, seeds=1)


def test_options_only_runs_never_take_a_primitive_decision():
    # without primitives every action taken is the action of some hallway option in that state
    env = ql.make("four-rooms")
    run = ql.train(env, algo="smdp-q", primitives=False, epsilon=1.0, episodes=20, seeds=2, record_transitions=True)
    hallway = ql.options.hallway_options(env)
    defined = hallway.policy.sum(axis=2) > 0  # (O, S)
    option_actions = [{int(np.argmax(hallway.policy[o, s])) for o in range(len(hallway)) if defined[o, s]}
                      for s in range(env.num_states)]
    valid = run.transitions["valid"]
    obs, actions = run.transitions["obs"][valid], run.transitions["action"][valid]
    assert len(obs) > 500
    assert all(int(a) in option_actions[int(s)] for s, a in zip(obs, actions))
    assert sum(len(x) > 1 for x in option_actions) > 20  # a random primitive would have been caught
