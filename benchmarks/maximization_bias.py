"""Sutton & Barto (2nd ed.) Example 6.7 / Figure 6.5: maximization bias, Q-learning vs Double Q.

    python benchmarks/maximization_bias.py [--runs 10000] [--out benchmarks/results]

Protocol (the book's): episodes start in A; left -> B (reward 0), right -> terminal (reward 0);
each of B's n = 10 actions ends the episode with a reward ~ N(-0.1, 1). epsilon-greedy with
epsilon 0.1 (ties broken at random), alpha 0.1, gamma 1, Q initialised to 0, 300 episodes,
10,000 runs. The curve is the fraction of runs whose first action of episode e (the action in
A) is *left*, read from the recorded transitions. The best an epsilon-greedy agent can do is
epsilon/2 = 5% left (it explores uniformly over A's two actions).

Writes ``maximization_bias.png`` and ``maximization_bias.json`` under ``--out``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

ALGOS = ("q-learning", "double-q")
LABELS = {"q-learning": "Q-learning", "double-q": "Double Q-learning"}
COLORS = {"q-learning": "tab:red", "double-q": "tab:green"}
HYPER = dict(alpha=0.1, gamma=1.0, epsilon=0.1)
OPTIMAL_LEFT = HYPER["epsilon"] / 2


def left_fraction_per_run(run, episodes: int) -> np.ndarray:
    """(runs, episodes) bool: whether each run's first action of each episode was left (0)."""
    tr = run.transitions
    valid = tr.get("valid", np.ones_like(tr["terminated"]))
    ep = tr["episode"]
    first = valid.copy()
    first[:, 1:] &= ep[:, 1:] != ep[:, :-1]  # the first recorded step of each episode
    k, t = np.nonzero(first)
    e = ep[k, t]
    keep = e < episodes
    k, t, e = k[keep], t[keep], e[keep]
    if not np.all(tr["obs"][k, t] == 0):
        raise RuntimeError("an episode did not start in A")
    out = np.zeros((run.seeds, episodes), dtype=bool)
    seen = np.zeros((run.seeds, episodes), dtype=bool)
    out[k, e] = tr["action"][k, t] == 0
    seen[k, e] = True
    if not seen.all():
        raise RuntimeError("some runs completed fewer episodes than asked for")
    return out


def run_experiment(runs: int = 10_000, episodes: int = 300, n_actions: int = 10, seed: int = 0,
                   algos=ALGOS) -> dict:
    import qlearn as ql

    env = ql.make("maximization-bias", n_actions=n_actions)
    summary = {
        "experiment": "Sutton & Barto Ex. 6.7 / Fig. 6.5 maximization bias",
        "env": "maximization-bias", "n_actions": n_actions,
        "runs": runs, "episodes": episodes, "seed": seed, **HYPER,
        "optimal_left_fraction": OPTIMAL_LEFT,
        "algorithms": {},
    }
    curves = {}
    for algo in algos:
        t0 = time.perf_counter()
        # At most 2 steps per episode: one chunk of 2 * episodes steps covers the whole budget
        # (the default 10,000-step chunk would make every run step 10,000 times; see
        # docs/reproductions.md).
        run = ql.train(env, algo=algo, episodes=episodes, seeds=runs, seed=seed, record_transitions=True,
                       chunk_size=2 * episodes, **HYPER)
        seconds = time.perf_counter() - t0
        left = left_fraction_per_run(run, episodes)
        frac = left.mean(axis=0)
        se = np.sqrt(frac * (1 - frac) / runs)
        per_run_early = left[:, :20].mean(axis=1)
        per_run_late = left[:, -100:].mean(axis=1)
        summary["algorithms"][algo] = {
            "left_fraction_episodes_1_20": float(per_run_early.mean()),
            "left_fraction_episodes_1_20_se": float(per_run_early.std(ddof=1) / np.sqrt(runs)),
            "left_fraction_episodes_201_300": float(per_run_late.mean()),
            "left_fraction_episodes_201_300_se": float(per_run_late.std(ddof=1) / np.sqrt(runs)),
            "peak_left_fraction": float(frac.max()),
            "peak_episode": int(frac.argmax()) + 1,
            "left_fraction_at": {str(e): float(frac[e - 1]) for e in (1, 2, 5, 10, 20, 50, 100, 200, 300)
                                 if e <= episodes},
            "final_q_A": {"left": float(run.q[:, 0, 0].mean()), "right": float(run.q[:, 0, 1].mean())},
            "train_seconds": seconds,
        }
        curves[algo] = (frac, se)
    return {"summary": summary, "curves": curves}


def plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["summary"]
    fig, ax = plt.subplots(figsize=(8, 5.2))
    for algo, (frac, se) in result["curves"].items():
        x = np.arange(1, len(frac) + 1)
        info = s["algorithms"][algo]
        ax.plot(x, 100 * frac, color=COLORS[algo], lw=1.6,
                label=f"{LABELS[algo]} (peak {100 * info['peak_left_fraction']:.0f}% at episode {info['peak_episode']})")
        ax.fill_between(x, 100 * (frac - 2 * se), 100 * (frac + 2 * se), color=COLORS[algo], alpha=0.2, lw=0)
    ax.axhline(100 * OPTIMAL_LEFT, color="k", ls="--", lw=1, label="optimal (ε-greedy): 5%")
    ax.set_ylim(0, 100)
    ax.set_xlim(1, s["episodes"])
    ax.set_xlabel("Episodes")
    ax.set_ylabel("% left actions from A")
    ax.set_title("Maximization bias (Sutton & Barto Ex. 6.7 / Fig. 6.5)\n"
                 f"{s['n_actions']} actions in B, rewards N(−0.1, 1); ε = {s['epsilon']}, α = {s['alpha']}, "
                 f"γ = {s['gamma']:g}; {s['runs']:,} runs (band: ±2 s.e.)")
    ax.legend(loc="upper right", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=10_000)
    parser.add_argument("--episodes", type=int, default=300)
    parser.add_argument("--n-actions", type=int, default=10, help="actions in B (the book's figure: 10)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = run_experiment(args.runs, args.episodes, args.n_actions, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    plot(result, args.out / "maximization_bias.png")
    summary = result["summary"]
    summary["total_seconds"] = time.perf_counter() - t0
    summary["platform"] = {"cpus": os.cpu_count(), "python": sys.version.split()[0]}
    (args.out / "maximization_bias.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"maximization bias, n = {args.n_actions}, {args.runs} runs x {args.episodes} episodes; "
          "fraction of runs going left in A:")
    for algo, info in summary["algorithms"].items():
        print(f"  {LABELS[algo]:18s} episodes 1-20: {info['left_fraction_episodes_1_20']:.4f} ± "
              f"{info['left_fraction_episodes_1_20_se']:.4f}   201-300: {info['left_fraction_episodes_201_300']:.4f} ± "
              f"{info['left_fraction_episodes_201_300_se']:.4f}   peak {info['peak_left_fraction']:.3f} at episode "
              f"{info['peak_episode']}   [{info['train_seconds']:.1f} s]")
    print(f"wrote {args.out}/maximization_bias.png, maximization_bias.json ({summary['total_seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
