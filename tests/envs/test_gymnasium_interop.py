"""Gymnasium interop: our MDPs equal Gymnasium's P tables; exports pass check_env."""

import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from qlearn.envs import FiniteEnv, TabularMDP, from_gymnasium, list_envs, make
from qlearn.errors import QLearnError
from qlearn.planning import solve

# Gymnasium action index -> our grid action index (0 up, 1 down, 2 left, 3 right).
FROZENLAKE_PERM = {0: 2, 1: 1, 2: 3, 3: 0}  # LEFT, DOWN, RIGHT, UP
CLIFF_PERM = {0: 0, 1: 3, 2: 1, 3: 2}  # UP, RIGHT, DOWN, LEFT


def assert_same_rows(ours: TabularMDP, theirs: TabularMDP, perm, states):
    for s in states:
        for a_g, a_o in perm.items():
            p_o, p_g = ours.transitions[s, a_o], theirs.transitions[s, a_g]
            np.testing.assert_allclose(p_o, p_g, atol=1e-12, err_msg=f"P[{s}][{a_g}]")
            nz = p_g > 0
            np.testing.assert_allclose(ours.rewards[s, a_o][nz], theirs.rewards[s, a_g][nz], err_msg=f"R[{s}][{a_g}]")
            np.testing.assert_array_equal(ours.terminates[s, a_o][nz], theirs.terminates[s, a_g][nz])


@pytest.mark.parametrize("name,gym_id", [("frozenlake-4x4", "FrozenLake-v1"), ("frozenlake-8x8", "FrozenLake8x8-v1")])
@pytest.mark.parametrize("slippery", [True, False])
def test_frozenlake_equals_gymnasium_P(name, gym_id, slippery):
    ours = make(name, slippery=slippery).to_mdp()
    theirs = from_gymnasium(gym_id, is_slippery=slippery).to_mdp()
    assert_same_rows(ours, theirs, FROZENLAKE_PERM, range(ours.num_states))  # every state, holes included
    np.testing.assert_allclose(ours.initial, theirs.initial)
    assert ours.time_limit == theirs.time_limit == (100 if name.endswith("4x4") else 200)


def test_cliffwalking_equals_gymnasium_P():
    ours = make("cliffwalking").to_mdp()
    theirs = from_gymnasium("CliffWalking-v1").to_mdp()
    live = [s for s in range(48) if not ours.terminal[s]]  # Gymnasium's goal row is live but never used
    assert live == list(range(47))
    assert_same_rows(ours, theirs, CLIFF_PERM, live)
    np.testing.assert_allclose(ours.initial, theirs.initial)
    assert ours.time_limit is None and theirs.time_limit is None


def test_taxi_equals_gymnasium_P_exactly():
    ours = make("taxi").to_mdp()
    theirs = from_gymnasium("Taxi-v4").to_mdp()
    np.testing.assert_array_equal(ours.transitions, theirs.transitions)
    np.testing.assert_array_equal(ours.rewards[ours.transitions > 0], theirs.rewards[theirs.transitions > 0])
    np.testing.assert_array_equal(ours.terminates, theirs.terminates)
    np.testing.assert_allclose(ours.initial, theirs.initial)
    assert (ours.initial > 0).sum() == 300 and ours.num_states == 500 and ours.num_actions == 6
    assert ours.time_limit == 200 and set(np.unique(ours.rewards[ours.transitions > 0])) == {-10, -1, 20}


def _straightforward_vi(P, nS, nA, gamma, sweeps=5000):
    """Textbook value iteration straight on Gymnasium's P dict (independent of qlearn)."""
    V = [0.0] * nS
    for _ in range(sweeps):
        newV = []
        for s in range(nS):
            best = -float("inf")
            for a in range(nA):
                q = 0.0
                for prob, s2, r, done in P[s][a]:
                    q += prob * (r + (0.0 if done else gamma * V[s2]))
                best = max(best, q)
            newV.append(best)
        if max(abs(x - y) for x, y in zip(newV, V)) < 1e-12:
            return newV
        V = newV
    return V


def test_from_gymnasium_frozenlake_solution_matches_direct_vi():
    gym_env = gymnasium.make("FrozenLake-v1")
    env = from_gymnasium(gym_env)
    assert isinstance(env, FiniteEnv) and env.spec == {"name": "gymnasium:FrozenLake-v1", "kwargs": {"map_name": "4x4"}}
    sol = solve(env, 0.95)
    direct = _straightforward_vi(gym_env.unwrapped.P, 16, 4, 0.95)
    np.testing.assert_allclose(sol.v, direct, atol=1e-8)


def test_duplicate_next_states_are_summed():
    # slippery FrozenLake at (0,0) going left: left and up both bump into the wall -> stay 2/3
    mdp = from_gymnasium("FrozenLake-v1").to_mdp()
    assert mdp.transitions[0, 0, 0] == pytest.approx(2 / 3)
    assert mdp.transitions[0, 0, 4] == pytest.approx(1 / 3)


def test_make_gymnasium_prefix_and_spec_roundtrip():
    env = make("gymnasium:FrozenLake-v1", is_slippery=False)
    assert env.spec == {"name": "gymnasium:FrozenLake-v1", "kwargs": {"is_slippery": False}}
    again = make(env.spec["name"], **env.spec["kwargs"])
    np.testing.assert_array_equal(again.to_mdp().transitions, env.to_mdp().transitions)
    assert solve(env, 0.9).value == pytest.approx(0.9**5)


def test_unknown_gymnasium_id_suggests_closest():
    with pytest.raises(QLearnError, match="Did you mean 'FrozenLake-v1'"):
        make("gymnasium:FrozenLake-v9")


def test_gymnasium_env_without_P_table():
    with pytest.raises(QLearnError, match="has no P table"):
        make("gymnasium:CartPole-v1")


def test_gymnasium_bad_kwargs_and_bad_objects():
    with pytest.raises(QLearnError, match="does not take these arguments"):
        make("gymnasium:FrozenLake-v1", no_such_option=3)
    with pytest.raises(QLearnError, match="gymnasium.Env or an env id"):
        from_gymnasium(42)
    with pytest.raises(QLearnError, match="only together with an env id"):
        from_gymnasium(gymnasium.make("FrozenLake-v1"), is_slippery=False)


def test_from_gymnasium_estimates_start_without_initial_state_distrib():
    exported = make("gridworld").as_gymnasium()
    del exported.initial_state_distrib
    env = from_gymnasium(exported)
    assert env.spec is None
    np.testing.assert_allclose(env.to_mdp().initial, make("gridworld").to_mdp().initial)


@pytest.mark.parametrize("entry", [e.name for e in list_envs() if e.kind == "finite" and e.available])
def test_every_builtin_passes_check_env(entry):
    env = make(entry)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        # check_env can only try other render modes on envs made by gymnasium.make
        warnings.filterwarnings("ignore", message=".*alternative render modes.*")
        check_env(env.as_gymnasium(), skip_render_check=True)
        check_env(env.as_gymnasium(render_mode="ansi"))
    text = env.as_gymnasium(render_mode="ansi")
    text.reset(seed=0)
    assert isinstance(text.render(), str)


@pytest.mark.parametrize("entry", ["frozenlake-4x4", "cliffwalking", "taxi", "maximization-bias"])
def test_export_roundtrips_through_from_gymnasium(entry):
    env = make(entry)
    back = from_gymnasium(env.as_gymnasium()).to_mdp()
    m = env.to_mdp()
    np.testing.assert_allclose(back.transitions, m.transitions)
    nz = m.transitions > 0
    np.testing.assert_allclose(back.rewards[nz], m.rewards[nz])
    np.testing.assert_array_equal(back.terminates[nz], m.terminates[nz])
    np.testing.assert_allclose(back.initial, m.initial)


def test_exported_env_time_limit_truncates_and_seeding_is_deterministic():
    g = make("gridworld", time_limit=5).as_gymnasium()
    obs, info = g.reset(seed=3)
    assert obs == 0 and info["action_mask"].dtype == np.int8
    for i in range(5):
        obs, r, term, trunc, _ = g.step(0)  # bump into the top wall forever
        assert not term and trunc == (i == 4)
    a = make("frozenlake-4x4").as_gymnasium()
    b = make("frozenlake-4x4").as_gymnasium()
    a.reset(seed=7), b.reset(seed=7)
    assert [a.step(2)[0] for _ in range(20)] == [b.step(2)[0] for _ in range(20)]
    with pytest.raises(QLearnError, match="action must be an integer"):
        a.step(9)
    with pytest.raises(QLearnError, match="render_mode"):
        make("gridworld").as_gymnasium(render_mode="human")


def test_exported_env_samples_reward_noise():
    g = make("maximization-bias").as_gymnasium()
    rewards = []
    for i in range(400):
        g.reset(seed=i)
        g.step(0)
        rewards.append(g.step(i % 10)[1])
    assert np.mean(rewards) == pytest.approx(-0.1, abs=0.2) and np.std(rewards) == pytest.approx(1.0, abs=0.15)


class _TinyPEnv(gymnasium.Env):
    """A minimal toy-text style env with a hand-written P table."""

    def __init__(self, P, box=False):
        self.P = P
        self.observation_space = (
            gymnasium.spaces.Box(0, 1, (1,)) if box else gymnasium.spaces.Discrete(len(P))
        )
        self.action_space = gymnasium.spaces.Discrete(len(P[0]))
        self.initial_state_distrib = np.eye(len(P))[0]

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        return 0, {}

    def step(self, action):  # pragma: no cover - not used
        return 0, 0.0, True, False, {}


def test_from_gymnasium_custom_tables_and_their_errors():
    P = {0: {0: [(0.5, 1, 1.0, True), (0.5, 1, 3.0, True)]}, 1: {0: [(1.0, 1, 0.0, True)]}}
    mdp = from_gymnasium(_TinyPEnv(P)).to_mdp()
    assert mdp.transitions[0, 0, 1] == 1.0 and mdp.rewards[0, 0, 1] == 2.0  # weighted mean reward
    bad = {0: {0: [(0.5, 1, 0.0, True), (0.5, 1, 0.0, False)]}, 1: {0: [(1.0, 1, 0.0, True)]}}
    with pytest.raises(QLearnError, match="both as terminating and not"):
        from_gymnasium(_TinyPEnv(bad))
    with pytest.raises(QLearnError, match="Discrete observation and action spaces"):
        from_gymnasium(_TinyPEnv(P, box=True))
