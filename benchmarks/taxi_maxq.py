"""MAXQ-Q against flat Q-learning on Taxi (Dietterich 2000, Figure 6), with exact values.

    python benchmarks/taxi_maxq.py [--steps 100000] [--seeds 16] [--every 5000]

Both learners: α = 0.5, ε = 0.1 (ε-greedy at every level of the hierarchy for MAXQ-Q), γ = 0.95,
Gymnasium's Taxi (time limit 200), ``--seeds`` seeds in one program each. Every ``--every``
steps, each seed's policy is evaluated *exactly* on the MDP: MAXQ-Q's recursively greedy
policy (on its stack of tasks, ``qlearn.planning.hierarchy``) and flat Q-learning's greedy
policy, against V* from value iteration. Dietterich measured the mean reward per trial over
online runs; the exact value of the learned policy is the noise-free version of the same curve.

Writes ``benchmarks/results/taxi_maxq.json`` and ``docs/img/taxi_maxq.png``; the numbers are in
docs/reproductions.md.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql
from qlearn.train.tabular.trainer import TabularTrainer

HERE = Path(__file__).resolve().parent
SETTINGS = {"alpha": 0.5, "epsilon": 0.1, "gamma": 0.95}


def curve(algo: str, steps: int, seeds: int, every: int) -> dict:
    trainer = TabularTrainer("taxi", algo, steps=steps, seeds=seeds, chunk_size=every, **SETTINGS)
    points, values, train_seconds = [], [], 0.0
    while not trainer.done:
        t = time.perf_counter()
        trainer.run_chunk()
        train_seconds += time.perf_counter() - t
        points.append(trainer.step)
        values.append(trainer.result().evaluate(exact=True).tolist())
    return {"steps": points, "values": values, "train_seconds": train_seconds}


def first_all_optimal(c: dict, optimum: float) -> int | None:
    for step, v in zip(c["steps"], c["values"]):
        if np.all(np.asarray(v) >= optimum - 1e-6):
            return step
    return None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--seeds", type=int, default=16)
    ap.add_argument("--every", type=int, default=5_000)
    args = ap.parse_args()
    optimum = float(ql.solve("taxi", gamma=SETTINGS["gamma"]).value)
    curves = {algo: curve(algo, args.steps, args.seeds, args.every) for algo in ("maxq-q", "q-learning")}
    summary = {}
    for algo, c in curves.items():
        v = np.asarray(c["values"])
        summary[algo] = {
            "first_step_all_seeds_optimal": first_all_optimal(c, optimum),
            "seeds_optimal_at": {str(s): int(np.sum(row >= optimum - 1e-6)) for s, row in zip(c["steps"], v)},
            "mean_value_at": {str(s): float(row.mean()) for s, row in zip(c["steps"], v)},
            "train_steps_per_second": args.steps * args.seeds / c["train_seconds"],
        }
    out = {"command": f"python benchmarks/taxi_maxq.py --steps {args.steps} --seeds {args.seeds} --every {args.every}",
           "settings": SETTINGS, "optimal_value": optimum, "curves": curves, "summary": summary}
    path = HERE / "results" / "taxi_maxq.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2) + "\n")
    plot(curves, optimum, HERE.parent / "docs" / "img" / "taxi_maxq.png", args.seeds)
    print(json.dumps({a: {k: s[k] for k in ("first_step_all_seeds_optimal", "train_steps_per_second")}
                      for a, s in summary.items()}, indent=2))


def plot(curves: dict, optimum: float, path: Path, seeds: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.2))
    for (algo, c), color in zip(curves.items(), ("#1f77b4", "#d62728")):
        v = np.asarray(c["values"])
        x = np.asarray(c["steps"])
        ax.plot(x, np.median(v, axis=1), color=color, lw=2, label=f"{algo} (median of {seeds} seeds)")
        ax.fill_between(x, np.percentile(v, 10, axis=1), np.percentile(v, 90, axis=1), color=color, alpha=0.2)
    ax.axhline(optimum, color="black", ls="--", lw=1, label=f"optimal V* = {optimum:.3f}")
    ax.set_ylim(max(-40.0, ax.get_ylim()[0]), optimum + 2)
    ax.set_xlabel("env steps")
    ax.set_ylabel("exact value of the greedy policy from the start")
    ax.set_title("Taxi: MAXQ-Q (Dietterich's hierarchy and abstractions) vs flat Q-learning")
    ax.legend(loc="lower right", fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
