"""van Hasselt (2010), "Double Q-learning": Figure 1 (roulette), Figure 2 (grid world) and one table
of five estimators' bias against the exact values.

    python benchmarks/van_hasselt.py [--grid-runs 1000] [--weighted-runs 1000] [--roulette-runs 2] [--trials 20000]
                                     [--roulette-weighted] [--only ALGO ...]
    # writes benchmarks/results/van_hasselt.json and docs/img/van_hasselt.png
    # the paper's sizes: --grid-runs 10000 --weighted-runs 10000 --trials 100000
    # --only weighted-q --weighted-runs 10000: rerun one estimator, keep the file's other rows

Grid (Figure 2): ``van-hasselt-grid``, γ = 0.95, ε(s) = 1/√n(s) (``epsilon="poly:0.5"``), α = 1/n(s, a)
or 1/n(s, a)^0.8, 10,000 steps per run; every 100 steps we record the reward per step over those 100
steps and max_a Q(start), averaged over the runs (all runs are seeds of one engine run).
Roulette (Figure 1): ``roulette``, γ = 0.95, the agent bets uniformly at random (ε = 1) so that
each of the A actions is updated about once per A steps; a "trial" is A steps (the paper updates
all actions synchronously once per trial). We record the mean Q over the bets.
The exact values come from value iteration on the same MDPs (their mean rewards).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "src"))

from qlearn.envs.registry import make  # noqa: E402
from qlearn.planning import value_iteration  # noqa: E402
from qlearn.train.tabular.trainer import TabularTrainer  # noqa: E402

GAMMA = 0.95
GRID_STEPS, WINDOW = 10_000, 100
LINEAR, POLY = {"alpha": "poly:1"}, {"alpha": "poly:0.8"}
# (label, algo, hyperparameters, in Figure 2)
ESTIMATORS = [
    ("Q-learning, α = 1/n", "q-learning", LINEAR),
    ("Q-learning, α = 1/n^0.8", "q-learning", POLY),
    ("Double Q, α = 1/n", "double-q", LINEAR),
    ("Double Q, α = 1/n^0.8", "double-q", POLY),
    ("Maxmin Q (N = 2), α = 1/n", "maxmin-q", {**LINEAR, "n_tables": 2}),
    ("Weighted Q, α = 1/n", "weighted-q", LINEAR),
]
ROULETTE = ESTIMATORS[:5]  # Weighted Q on 162 actions (~5k steps/s here) only with --roulette-weighted


def grid_curves(algo: str, hp: dict, runs: int) -> dict:
    trainer = TabularTrainer("van-hasselt-grid", algo, steps=GRID_STEPS, seeds=runs, seed=0, chunk_size=WINDOW,
                             gamma=GAMMA, epsilon="poly:0.5", **hp)
    start = trainer.env.start
    finished, before = 0.0, 0.0
    reward, q_start = [], []
    t0 = time.perf_counter()
    while not trainer.done:
        m = trainer.run_chunk()
        if m["chunk_episodes"]:
            finished += m["return_mean"] * m["chunk_episodes"]
        total = finished + float(np.sum(np.asarray(trainer.state.ep_return, np.float64)))
        reward.append((total - before) / (runs * WINDOW))
        before = total
        q_start.append(float(trainer.q_tables()[:, start].max(-1).mean()))
    final = trainer.q_tables()[:, start].max(-1)
    return {"reward_per_step": reward, "max_q_start": q_start, "final_max_q_start_sd": float(final.std()),
            "seconds": time.perf_counter() - t0}


def roulette_curve(algo: str, hp: dict, runs: int, trials: int, points: int = 60,
                   per_chunk: int | None = None) -> dict:
    """Mean Q over the bets at about ``points`` log-spaced trial counts."""
    A = make("roulette").num_actions
    per_chunk = per_chunk or max(1, trials // 2000)  # trials per chunk: the curve starts at this many
    trainer = TabularTrainer("roulette", algo, steps=trials * A, seeds=runs, seed=0, chunk_size=per_chunk * A,
                             gamma=GAMMA, epsilon=1.0, **hp)
    marks = set(np.unique(np.geomspace(per_chunk, trials, points).astype(int) // per_chunk * per_chunk))
    x, mean_q = [], []
    t0 = time.perf_counter()
    while not trainer.done:
        trainer.run_chunk()
        done = trainer.step // A
        if done in marks or trainer.done:
            x.append(done)
            mean_q.append(float(trainer.q_tables()[:, 0, :-1].mean()))
    return {"trials": x, "mean_q_bets": mean_q, "seconds": time.perf_counter() - t0}


def plot(results: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(16, 4.5))
    for label, r in results["roulette"]["curves"].items():
        axes[0].plot(r["trials"], r["mean_q_bets"], label=f"{label} ({r.get('runs', results['roulette']['runs'])} runs)")
    axes[0].axhline(results["roulette"]["exact_mean_q_bets"], color="k", lw=0.8, ls="--", label="exact")
    axes[0].set(xscale="log", xlabel="trials (A steps each)", ylabel="mean Q over the bets ($)",
                title="Roulette")
    steps = np.arange(1, GRID_STEPS // WINDOW + 1) * WINDOW
    for label, r in results["grid"]["curves"].items():
        axes[1].plot(steps, r["reward_per_step"], label=label, lw=1)
        axes[2].plot(steps, r["max_q_start"], label=label, lw=1)
    axes[1].axhline(0.2, color="k", lw=0.8, ls="--", label="optimal (+0.2)")
    axes[2].axhline(results["grid"]["exact_max_q_start"], color="k", lw=0.8, ls="--", label="exact")
    axes[1].set(xlabel="steps", ylabel=f"reward per step (mean over {WINDOW} steps)",
                title=f"Grid world ({results['grid']['runs']} runs)")
    axes[2].set(xlabel="steps", ylabel="max_a Q(start, a)", title="Grid world: value of the start")
    for ax in axes:
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)


def table(results: dict) -> list[dict]:
    g, r = results["grid"], results["roulette"]
    rows = []
    for label, _, _ in ESTIMATORS:
        gc = g["curves"][label]
        row = {"estimator": label, "grid_runs": gc["runs"], "grid_max_q_start": gc["max_q_start"][-1],
               "grid_max_q_start_se": gc["final_max_q_start_sd"] / np.sqrt(gc["runs"]),
               "grid_bias": gc["max_q_start"][-1] - g["exact_max_q_start"],
               "grid_reward_per_step_last_1000": float(np.mean(gc["reward_per_step"][-1000 // WINDOW:])),
               "grid_reward_per_step_all": float(np.mean(gc["reward_per_step"]))}
        if label in r["curves"]:
            rc = r["curves"][label]
            q = rc["mean_q_bets"][-1]
            row.update(roulette_mean_q_bets=q, roulette_bias=q - r["exact_mean_q_bets"],
                       roulette_trials=rc["trials"][-1], roulette_runs=rc.get("runs", r["runs"]))
        rows.append(row)
    return rows


def markdown(rows: list[dict], results: dict) -> str:
    """The table of docs/reproductions.md."""
    g, r = results["grid"], results["roulette"]
    out = [f"| estimator | grid runs | max_a Q(start) (exact {g['exact_max_q_start']:.4f}) | bias | reward/step, "
           f"last 1,000 steps | roulette runs × trials | roulette mean Q(bets) at the end (exact "
           f"{r['exact_mean_q_bets']:.4f}) | bias |", "|---|---|---|---|---|---|---|---|"]
    for row in rows:
        roul = (f"{row['roulette_runs']} × {row['roulette_trials']:,} | {row['roulette_mean_q_bets']:.3f} | "
                f"{row['roulette_bias']:+.3f}" if "roulette_bias" in row else "not run | – | –")
        out.append(f"| {row['estimator']} | {row['grid_runs']:,} | {row['grid_max_q_start']:.3f} ± "
                   f"{row['grid_max_q_start_se']:.3f} | {row['grid_bias']:+.3f} | "
                   f"{row['grid_reward_per_step_last_1000']:+.3f} | {roul} |")
    return "\n".join(out)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grid-runs", type=int, default=1000)
    ap.add_argument("--weighted-runs", type=int, default=1000, help="grid runs of Weighted Q (~4x slower)")
    ap.add_argument("--roulette-runs", type=int, default=2)
    ap.add_argument("--trials", type=int, default=20_000)
    ap.add_argument("--only", nargs="+", metavar="ALGO", choices=sorted({e[1] for e in ESTIMATORS}),
                    help="run these estimators only and merge their rows into the existing --out file "
                         "(the other rows, and their sizes, stay as they were)")
    ap.add_argument("--roulette-weighted", action="store_true",
                    help="run Weighted Q on roulette too (~5k env steps/s at 162 actions: 50,000 trials take ~25 min per run)")
    ap.add_argument("--out", type=Path, default=REPO / "benchmarks" / "results" / "van_hasselt.json")
    ap.add_argument("--figure", type=Path, default=REPO / "docs" / "img" / "van_hasselt.png")
    args = ap.parse_args(argv)

    grid_env, roulette_env = make("van-hasselt-grid"), make("roulette")
    exact_grid = float(value_iteration(grid_env.to_mdp(), gamma=GAMMA).q[grid_env.start].max())
    exact_bets = float(value_iteration(roulette_env.to_mdp(), gamma=GAMMA).q[0, :-1].mean())
    command = "python benchmarks/van_hasselt.py " + " ".join(argv if argv is not None else sys.argv[1:])
    results = {
        "command": command,
        "gamma": GAMMA,
        "grid": {"runs": args.grid_runs, "weighted_runs": args.weighted_runs, "steps": GRID_STEPS,
                 "window": WINDOW, "epsilon": "poly:0.5",
                 "exact_max_q_start": exact_grid, "curves": {}},
        "roulette": {"runs": args.roulette_runs, "trials": args.trials, "epsilon": 1.0,
                     "exact_mean_q_bets": exact_bets, "curves": {}},
    }
    if args.only:  # keep the other rows of the earlier file; each curve records its own size
        results = json.loads(args.out.read_text())
        results.setdefault("commands", [results["command"]]).append(command)
    selected = [e for e in ESTIMATORS if not args.only or e[1] in args.only]
    roulette = ROULETTE + ([e for e in ESTIMATORS if e[1] == "weighted-q"] if args.roulette_weighted else [])
    for label, algo, hp in selected:
        runs = args.weighted_runs if algo == "weighted-q" else args.grid_runs
        results["grid"]["curves"][label] = c = grid_curves(algo, hp, runs)
        c["runs"] = runs
        print(f"grid      {label:28s} max_a Q(start) {c['max_q_start'][-1]:8.3f}  reward/step "
              f"{np.mean(c['reward_per_step'][-10:]):7.3f}  ({c['seconds']:.0f} s)", flush=True)
    for label, algo, hp in [e for e in roulette if e in selected]:
        results["roulette"]["curves"][label] = c = roulette_curve(algo, hp, args.roulette_runs, args.trials)
        c.update(runs=args.roulette_runs, trials_run=args.trials)
        print(f"roulette  {label:28s} mean Q(bets) {c['mean_q_bets'][-1]:8.3f}  ({c['seconds']:.0f} s)", flush=True)
    results["table"] = table(results)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_suffix(".tmp")
    tmp.write_text(json.dumps(results, indent=1))
    tmp.replace(args.out)
    plot(results, args.figure)
    print(markdown(results["table"], results))
    return results


if __name__ == "__main__":
    main()
