"""Independent DQN (idqn), VDN and QMIX on JaxMARL's MPE simple spread (3 agents, 3 landmarks), in the jitted driver.

    python benchmarks/jaxmarl_spread.py [--steps 300000] [--seeds 2] [--algos idqn,vdn,qmix,qmix_mpe]
        [--episodes 100] [--out benchmarks/results/jaxmarl_spread.json]

Needs the ``jaxmarl`` extra. ``idqn``, ``vdn`` and ``qmix`` run with the library's defaults
(``MarlConfig``: lr 5e-4, batch 32, a 5,000-transition buffer, target copy every 200 steps, one
hidden layer of 64 shared across agents, ε from 1 to 0.05 over half the run, γ 0.99), all seeds
in one program; ``qmix_mpe`` is QMIX with the settings that make it learn here (``QMIX_MPE``:
softmax-normalised mixing weights, γ 0.9, Double Q, ε decayed over the first 10% of the run;
docs/algorithms/qmix.md says why). The
score is the team return (the mean of the agents' rewards, summed over the 26-step episode) of
each seed's greedy policy over ``--episodes`` episodes, against a uniformly random policy
measured the same way (ε = 1 throughout, the returns of its training episodes). JaxMARL's own
baselines train for millions of steps with many parallel envs; this is the budget a 2-core CPU
affords, so the claim is learning against random, not parity with their curves. Writes the JSON
and ``jaxmarl_spread.png`` (training returns per 1,000 episodes, each seed) beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ENV = "jaxmarl:MPE_simple_spread_v3"
# QMIX's settings for MPE spread (docs/algorithms/qmix.md): the defaults diverge (Q_tot ~ 1e12); of
# these, softmax and gamma 0.9 are the two needed (softmax + gamma 0.9 alone: -18.6, -18.8 at 300k)
QMIX_MPE = dict(mixer_weights="softmax", gamma=0.9, double_q=True, exploration_fraction=0.1)
VARIANTS = {"qmix_mpe": ("qmix", QMIX_MPE)}


def window_means(returns: np.ndarray, width: int) -> np.ndarray:
    """Mean return of each run of ``width`` consecutive finished episodes, per seed."""
    out = []
    for row in returns:
        row = row[np.isfinite(row)]
        k = len(row) // width
        out.append(row[: k * width].reshape(k, width).mean(axis=1))
    n = min(len(r) for r in out)
    return np.stack([r[:n] for r in out])


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--algos", default="idqn,vdn,qmix,qmix_mpe")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default="benchmarks/results/jaxmarl_spread.json")
    args = p.parse_args(argv)

    import qlearn as ql
    from qlearn.train.marl.run import evaluate_jax

    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    random_run = ql.train(ENV, algo="idqn", steps=26 * args.episodes, seeds=1, seed=99,
                          exploration_initial_eps=1.0, exploration_final_eps=1.0, learning_starts=10**9)
    random_returns = random_run.episode_returns[0]
    random_returns = random_returns[np.isfinite(random_returns)]
    result = {"command": "python benchmarks/jaxmarl_spread.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "env": ENV, "steps": args.steps, "seeds": args.seeds, "episodes": args.episodes,
              "random_policy": {"mean": float(random_returns.mean()), "std": float(random_returns.std()),
                                "episodes": int(len(random_returns))},
              "machine": f"{os.cpu_count()} CPUs, {platform.platform()}", "uptime_before": uptime, "learners": {}}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    curves = {}
    for algo in args.algos.split(","):
        t = time.perf_counter()
        base, overrides = VARIANTS.get(algo, (algo, {}))
        run = ql.train(ENV, algo=base, steps=args.steps, seeds=args.seeds, seed=0, **overrides)
        seconds = time.perf_counter() - t
        greedy = run.evaluate_episodes(args.episodes, seed=1234)  # (seeds, episodes)
        # the same episodes cut after 25 steps, as this benchmark scored them before the
        # evaluator played MPE's 26th step (docs/reproductions.md)
        first_25 = np.asarray(evaluate_jax(run, args.episodes, seed=1234, max_steps=25))
        curves[algo] = window_means(np.asarray(run.episode_returns), 1000)
        result["learners"][algo] = {
            "algo": base, "hyperparameters": overrides or "defaults",
            "q_tot_mean_last_chunk": float(run.metrics[-1]["q_tot_mean"]),
            "train_seconds": round(seconds, 1), "env_steps_per_second_per_seed": round(args.steps / seconds, 1),
            "greedy_mean_per_seed": [round(float(x), 3) for x in greedy.mean(axis=1)],
            "greedy_std_per_seed": [round(float(x), 3) for x in greedy.std(axis=1)],
            "greedy_mean_per_seed_first_25_steps": [round(float(x), 3) for x in first_25.mean(axis=1)],
            "first_1000_training_episodes_mean": [round(float(x), 3) for x in curves[algo][:, 0]],
            "last_1000_training_episodes_mean": [round(float(x), 3) for x in curves[algo][:, -1]],
        }
        print(algo, json.dumps(result["learners"][algo]), flush=True)
        result["uptime_after"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        out.write_text(json.dumps(result, indent=1))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4))
    for algo, c in curves.items():
        for k, row in enumerate(c):
            color = {"idqn": "C0", "vdn": "C1", "qmix": "C2", "qmix_mpe": "C3"}.get(algo)
            ax.plot(np.arange(1, len(row) + 1) * 1000, row, color=color,
                    alpha=0.9 if k == 0 else 0.5, label=algo if k == 0 else None)
    ax.axhline(result["random_policy"]["mean"], color="grey", ls="--", label="uniform random")
    ax.set_xlabel("training episodes (26 steps each)")
    ax.set_ylabel("team return, mean per 1,000 episodes")
    ax.set_title(f"MPE simple spread (JaxMARL), {args.steps:,} steps, {args.seeds} seeds each")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=110)
    print(f"wrote {out} and {out.with_suffix('.png')}")
    return result


if __name__ == "__main__":
    main()
