"""Sutton & Barto (2nd ed.) Example 6.6, cliff walking: Q-learning vs Sarsa vs Expected Sarsa.

    python benchmarks/cliff_walking.py [--runs 50] [--out benchmarks/results]

Protocol (the book's): the 4x12 cliff world, -1 per step, -100 and back to the start for
stepping into the cliff, gamma 1, epsilon-greedy with epsilon 0.1, alpha 0.5, 500 episodes,
Q initialised to 0. All runs (seeds) of one algorithm train in one jitted program.

Writes, under ``--out``:

* ``cliff_walking.png`` — the online return per episode (the sum of rewards collected while
  learning, epsilon-greedy, i.e. ``run.episode_returns``) averaged over runs and smoothed,
  like the book's figure;
* ``cliff_paths.png`` — each algorithm's learned greedy path from the start (the one most
  runs learned), drawn on the grid;
* ``cliff_walking.json`` — the numbers: per algorithm the mean online return over episodes
  101-500 with its run-to-run standard deviation and standard error, the greedy path
  lengths over runs, and the exact (gamma 1) value of each run's greedy policy.

Reference ([M] in shared/REFERENCES.md): episodes 101-500, >= 50 runs: Q-learning about -50
(it learns the optimal edge path, 13 steps, and falls off the cliff while exploring), Sarsa
about -27, Expected Sarsa about -21. V*(start) = -13 [C].
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

ALGOS = ("q-learning", "sarsa", "expected-sarsa")
LABELS = {"q-learning": "Q-learning", "sarsa": "Sarsa", "expected-sarsa": "Expected Sarsa"}
COLORS = {"q-learning": "tab:red", "sarsa": "tab:blue", "expected-sarsa": "tab:green"}
BOOK = {"q-learning": -50.0, "sarsa": -27.0, "expected-sarsa": -21.0}
HYPER = dict(alpha=0.5, gamma=1.0, epsilon=0.1)
WINDOW = (100, 500)  # episodes 101..500 (0-based slice 100:500)
CHUNK = 25_000


def greedy_path(mdp, policy, max_steps: int = 200):
    """States visited by the deterministic greedy policy from the start, and whether it reached
    a terminal state without falling into the cliff (a fall sends it back to the start, so a
    fall or a loop shows up as a repeated state). Returns (states, reached)."""
    succ = mdp.successors
    s = int(np.flatnonzero(mdp.initial)[0])
    states = [s]
    seen = {s}
    for _ in range(max_steps):
        a = int(policy[s])
        s2 = int(succ.next_state[s, a, 0])
        done = bool(succ.terminates[s, a, 0])
        states.append(s2)
        if done:
            return states, True
        if s2 in seen:
            return states, False
        seen.add(s2)
        s = s2
    return states, False


def exact_value(env, policy):
    """Exact gamma-1 value of a greedy policy from the start; None where it never terminates."""
    import qlearn as ql

    try:
        return float(ql.evaluate_policy(env, policy, gamma=1.0))
    except ql.QLearnError:
        return None


def smooth(x: np.ndarray, w: int) -> np.ndarray:
    """Trailing moving average over up to ``w`` episodes (the first points use what exists)."""
    c = np.cumsum(np.insert(x, 0, 0.0))
    out = np.empty_like(x, dtype=float)
    for i in range(len(x)):
        lo = max(0, i + 1 - w)
        out[i] = (c[i + 1] - c[lo]) / (i + 1 - lo)
    return out


def run_experiment(runs: int = 50, episodes: int = 500, seed: int = 0, algos=ALGOS) -> dict:
    """Train every algorithm and compute the statistics (no plotting). Returns a dict with the
    JSON-able ``summary`` and the raw arrays under ``arrays`` (not written to JSON)."""
    import qlearn as ql

    env = ql.make("cliffwalking")
    mdp = env.to_mdp()
    v_star = float(ql.solve(env, gamma=1.0).value)
    summary = {
        "experiment": "Sutton & Barto Ex. 6.6 cliff walking",
        "env": "cliffwalking",
        "runs": runs, "episodes": episodes, "seed": seed, **HYPER,
        "window": f"episodes {WINDOW[0] + 1}-{min(WINDOW[1], episodes)}",
        "v_star_start": v_star,
        "algorithms": {},
    }
    arrays = {}
    for algo in algos:
        t0 = time.perf_counter()
        # One 25,000-step chunk covers 500 episodes of every run (Sarsa needs up to ~21,000
        # steps): with the default 10,000-step chunks the engine compiles its program twice
        # (see docs/reproductions.md, "Library issues"), which dominates the runtime here.
        run = ql.train(env, algo=algo, episodes=episodes, seeds=runs, seed=seed, chunk_size=CHUNK, **HYPER)
        seconds = time.perf_counter() - t0
        returns = run.episode_returns  # (runs, episodes): online, epsilon-greedy returns
        if np.isnan(returns).any():
            raise RuntimeError(f"{algo}: some runs completed fewer than {episodes} episodes")
        per_run = returns[:, WINDOW[0]:WINDOW[1]].mean(axis=1)
        sd = float(per_run.std(ddof=1)) if runs > 1 else 0.0
        policies = run.greedy_policy()
        paths, lengths, values = [], [], []
        for p in policies:
            states, reached = greedy_path(mdp, p)
            paths.append(tuple(states) if reached else None)
            lengths.append(len(states) - 1 if reached else None)
            values.append(exact_value(env, p))
        counts = Counter(p for p in paths if p is not None)
        modal, modal_count = counts.most_common(1)[0] if counts else (None, 0)
        length_hist = Counter("no path" if n is None else str(n) for n in lengths)
        summary["algorithms"][algo] = {
            "mean_online_return": float(per_run.mean()),
            "run_sd": sd,
            "standard_error": sd / np.sqrt(runs),
            "book": BOOK.get(algo),
            "mean_online_return_first_100": float(returns[:, :100].mean()),
            "greedy_path_lengths": dict(sorted(length_hist.items(), key=lambda kv: (len(kv[0]), kv[0]))),
            "fraction_13_step_path": float(np.mean([n == 13 for n in lengths])),
            "modal_path_length": len(modal) - 1 if modal else None,
            "modal_path_runs": int(modal_count),
            "modal_path_states": list(modal) if modal else None,
            "fraction_greedy_value_optimal": float(np.mean([v == v_star for v in values])),
            "mean_greedy_value": (float(np.mean([v for v in values if v is not None]))
                                  if any(v is not None for v in values) else None),
            "runs_greedy_never_terminates": int(sum(v is None for v in values)),
            "train_seconds": seconds,
        }
        arrays[algo] = {"returns": returns, "per_run": per_run, "lengths": lengths, "values": values,
                        "modal": modal}
    return {"summary": summary, "arrays": arrays, "env": env}


def plot_returns(result: dict, path: Path, smoothing: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = result["summary"]
    fig, ax = plt.subplots(figsize=(8, 5.2))
    for algo, arr in result["arrays"].items():
        info = s["algorithms"][algo]
        curve = smooth(arr["returns"].mean(axis=0), smoothing)
        ax.plot(np.arange(1, len(curve) + 1), curve, color=COLORS[algo], lw=1.6,
                label=f"{LABELS[algo]} (eps. 101–500: {info['mean_online_return']:.1f} ± {info['standard_error']:.1f})")
    ax.set_ylim(-100, 0)
    ax.set_xlim(0, s["episodes"])
    ax.axvline(100.5, color="0.7", lw=0.8, ls=":")
    ax.axhline(s["v_star_start"], color="0.4", lw=0.8, ls="--", label="optimal return (−13)")
    ax.set_xlabel("Episode")
    ax.set_ylabel("Sum of rewards during episode")
    ax.set_title("Cliff walking (Sutton & Barto Ex. 6.6): online performance\n"
                 f"ε = {s['epsilon']}, α = {s['alpha']}, γ = {s['gamma']:g}; mean of {s['runs']} runs, "
                 f"{smoothing}-episode moving average")
    ax.legend(loc="lower right", fontsize=9)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def plot_paths(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    env = result["env"]
    layout = env.layout()
    rows, cols = layout.shape
    algos = list(result["arrays"])
    fig, axes = plt.subplots(len(algos), 1, figsize=(8, 2.35 * len(algos)))
    axes = np.atleast_1d(axes)
    fills = {"C": "#444444", "S": "#cde6c7", "G": "#f7e3a1"}
    for ax, algo in zip(axes, algos):
        info = result["summary"]["algorithms"][algo]
        for r in range(rows):
            for c in range(cols):
                k = str(layout.kind[r, c])
                ax.add_patch(Rectangle((c, rows - 1 - r), 1, 1, facecolor=fills.get(k, "white"),
                                       edgecolor="0.75", lw=0.8))
                if k in ("S", "G"):
                    ax.text(c + 0.5, rows - 0.5 - r, k, ha="center", va="center", fontsize=11, weight="bold")
        ax.text(cols / 2, 0.5, "The Cliff", ha="center", va="center", color="white", fontsize=10)
        modal = result["arrays"][algo]["modal"]
        if modal:
            xs = [s % cols + 0.5 for s in modal]
            ys = [rows - 0.5 - s // cols for s in modal]
            ax.plot(xs, ys, color=COLORS[algo], lw=2.5, marker="o", ms=3.5)
            ax.annotate("", xy=(xs[-1], ys[-1]), xytext=(xs[-2], ys[-2]),
                        arrowprops=dict(arrowstyle="->", color=COLORS[algo], lw=2.5))
            n = info["modal_path_length"]
            same_len = info["greedy_path_lengths"].get(str(n), 0)
            what = (f"{n} steps, exactly this path in {info['modal_path_runs']} of {result['summary']['runs']} runs"
                    + (f", {n} steps in {same_len}" if same_len != info["modal_path_runs"] else ""))
        else:
            what = "no run's greedy policy reaches the goal"
        ax.set_title(f"{LABELS[algo]}: most common greedy path ({what})", fontsize=10)
        ax.set_xlim(0, cols)
        ax.set_ylim(0, rows)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle("Cliff walking: greedy paths after 500 episodes (ε = 0.1, α = 0.5)", fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=50, help="independent runs (seeds) per algorithm (default 50)")
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--smoothing", type=int, default=10, help="moving-average window in episodes for the plot")
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results"))
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    result = run_experiment(args.runs, args.episodes, args.seed)
    args.out.mkdir(parents=True, exist_ok=True)
    plot_returns(result, args.out / "cliff_walking.png", args.smoothing)
    plot_paths(result, args.out / "cliff_paths.png")
    summary = result["summary"]
    summary["total_seconds"] = time.perf_counter() - t0
    summary["platform"] = {"cpus": os.cpu_count(), "python": sys.version.split()[0]}
    (args.out / "cliff_walking.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(f"cliff walking, {args.runs} runs x {args.episodes} episodes (eps {HYPER['epsilon']}, "
          f"alpha {HYPER['alpha']}, gamma 1); mean online return, episodes 101-500:")
    for algo, info in summary["algorithms"].items():
        print(f"  {LABELS[algo]:15s} {info['mean_online_return']:7.2f} ± {info['standard_error']:.2f} (SE; run sd "
              f"{info['run_sd']:.2f})   book ≈ {info['book']:.0f}   greedy path lengths {info['greedy_path_lengths']}"
              f"   [{info['train_seconds']:.1f} s]")
    print(f"wrote {args.out}/cliff_walking.png, cliff_paths.png, cliff_walking.json "
          f"({summary['total_seconds']:.1f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
