"""VDN with recurrent (GRU) against feed-forward agents on JaxMARL's MPE simple spread.

    python benchmarks/jaxmarl_spread_rnn.py [--steps 300000] [--seeds 2] [--variants vdn_rnn,vdn]

The same env, budget and evaluation as benchmarks/jaxmarl_spread.py (all seeds in one jitted
program; each seed's greedy policy over ``--episodes`` episodes with evaluation seed 1234), for
VDN variants: ``vdn`` (the defaults: the (64,) MLP, one gradient step on 32 transitions per
env step) and ``vdn_rnn`` (``agent="rnn"``: PyMARL's GRU of 64 over the action-observation
history, trained as PyMARL does — one gradient step on 32 whole 26-step episodes per episode,
``train_freq=26``, and the targets copied every 200 episodes, ``target_update_interval=5200``),
and ``vdn_rnn_lambda``, the same with TD(λ) targets, ``td_lambda=0.6`` (pymarl2's λ).
MPE's observations hold the landmarks' and the other agents' positions and the agent's
velocity, so the task is nearly fully observed: this measures what the recurrent agent costs
and whether it learns as well, not a memory benefit (cue-memory shows that:
benchmarks/marl_memory.py). Writes ``benchmarks/results/jaxmarl_spread_rnn.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import time
from pathlib import Path

import numpy as np

ENV = "jaxmarl:MPE_simple_spread_v3"
VARIANTS = {
    "vdn": {},
    "vdn_rnn": {"agent": "rnn", "train_freq": 26, "target_update_interval": 5200},
    # pymarl2's TD(λ) targets over the replayed episode (its QMIX configs use λ = 0.6)
    "vdn_rnn_lambda": {"agent": "rnn", "train_freq": 26, "target_update_interval": 5200, "td_lambda": 0.6},
}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300_000)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--variants", default="vdn_rnn,vdn")
    p.add_argument("--episodes", type=int, default=100)
    p.add_argument("--out", default="benchmarks/results/jaxmarl_spread_rnn.json")
    args = p.parse_args(argv)

    import qlearn as ql

    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    command = "python benchmarks/jaxmarl_spread_rnn.py " + " ".join(
        [f"--steps {args.steps}", f"--seeds {args.seeds}", f"--variants {args.variants}",
         f"--episodes {args.episodes}"])
    result = {"command": command, "env": ENV, "steps": args.steps, "seeds": args.seeds, "episodes": args.episodes,
              "machine": f"{os.cpu_count()} CPUs, {platform.platform()}", "uptime_before": uptime, "learners": {}}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    for name in args.variants.split(","):
        t = time.perf_counter()
        run = ql.train(ENV, algo="vdn", steps=args.steps, seeds=args.seeds, seed=0, **VARIANTS[name])
        seconds = time.perf_counter() - t
        greedy = run.evaluate_episodes(args.episodes, seed=1234)  # (seeds, episodes)
        returns = run.episode_returns
        last = [float(np.nanmean(r[np.isfinite(r)][-1000:])) for r in returns]
        result["learners"][name] = {
            "hyperparameters": VARIANTS[name] or "defaults", "train_seconds": round(seconds, 1),
            "q_tot_mean_last_chunk": run.metrics[-1]["q_tot_mean"],
            "greedy_mean_per_seed": [round(float(x), 3) for x in greedy.mean(axis=1)],
            "greedy_std_per_seed": [round(float(x), 3) for x in greedy.std(axis=1)],
            "last_1000_training_episodes_mean": [round(x, 3) for x in last]}
        print(name, json.dumps(result["learners"][name]), flush=True)
        result["uptime_after"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        out.write_text(json.dumps(result, indent=1))
    return result


if __name__ == "__main__":
    main()
