"""``load-balancing``: the uniformized chain by hand, join-shortest-queue optimal with equal
servers (Winston 1977), a switching curve with unequal ones, and round robin's exact value on the
chain with its memory built here independently."""

from __future__ import annotations

import numpy as np
import pytest

import qlearn as ql
from qlearn.envs.applications import LoadBalancing, baseline_values
from qlearn.errors import QLearnError
from qlearn.planning import evaluate_policy


def test_one_state_of_the_uniformized_chain_by_hand():
    env = LoadBalancing(buffer=3, arrival=1.0, service=(2.0, 1.0), drop_cost=7.0)
    mdp = env.to_mdp()
    s = env.index(3, 1)  # queue 1 full
    total = 4.0
    np.testing.assert_allclose(mdp.transitions[s, 0, [env.index(3, 1), env.index(2, 1), env.index(3, 0)]],
                               [1 / total, 2 / total, 1 / total])
    assert mdp.transitions[s, 0] @ mdp.rewards[s, 0] == pytest.approx(-4.0 - 7.0 / total)  # 4 jobs, a drop w.p. 1/4
    assert mdp.transitions[s, 1, env.index(3, 2)] == pytest.approx(1 / total)


def test_with_equal_servers_join_shortest_queue_is_optimal():
    env = ql.make("load-balancing")
    solution = ql.solve(env)
    jsq = env.baselines()["join-shortest-queue"]
    q = np.asarray(solution.q)
    assert np.max(q.max(1) - q[np.arange(env.num_states), jsq]) < 1e-6  # JSQ's action is a best one everywhere
    assert baseline_values(env, env.gamma)["join-shortest-queue"] == pytest.approx(solution.value, rel=1e-8)


def test_with_unequal_servers_the_optimum_is_a_switching_curve_that_beats_jsq():
    env = LoadBalancing(service=(1.4, 0.6))
    solution = ql.solve(env)
    to_first = (solution.policy == 0).reshape(env.buffer + 1, env.buffer + 1)  # [n1, n2]
    assert np.all(to_first[1:] <= to_first[:-1]) and np.all(to_first[:, :-1] <= to_first[:, 1:])  # monotone curve
    assert to_first[1, 0] == 0 and to_first[2, 1]  # ... that is not join-shortest-queue: (2,1) goes to the fast one
    values = baseline_values(env, env.gamma)
    assert values["join-shortest-queue"] < solution.value - 5


def test_cheap_drops_make_turning_jobs_away_optimal():
    env = LoadBalancing(drop_cost=20.0)
    policy = ql.solve(env).policy
    assert policy[env.index(1, 10)] == 1  # into the full queue: the job is dropped on purpose


def test_round_robin_on_the_chain_with_its_memory():
    env = LoadBalancing(buffer=4, arrival=1.2, service=(1.0, 0.7))
    B, lam, (m1, m2) = env.buffer, env.arrival, env.service
    total = lam + m1 + m2
    S = (B + 1) ** 2
    P = np.zeros((2 * S, 2, 2 * S))  # states (n1, n2, next server); one action
    R = np.zeros((2 * S, 2, 2 * S))
    for k in (0, 1):
        for n1 in range(B + 1):
            for n2 in range(B + 1):
                i = k * S + n1 * (B + 1) + n2
                n = [n1, n2]
                full = n[k] == B
                n[k] = min(n[k] + 1, B)
                j = (1 - k) * S + n[0] * (B + 1) + n[1]
                P[i, 0, j] += lam / total
                R[i, 0, j] = -(n1 + n2) - (env.drop_cost if full else 0.0)
                for server, rate in ((0, m1), (1, m2)):
                    d = [n1, n2]
                    d[server] = max(d[server] - 1, 0)
                    j = k * S + d[0] * (B + 1) + d[1]
                    R[i, 0, j] = (R[i, 0, j] * P[i, 0, j] - (n1 + n2) * rate / total) / (P[i, 0, j] + rate / total)
                    P[i, 0, j] += rate / total
    P[:, 1], R[:, 1] = P[:, 0], R[:, 0]
    chain = ql.TabularMDP(P, R, initial=np.eye(2 * S)[0])
    expected = evaluate_policy(chain, np.zeros(2 * S, np.int64), env.gamma)
    assert baseline_values(env, env.gamma)["round-robin"] == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("kwargs, words", [
    (dict(arrival=-1.0), "arrival"),
    (dict(arrival=0), r"arrival must be a number in \(0\.0"),
    (dict(service=(1.0,)), "service must be two rates"),
    (dict(service=(1.0, 0.0)), r"service\[1\] must be a number in \(0\.0"),
    (dict(buffer=0), "buffer"),
    (dict(gamma=1.2), "gamma"),
])
def test_bad_parameters_get_one_sentence(kwargs, words):
    with pytest.raises(QLearnError, match=words):
        LoadBalancing(**kwargs)
