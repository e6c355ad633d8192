"""Fast learning checks: DQN (and its options) and PQN learn the exact Q* of a tiny chain.

The env is ``"chain-jax"`` (``qlearn.envs.jax_chain``): 5 states in a row, one-hot
observations, left/right, +1 for entering the right end (which terminates), 0 otherwise, a
20-step time limit. The oracle is the exact solver's Q* of the same MDP (``env.to_mdp()``,
``qlearn.solve``), itself checked against the closed form Q*(s, right) = γ^(3-s),
Q*(s, left) = γ·V*(max(s-1, 0)). With γ = 0.9 the actions differ by 0.07 to 0.19 in value,
so a learner that ascends its loss, ignores γ or never refreshes its target misses by far
more than the tolerance (docs/mutation.md lists what these tests kill).

Each test is one run of ``SEEDS`` seeds through the public API (``qlearn.train`` and
``DeepRun.q_values``) and asserts max |Q - Q*| over every non-terminal state and both actions
for every seed. Measured errors (12 seeds: seed bases 0, 10, 20 × 4 seeds): at most 0.0014 for
the one-step DQN variants (tolerance 0.02), 0.016 for PQN (0.04) and 0.020 for the default
3-step DQN against its own fixed point (0.04; see ``nstep_fixed_point``).

DQN trains every 16 steps for 8 gradient steps rather than its CartPole default (every 256 for
128): the target net only moves between rounds, so a 3000-step run with the default schedule
does 11 Bellman backups, too few to forget an unlucky initialisation (one dueling seed of 12
was still 0.34 off).
"""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.jax_envs import make_jax_env

GAMMA = 0.9
SEEDS = 4
STEPS = 3000
# small nets and buffers: each run compiles in ≈ 3 s at the fast tests' XLA level and runs in < 1 s
SCHEDULE = dict(train_freq=16, gradient_steps=8)
ONE_STEP = dict(net_arch=(32,), buffer_size=5000, learning_starts=200, n_step=1, gamma=GAMMA, **SCHEDULE)
TOL = 0.02


@pytest.fixture(scope="module")
def chain():
    env, params = make_jax_env("chain-jax")
    mdp = env.to_mdp(params)
    live = np.flatnonzero(~mdp.terminal)
    obs = np.eye(env.n_states, dtype=np.float32)[live]
    return env, params, mdp, live, obs


@pytest.fixture(scope="module")
def qstar(chain):
    _, _, mdp, live, _ = chain
    return ql.solve(mdp, gamma=GAMMA).q[live]


def nstep_fixed_point(mdp, gamma: float, n: int, eps: float, iterations: int = 500) -> np.ndarray:
    """The fixed point of uncorrected n-step Q-learning when the data come from ε-greedy
    behaviour w.r.t. the learned Q (as DQN's buffer holds): Q(s, a) = E[r_0 + γ r_1 + ... +
    γ^(n-1) r_(n-1) + γ^n max_a' Q(s_n, a')], a_0 = a, a_1..a_(n-1) ε-greedy, the sum stopping at a
    termination. It is not Q*: exploratory steps inside the window lower it (by 0.03 to 0.05
    here with ε = 0.3). Truncations (20-step limit) are ignored: rare at this ε."""
    R, C = mdp.mean_rewards, mdp.continue_prob  # (S, A), (S, A, S') without terminating mass
    S, A = R.shape
    q = np.zeros((S, A))
    for _ in range(iterations):
        mu = (1 - eps) * np.eye(A)[q.argmax(1)] + eps / A
        w = q.max(1)  # value of the state the window bootstraps from
        for _ in range(n - 1):
            w = (mu * (R + gamma * (C @ w))).sum(1)
        q = R + gamma * (C @ w)
        q[mdp.terminal] = 0.0
    return q


def _errors(run, obs, target) -> np.ndarray:
    """max |Q - target| over states and actions, per seed."""
    return np.array([np.abs(run.q_values(obs, s) - target).max() for s in range(run.seeds)])


# -- the env and its oracle ------------------------------------------------------------------


def test_oracle_is_the_closed_form(chain, qstar):
    env, _, mdp, live, _ = chain
    assert env.n_states == 5 and live.tolist() == [0, 1, 2, 3]
    v = GAMMA ** (3 - live)  # V*(s): walk right, +1 on entering state 4
    np.testing.assert_allclose(qstar[:, 1], v, rtol=1e-9)
    np.testing.assert_allclose(qstar[:, 0], GAMMA * v[np.maximum(live - 1, 0)], rtol=1e-9)


def test_env_steps_as_its_mdp(chain):
    """Every (state, action) of the JAX env against the TabularMDP the oracle solves: next
    state, reward, termination, the final observation and the autoreset; then the time limit."""
    import jax
    import jax.numpy as jnp

    from qlearn.envs.jax_chain import ChainState

    env, params, mdp, live, _ = chain
    key = jax.random.PRNGKey(0)
    step = jax.jit(env.step)
    for s in range(env.n_states - 1):
        for a in range(2):
            obs, state, r, term, trunc, info = step(key, ChainState(jnp.int32(s), jnp.int32(0)), a, params)
            s2 = int(np.argmax(mdp.transitions[s, a]))
            assert mdp.transitions[s, a, s2] == 1.0
            np.testing.assert_array_equal(info["final_observation"], np.eye(5)[s2])
            assert float(r) == mdp.rewards[s, a, s2] and bool(term) == bool(mdp.terminal[s2]) and not bool(trunc)
            if mdp.terminal[s2]:  # autoreset: a fresh start state, time 0
                assert int(state.time) == 0 and int(state.position) in live.tolist()
                np.testing.assert_array_equal(obs, np.eye(5)[int(state.position)])
            else:
                assert int(state.position) == s2 and int(state.time) == 1
                np.testing.assert_array_equal(obs, np.eye(5)[s2])
    # the time limit truncates (and does not terminate) on the 20th step
    _, state, _, term, trunc, info = step(key, ChainState(jnp.int32(0), jnp.int32(19)), 0, params)
    assert bool(trunc) and not bool(term) and int(state.time) == 0
    np.testing.assert_array_equal(info["final_observation"], np.eye(5)[0])
    # starts are uniform over the live states
    starts = jax.vmap(lambda k: env.reset(k, params)[1].position)(jax.random.split(key, 4000))
    np.testing.assert_allclose(np.bincount(np.asarray(starts), minlength=5) / 4000, mdp.initial, atol=0.03)


def test_env_options_by_name():
    from qlearn.errors import QLearnError

    env, params = make_jax_env("chain-jax", n_states=3, max_steps_in_episode=4, step_reward=-0.5)
    q = ql.solve(env.to_mdp(params), gamma=GAMMA).q
    v0 = -0.5 + GAMMA * 1.0  # from state 0: one step right, then the goal
    np.testing.assert_allclose(q[:2], [[-0.5 + GAMMA * v0, v0], [-0.5 + GAMMA * v0, 1.0]], rtol=1e-9)
    assert params.max_steps_in_episode == 4
    with pytest.raises(QLearnError, match="does not take"):
        make_jax_env("chain-jax", n_state=3)


# -- DQN -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name,options",
    [
        ("dqn", dict(double=False)),
        ("double", dict(double=True)),
        ("dueling", dict(double=False, dueling=True)),
        ("prioritized", dict(double=False, prioritized=True)),
        ("c51", dict(double=False, distributional=True, num_atoms=11, v_min=-0.5, v_max=1.5)),
    ],
)
def test_dqn_one_step_variants_learn_qstar(chain, qstar, name, options):
    obs = chain[4]
    run = ql.train("chain-jax", algo="dqn", steps=STEPS, seeds=SEEDS, seed=0, **ONE_STEP, **options)
    err = _errors(run, obs, qstar)
    assert np.all(err < TOL), (name, err)


def test_dqn_default_three_step_learns_its_fixed_point(chain, qstar):
    """The default config (Double DQN, 3-step returns). Uncorrected n-step targets over
    ε-greedy data do not converge to Q* but to ``nstep_fixed_point``; a constant ε = 0.3 keeps
    every action well covered and a buffer of two thirds of the run forgets the first steps
    (taken greedily w.r.t. the untrained net). The 3-step machinery is what is checked: its fixed
    point is 0.03-0.05 below Q*, the learned Q is nearer to it than to Q* (measured ≤ 0.020 from
    it, ≥ 0.059 from Q*), and undiscounted window rewards would give Q(1, right) = 1, not 0.81."""
    _, _, mdp, live, obs = chain
    eps = 0.3
    target = nstep_fixed_point(mdp, GAMMA, 3, eps)[live]
    assert 0.04 < np.abs(target - qstar).max() < 0.06
    run = ql.train(
        "chain-jax", algo="dqn", steps=STEPS, seeds=SEEDS, seed=0, net_arch=(32,), buffer_size=2000,
        learning_starts=200, gamma=GAMMA, exploration_initial_eps=eps, exploration_final_eps=eps, **SCHEDULE,
    )
    assert run.config["n_step"] == 3 and run.config["double"] is True
    err = _errors(run, obs, target)
    assert np.all(err < 0.04), err
    assert np.all(err < _errors(run, obs, qstar)), err


# -- PQN -------------------------------------------------------------------------------------


def test_pqn_learns_qstar(chain, qstar):
    """PQN's Q(λ) (λ = 0.65) over ε-greedy rollouts is biased towards the behaviour's values by
    ≈ ε·gap (< 0.01 at the final ε 0.05); no target net, no replay."""
    obs = chain[4]
    run = ql.train(
        "chain-jax", algo="pqn", steps=8192, seeds=SEEDS, seed=0, num_envs=8, num_steps=16,
        num_minibatches=4, num_epochs=2, net_arch=(32,), learning_rate=0.03, gamma=GAMMA,
    )
    err = _errors(run, obs, qstar)
    assert np.all(err < 0.04), err
