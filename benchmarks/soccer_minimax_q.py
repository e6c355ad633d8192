"""Littman's soccer: how exploitable the learned policies are, exactly, and how fast Minimax-Q runs.

    python benchmarks/soccer_minimax_q.py [--steps 1000000] [--seeds 8] [--loop-steps 3000] [--no-speed]

1. Exploitability (the exact counterpart of Littman 1994's Table 3 challengers): Minimax-Q and
   independent Q-learning, each in self-play (Littman's MM, QQ) and against a uniformly random
   opponent (MR, QR), Littman's settings (α from 1 decaying by 0.9999954 per step to 0.01,
   ε = 0.2, γ = 0.9), ``--steps`` steps and ``--seeds`` seeds in one program each. For each
   learned agent-0 policy: its value when the other player answers with an exact best response
   (``qlearn.exploitability``), against the game value 0 (Shapley value iteration). Uniform
   random play is the baseline.
   And Littman's test protocol, computed exactly instead of sampled: with a draw declared with
   probability 0.1 per step, the probability that the learned agent 0 wins a decided game
   (P(A scores) / (P(A scores) + P(B scores)), undiscounted) against a uniformly random player
   (Littman's "vs. random"), against a rule-based player (his "vs. hand-built"; ours is
   ``qlearn.envs.games.soccer.hand_built_policy``, as Littman describes his only loosely) and
   against the exact best response to it (his "vs. challenger", where the challenger was itself
   learned by Q-learning).
2. Speed, side by side in one run: env steps per second of the jitted Minimax-Q (all seeds in one
   program, compile excluded, best of 3) against a plain NumPy + scipy (HiGHS) loop of the same
   algorithm on one seed (``--loop-steps`` steps). ``--no-speed`` skips it and keeps the speed
   section of the JSON file already there (marked with the date it was measured).

Writes ``benchmarks/results/soccer_minimax_q.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
from scipy.optimize import linprog

import qlearn as ql
from qlearn.envs.games import MarkovGame
from qlearn.envs.games.soccer import hand_built_policy
from qlearn.planning.games import best_response, exploitability, policy_values, shapley

RUNS = [("minimax-q", "self", "MM"), ("minimax-q", "random", "MR"), ("iql", "self", "QQ"), ("iql", "random", "QR")]


def _win_rate(draw_game, goals_game, pol_a, pol_b) -> np.ndarray:
    """P(A wins | a goal is scored), exactly, per seed (undiscounted; draws end each step w.p. 0.1)."""
    diff = policy_values(draw_game, [pol_a, pol_b], gamma=1.0)[..., 0]  # P(A) - P(B)
    total = policy_values(goals_game, [pol_a, pol_b], gamma=1.0)[..., 0]  # P(A) + P(B)
    return 0.5 * (total + diff) / total


def protocol(pol_a: np.ndarray) -> dict:
    """Littman's Table 3 columns for agent-0 policies ``pol_a`` (seeds, S, 5), computed exactly."""
    draw_game = ql.make("littman-soccer", draw_probability=0.1)
    goals = np.abs(draw_game.rewards)
    goals_game = MarkovGame(draw_game.transitions, goals, terminal=draw_game.terminal, initial=draw_game.initial)
    K, S = pol_a.shape[0], pol_a.shape[1]
    uniform = np.full((K, S, 5), 0.2)
    _, br = best_response(draw_game, [pol_a, uniform], agent=1, gamma=0.9999, return_policy=True)
    challenger = np.eye(5)[br]
    hand_built = np.broadcast_to(hand_built_policy(agent=1), (K, S, 5))
    return {"won_vs_random": _win_rate(draw_game, goals_game, pol_a, uniform).round(4).tolist(),
            "won_vs_hand_built": _win_rate(draw_game, goals_game, pol_a, hand_built).round(4).tolist(),
            "won_vs_best_response": _win_rate(draw_game, goals_game, pol_a, challenger).round(4).tolist()}


def exploitability_table(game, steps: int, seeds: int) -> list[dict]:
    rows = []
    for algo, opponent, label in RUNS:
        t = time.perf_counter()
        run = ql.train(game, algo=algo, steps=steps, seeds=seeds, opponent=opponent)
        e = run.exploitability(0.9)
        worst = e.worst_case[:, 0]
        table3 = protocol(run.policy(0))
        rows.append({"label": label, "algo": algo, "opponent": opponent, "worst_case_mean": float(worst.mean()),
                     "worst_case_per_seed": worst.round(4).tolist(),
                     "won_vs_random_mean": float(np.mean(table3["won_vs_random"])),
                     "won_vs_hand_built_mean": float(np.mean(table3["won_vs_hand_built"])),
                     "won_vs_best_response_mean": float(np.mean(table3["won_vs_best_response"])), **table3,
                     "seconds": round(time.perf_counter() - t, 1), "steps_per_second": run.metrics[-1]["sps"]})
        print(json.dumps(rows[-1]), flush=True)
    uniform = [np.full((game.num_states, 5), 0.2)] * 2
    rows.append({"label": "uniform random", "worst_case_mean": float(exploitability(game, uniform, 0.9).worst_case[0, 0]),
                 **protocol(uniform[0][None])})
    minimax = shapley(game, 0.9).policies[0][None]
    rows.append({"label": "Shapley minimax policy", "worst_case_mean": float(exploitability(
        game, [minimax[0], uniform[1]], 0.9).worst_case[0, 0]), **protocol(minimax)})
    hand_built = hand_built_policy(agent=0)
    rows.append({"label": "hand-built player (as A)", "worst_case_mean": float(exploitability(
        game, [hand_built, uniform[1]], 0.9).worst_case[0, 0]), **protocol(hand_built[None])})
    return rows


def _lp_value(M: np.ndarray) -> float:
    m, n = M.shape
    res = linprog(np.r_[np.zeros(m), -1.0], A_ub=np.c_[-M.T, np.ones(n)], b_ub=np.zeros(n),
                  A_eq=np.r_[np.ones(m), 0.0][None], b_eq=[1.0], bounds=[(0, None)] * m + [(None, None)],
                  method="highs")
    return float(res.x[-1])


def numpy_scipy_loop(game, steps: int, seed: int = 0) -> float:
    """Minimax-Q on one seed, written as people write it: NumPy tables, scipy's LP per update."""
    rng = np.random.default_rng(seed)
    mdp = game.joint()
    S = game.num_states
    Q, V = np.zeros((S, 5, 5)), np.zeros(S)
    pi = np.full((S, 5), 0.2)
    pi_o = np.full((S, 5), 0.2)
    s = rng.choice(S, p=game.initial)
    t0 = time.perf_counter()
    for t in range(steps):
        alpha = max(0.01, 0.9999954 ** t)
        a = rng.integers(5) if rng.random() < 0.2 else rng.choice(5, p=pi[s])
        o = rng.integers(5) if rng.random() < 0.2 else rng.choice(5, p=pi_o[s])
        j = a * 5 + o
        s2 = rng.choice(S, p=mdp.transitions[s, j])
        r, term = mdp.rewards[s, j, s2], mdp.terminates[s, j, s2]
        Q[s, a, o] += alpha * (r + 0.9 * (1 - term) * V[s2] - Q[s, a, o])
        V[s] = _lp_value(Q[s])
        s = rng.choice(S, p=game.initial) if term else s2
    return steps / (time.perf_counter() - t0)


def speed(game, seeds: int, loop_steps: int) -> dict:
    jitted = []
    ql.train(game, algo="minimax-q", steps=20_000, seeds=seeds)  # compile once
    for _ in range(3):
        run = ql.train(game, algo="minimax-q", steps=200_000, seeds=seeds)
        jitted.append(seeds * 200_000 / run.wall_seconds)
    loop = numpy_scipy_loop(game, loop_steps)
    out = {"jitted_steps_per_second": max(jitted), "jitted_runs": jitted, "seeds": seeds,
           "numpy_scipy_steps_per_second": loop, "ratio": max(jitted) / loop}
    print(json.dumps(out), flush=True)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1_000_000)
    p.add_argument("--seeds", type=int, default=8)
    p.add_argument("--loop-steps", type=int, default=3000)
    p.add_argument("--out", default="benchmarks/results")
    p.add_argument("--no-speed", action="store_true", help="keep the speed section of the existing JSON file")
    args = p.parse_args()
    game = ql.make("littman-soccer")
    value = float(shapley(game, 0.9).value[0])
    out = Path(args.out) / "soccer_minimax_q.json"
    if args.no_speed and out.exists():
        previous = json.loads(out.read_text())
        measured = {**previous["speed"], "measured_on": previous["speed"].get("measured_on", previous["date"])}
    else:
        measured = speed(game, args.seeds, args.loop_steps)
    result = {"command": " ".join(["python benchmarks/soccer_minimax_q.py", *sys.argv[1:]]), "date": time.strftime("%Y-%m-%d"),
              "steps": args.steps, "seeds": args.seeds, "game_value": value, "speed": measured,
              "exploitability": exploitability_table(game, args.steps, args.seeds)}
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(result, indent=1))
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
