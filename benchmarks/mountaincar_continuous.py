"""TD3 on MountainCarContinuous-v0 with the RL Zoo's settings: gymnax (all seeds in one jitted
program) and Gymnasium (the host loop), greedy evaluations along the way.

The zoo (benchmark.md) reports TD3 93.5 (and DDPG 93.5) at 300k env steps. Its
hyperparams/td3.yml entry for MountainCarContinuous-v0 lists only what differs from SB3's
defaults: ``noise_type: ornstein-uhlenbeck``, ``noise_std: 0.5``, ``gradient_steps: 1``,
``train_freq: 1``, ``learning_rate: 1e-3``, ``batch_size: 256``, ``net_arch: [400, 300]``;
``preset="sb3"`` gives qlearn SB3's defaults for the rest (γ 0.99, buffer 1M, learning_starts
100, tau 0.005, policy_delay 2, target smoothing 0.2 / 0.5). So the run below is the zoo's
entry as written, on a shorter budget (``--steps``) that fits this project's shared 2-core
machine; the result says at which step each seed's greedy policy first reached 90.

    python benchmarks/mountaincar_continuous.py [--steps 30000] [--seeds 3] [--host-steps 30000]
        [--eval-every 5000] [--episodes 10] [--out benchmarks/results/mountaincar_td3.json]

Greedy evaluation: the mean return over ``--episodes`` episodes per seed after every
``--eval-every`` env steps (the training clock is paused while evaluating); the last one uses 20.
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

ZOO = dict(preset="sb3", noise_type="ornstein-uhlenbeck", noise_std=0.5, gradient_steps=1, train_freq=1,
           learning_rate=1e-3, batch_size=256, net_arch=(400, 300))
ZOO_SCORE, SOLVED = 93.5, 90.0


def train_with_evals(env: str, seeds: int, steps: int, every: int, episodes: int, seed: int, algo: str,
                     on_eval=None) -> dict:
    from qlearn.train.deep.trainer import DeepTrainer

    trainer = DeepTrainer(env, algo, steps=steps, seeds=seeds, seed=seed, chunk_steps=every, **ZOO)
    evals, clock, first_chunk = [], 0.0, None
    while not trainer.done:
        t0 = time.perf_counter()
        trainer.run_chunk()
        dt = time.perf_counter() - t0
        first_chunk = dt if first_chunk is None else first_chunk
        clock += dt
        run = trainer.result()
        n = 20 if trainer.done else episodes
        greedy = run.evaluate(episodes=n, seed=10_000 + trainer.step)
        evals.append({"step": trainer.step, "train_seconds": round(clock, 1), "episodes": n,
                      "greedy_per_seed": [round(float(x), 2) for x in greedy]})
        print(env, json.dumps(evals[-1]), flush=True)
        if on_eval is not None:  # keep what a long run measured if it is cut short
            on_eval(evals)
    final = np.array(evals[-1]["greedy_per_seed"])
    first = []
    for s in range(seeds):
        hits = [e["step"] for e in evals if e["greedy_per_seed"][s] >= SOLVED]
        first.append(hits[0] if hits else None)
    returns = run.episode_returns
    return {
        "env": env, "seeds": seeds, "steps": steps, "config": run.config, "evaluations": evals,
        "final_greedy_per_seed": final.tolist(), "final_greedy_mean": float(final.mean()),
        "seeds_final_at_least_90": int(np.sum(final >= SOLVED)), "first_step_at_least_90": first,
        "train_seconds": round(clock, 1), "first_chunk_seconds_incl_compile": round(first_chunk, 1),
        "training_episodes_reaching_goal_per_seed": [int(np.sum(r[np.isfinite(r)] > 0)) for r in returns],
    }


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", default="td3")
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--seeds", type=int, default=3, help="0: no gymnax run")
    p.add_argument("--host-steps", type=int, default=30_000, help="0: no Gymnasium run")
    p.add_argument("--eval-every", type=int, default=5_000)
    p.add_argument("--episodes", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="benchmarks/results/mountaincar_td3.json")
    args = p.parse_args(argv)
    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    start = time.perf_counter()
    result = {"command": "python benchmarks/mountaincar_continuous.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "zoo_settings": {k: list(v) if isinstance(v, tuple) else v for k, v in ZOO.items()},
              "zoo_score": ZOO_SCORE, "zoo_budget": 300_000, "solved_level": SOLVED,
              "machine": f"{os.cpu_count()} CPUs, {platform.platform()}", "uptime_before": uptime}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)

    def write():  # after each part, so a run cut short keeps what it measured
        result["wall_seconds"] = round(time.perf_counter() - start, 1)
        result["uptime_after"] = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
        Path(args.out).write_text(json.dumps(result, indent=1))

    if args.seeds:
        result["gymnax"] = train_with_evals("MountainCarContinuous-v0", args.seeds, args.steps, args.eval_every,
                                            args.episodes, args.seed, args.algo,
                                            on_eval=lambda ev: (result.update(gymnax_partial=ev), write()))
        result.pop("gymnax_partial", None)
        write()
    if args.host_steps:
        result["gymnasium"] = train_with_evals("gymnasium:MountainCarContinuous-v0", 1, args.host_steps,
                                               args.eval_every, args.episodes, args.seed, args.algo,
                                               on_eval=lambda ev: (result.update(gymnasium_partial=ev), write()))
        result.pop("gymnasium_partial", None)
        write()
    print(json.dumps({k: result[k] for k in ("wall_seconds",)}), flush=True)
    return result


if __name__ == "__main__":
    main()
