"""IQL against VDN and QMIX on the cooperative tasks, with exact oracles, over seeds.

    python benchmarks/marl_coop.py [--seeds 8] [--steps-two-step 10000] [--steps-corridor 20000]

Three settings, each algorithm all seeds in one jitted program:

1. ``two-step`` (Rashid et al. 2018, §6.1): ε = 1 throughout, as the paper trains it, 10,000 env
   steps (5,000 episodes). The paper reports QMIX's greedy joint policy at 8 and VDN's at 7.
2. ``coop-corridor`` (ours, docs/algorithms/vdn.md) with the same protocol, ε = 1: the team
   reward is a sum of per-agent terms, so VDN represents Q* exactly; IQL's exact fixed point on
   this data takes the safe exit (8) instead of the corridor (10).
3. ``coop-corridor`` with ε annealed from 1 to 0.05 over the first half of 20,000 steps: IQL's
   fixed point enters once its partners explore with ε < 0.41, so IQL may recover here; this
   setting says how much of its failure is the exploration it learns from.
4. The same with a miskeyed agent costing 20 instead of 2: IQL's fixed point takes the safe exit
   for every ε above 0.041, so even ε = 0.05 at the end keeps it out of the corridor.

The score is exact: after every 1,000-step chunk, the team return of each seed's greedy joint
policy (every agent's own argmax), by policy evaluation on the joint MDP (γ = 1, the return
the papers report), against the optimum (value iteration). Writes
``benchmarks/results/marl_coop.json`` and ``benchmarks/results/marl_coop.png`` (mean and the
min-max band over seeds).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql
from qlearn.planning.coop import iql_fixed_point, joint_optimum

ALGOS = ("idqn", "vdn", "qmix")
OUT = Path(__file__).parent / "results"


def settings(args) -> list[dict]:
    full = dict(exploration_initial_eps=1.0, exploration_final_eps=1.0)
    annealed = dict(exploration_initial_eps=1.0, exploration_final_eps=0.05, exploration_fraction=0.5)
    return [
        dict(label="two-step, ε = 1", env="two-step", steps=args.steps_two_step, hp=full, iql_eps=1.0),
        dict(label="coop-corridor, ε = 1", env="coop-corridor", steps=args.steps_corridor, hp=full, iql_eps=1.0),
        dict(label="coop-corridor, ε 1 → 0.05", env="coop-corridor", steps=args.steps_corridor, hp=annealed,
             iql_eps=0.05),
        dict(label="coop-corridor penalty 20, ε 1 → 0.05", env="coop-corridor", env_kwargs={"penalty": 20.0},
             steps=args.steps_corridor, hp=annealed, iql_eps=0.05),
    ]


def run_one(setting: dict, algo: str, seeds: int) -> dict:
    from qlearn.train.marl.trainer import MarlTrainer

    t0 = time.perf_counter()
    env = ql.make(setting["env"], **setting.get("env_kwargs", {}))
    trainer = MarlTrainer(env, algo, steps=setting["steps"], seeds=seeds, chunk_steps=1000, **setting["hp"])
    while not trainer.done:
        trainer.run_chunk()
    run = trainer.result()
    final = run.greedy_return()
    return {
        "steps": [m["step"] for m in run.metrics],
        "greedy_return_per_seed": [m["greedy_return_per_seed"] for m in run.metrics],
        "final_greedy_return": final.tolist(),
        "final_mean": float(final.mean()),
        "seeds_optimal": int(np.sum(np.abs(final - joint_optimum(run.game, 1.0)) < 1e-6)),
        "wall_seconds_total": time.perf_counter() - t0,
        "wall_seconds_training": run.wall_seconds,
        "config": run.config,
    }


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(results["settings"]), figsize=(4.6 * len(results["settings"]), 3.6))
    colors = {"idqn": "tab:red", "vdn": "tab:blue", "qmix": "tab:green"}
    styles = {"idqn": "-", "vdn": "--", "qmix": ":"}  # lines that coincide stay visible
    for ax, s in zip(axes, results["settings"]):
        for algo in ALGOS:
            r = s["runs"][algo]
            x = np.array(r["steps"])
            y = np.array(r["greedy_return_per_seed"])
            ax.plot(x, y.mean(1), color=colors[algo], ls=styles[algo], lw=2, label=f"{algo} (mean)")
            ax.fill_between(x, y.min(1), y.max(1), color=colors[algo], alpha=0.15)
        ax.axhline(s["optimum"], color="k", ls="--", lw=1, label="optimum")
        ax.axhline(s["iql_fixed_point"], color="tab:red", ls=":", lw=1, label="IQL's exact fixed point")
        ax.set_title(s["label"], fontsize=10)
        ax.set_xlabel("env steps per seed")
        ax.set_ylabel("exact return of the greedy joint policy")
    axes[0].legend(fontsize=7, loc="lower right")
    fig.suptitle(f"IQL vs VDN vs QMIX, {results['seeds']} seeds (band: min-max over seeds)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--steps-two-step", type=int, default=10_000)
    parser.add_argument("--steps-corridor", type=int, default=20_000)
    args = parser.parse_args()
    results = {"seeds": args.seeds, "settings": []}
    for s in settings(args):
        game = ql.make(s["env"], **s.get("env_kwargs", {}))
        entry = {"label": s["label"], "env": s["env"], "env_kwargs": s.get("env_kwargs", {}), "steps": s["steps"],
                 "hyperparameters": s["hp"],
                 "optimum": joint_optimum(game, 1.0),
                 # IQL's fixed point under the exploration it ends with (its greedy choice made
                 # with the learners' γ = 0.99), as an undiscounted return
                 "iql_fixed_point": iql_fixed_point(game, 0.99, epsilon=s["iql_eps"], report_gamma=1.0),
                 "runs": {}}
        for algo in ALGOS:
            r = run_one(s, algo, args.seeds)
            entry["runs"][algo] = r
            print(f"{s['label']:<28} {algo:<5} final greedy return {r['final_mean']:.3f} "
                  f"({r['seeds_optimal']}/{args.seeds} seeds optimal; optimum {entry['optimum']:.3f}) "
                  f"in {r['wall_seconds_total']:.1f} s", flush=True)
        results["settings"].append(entry)
    OUT.mkdir(exist_ok=True)
    (OUT / "marl_coop.json").write_text(json.dumps(results, indent=1))
    plot(results, OUT / "marl_coop.png")
    print(f"wrote {OUT / 'marl_coop.json'} and {OUT / 'marl_coop.png'}")


if __name__ == "__main__":
    main()
