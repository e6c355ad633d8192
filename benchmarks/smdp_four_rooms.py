"""SMDP-Q with the primitives against flat Q-learning on four rooms: the gap to V* against the
episode budget, for a constant and for decaying step sizes (issue 31, item 2).

    python benchmarks/smdp_four_rooms.py [--seeds 4] [--seed 4] [--budgets 1000,2000,5000,10000,20000,40000]

Both learners: start (1, 1), goal G1, γ = 0.9, ε = 0.1, q_init 0; SMDP-Q chooses among the 8
hallway options and the 4 primitive actions (whose SMDP optimum is V* = 0.0931093). For each step
size (``--alphas``; default the library's constant 0.1, ``linear:0.5,0.01,1`` — from 0.5 down to
0.01 over the whole budget — and ``exponential:0.5,0.01,0.999`` — per episode, at its floor 0.01
after about 3,900 episodes whatever the budget) and each budget, one run of ``--seeds`` seeds;
the gap is (V* − value)/V* with value the exact value of the greedy policy from the start:
``run.evaluate(exact=True, gamma=0.9)`` (for SMDP-Q the greedy option policy, each option run to
its termination). For SMDP-Q it also records the greedy choice at the start, the gap of the
interrupted greedy policy (``run.greedy_policy()``, evaluated with ``ql.evaluate_policy``) and the
share of the upper-left room's cells where the best primitive's Q(s, a) is still its initial 0
(never updated: SMDP-Q updates only the state where an option started).

Writes ``benchmarks/results/smdp_four_rooms.json`` and ``smdp_four_rooms.png`` (gap against
episodes, one panel per step size, mean of the seeds and their min–max band).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql

GAMMA = 0.9
ALPHAS = "0.1;linear:0.5,0.01,1;exponential:0.5,0.01,0.999"


def parse_alpha(text: str):
    return float(text) if ":" not in text else text


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", type=int, default=4)
    p.add_argument("--seed", type=int, default=4)
    p.add_argument("--budgets", default="1000,2000,5000,10000,20000,40000")
    p.add_argument("--alphas", default=ALPHAS, help="step sizes, separated by ';'")
    p.add_argument("--out", default="benchmarks/results")
    args = p.parse_args()
    budgets = [int(b) for b in args.budgets.split(",")]
    alphas = args.alphas.split(";")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    env = ql.make("four-rooms")
    mdp = env.to_mdp()
    hallway = ql.options.hallway_options(env)
    v_star = ql.solve(env, gamma=GAMMA).value
    smdp_opt = ql.solve(env, gamma=GAMMA, options=hallway, primitives=True)
    hallway_only = ql.solve(env, gamma=GAMMA, options=hallway).value
    start = int(np.argmax(mdp.initial))
    room0 = [env.state_of(*c) for c in env.rooms[0]]
    best_primitive = hallway.num_options + np.argmax(smdp_opt.q[room0, hallway.num_options:], axis=1)
    result: dict = {
        "command": f"python benchmarks/smdp_four_rooms.py --seeds {args.seeds} --seed {args.seed} "
                   f"--budgets {args.budgets} --alphas '{args.alphas}'",
        "v_star": v_star, "smdp_optimum": smdp_opt.value, "hallway_only_optimum": hallway_only,
        "hallway_only_gap": (v_star - hallway_only) / v_star, "gamma": GAMMA, "epsilon": 0.1,
        "seeds": args.seeds, "seed": args.seed, "runs": {},
    }
    for alpha in alphas:
        for algo in ("q-learning", "smdp-q"):
            key = f"{algo}, alpha {alpha}"
            rows = result["runs"][key] = {}
            for n in budgets:
                t = time.time()
                extra = {"options": hallway, "primitives": True} if algo == "smdp-q" else {}
                run = ql.train(env, algo=algo, episodes=n, seeds=args.seeds, seed=args.seed, gamma=GAMMA,
                               alpha=parse_alpha(alpha), epsilon=0.1, **extra)
                gap = (v_star - np.asarray(run.evaluate(exact=True, gamma=GAMMA))) / v_star
                row = {"gap": gap.tolist(), "seconds": round(time.time() - t, 2)}
                if algo == "smdp-q":
                    names = smdp_opt.options.names
                    row["start_choice"] = [names[c] for c in run.greedy_choices()[:, start]]
                    row["interrupted_gap"] = [(v_star - ql.evaluate_policy(env, pol, gamma=GAMMA)) / v_star
                                              for pol in run.greedy_policy()]
                    untrained = (run.q[:, room0, best_primitive] == 0.0).mean(axis=1)
                    row["room0_best_primitive_untrained"] = untrained.tolist()
                rows[str(n)] = row
                extra_text = (f"  start {row['start_choice']}  untrained {np.round(untrained, 2)}"
                              if algo == "smdp-q" else "")
                print(f"{key:>42} {n:>6}: gap mean {gap.mean():.3f} [{gap.min():.3f}, {gap.max():.3f}]"
                      f"{extra_text}  {row['seconds']}s", flush=True)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(alphas), figsize=(4.2 * len(alphas), 3.8), sharey=True, squeeze=False)
    for ax, alpha in zip(axes[0], alphas):
        for algo, color in (("q-learning", "tab:blue"), ("smdp-q", "tab:red")):
            rows = result["runs"][f"{algo}, alpha {alpha}"]
            g = np.array([rows[str(n)]["gap"] for n in budgets]) * 100
            label = algo if algo == "q-learning" else "smdp-q, hallway + primitives"
            ax.plot(budgets, g.mean(axis=1), "o-", color=color, label=label)
            ax.fill_between(budgets, g.min(axis=1), g.max(axis=1), color=color, alpha=0.2)
        ax.axhline(result["hallway_only_gap"] * 100, color="gray", ls="--", lw=1,
                   label="hallway options only (optimum)")
        ax.set_xscale("log")
        ax.set_xlabel("episodes")
        ax.set_title(f"α = {alpha}", fontsize=9)
        ax.grid(alpha=0.3)
    axes[0][0].set_ylabel(f"gap to V*, % (mean and range of {args.seeds} seeds)")
    axes[0][0].legend(fontsize=7)
    fig.suptitle("Four rooms, γ = 0.9, ε = 0.1: exact value of the greedy policy against V*", fontsize=10)
    fig.tight_layout()
    fig.savefig(out / "smdp_four_rooms.png", dpi=120)
    (out / "smdp_four_rooms.json").write_text(json.dumps(result, indent=1))
    print(f"wrote {out / 'smdp_four_rooms.json'} and {out / 'smdp_four_rooms.png'}")


if __name__ == "__main__":
    main()
