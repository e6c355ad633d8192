"""TD3 / DDPG / NAF on gymnax Pendulum-v1 with the RL Zoo's settings, all seeds in one jitted program.

The RL Zoo (benchmark.md) reports, at 20k env steps, TD3 -151.9 ± 90.2 and DDPG -152.1 ± 94.3
(the zoo's hyperparams/td3.yml and ddpg.yml for Pendulum-v1: γ 0.98, buffer 200k,
learning_starts 10k, normal action noise std 0.1, train_freq 1, gradient_steps 1, lr 1e-3,
net_arch [400, 300]; SB3's batch 256 and tau 0.005) — qlearn's TD3/DDPG defaults are exactly
these. After training, every seed's greedy policy is evaluated on 20 episodes; a seed is "at the
zoo's level" when its mean is ≥ -152 - 90 = -242 (the zoo's mean minus one of its std); the
count of seeds at or above the zoo's mean (-152) is reported too.

    python benchmarks/pendulum_continuous.py --algo td3 --seeds 10 [--steps 20000] [--out benchmarks/results]

writes ``pendulum_<algo>.json`` (per-seed greedy means, per-chunk training returns, wall time).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql

ZOO_MEAN, ZOO_STD = -152.0, 90.0


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algo", default="td3")
    p.add_argument("--seeds", type=int, default=10)
    p.add_argument("--steps", type=int, default=20_000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--episodes", type=int, default=20)
    p.add_argument("--out", default="benchmarks/results")
    p.add_argument("--set", nargs="*", default=[], help="extra hyperparameters as name=value")
    args = p.parse_args(argv)
    hp = {}
    for item in args.set:
        name, value = item.split("=", 1)
        hp[name] = json.loads(value) if value[:1] in "[{0123456789-." else value
    log = []

    def progress(trainer, metrics):
        log.append({k: metrics.get(k) for k in ("step", "return_mean", "return_per_seed", "wall_seconds")})
        print(json.dumps(log[-1]), flush=True)

    start = time.perf_counter()
    run = ql.train("Pendulum-v1", algo=args.algo, steps=args.steps, seeds=args.seeds, seed=args.seed,
                   chunk_steps=2000, callback=progress, **hp)
    train_seconds = time.perf_counter() - start
    greedy = ql.evaluate(run, episodes=args.episodes)
    result = {
        "algo": args.algo, "env": "Pendulum-v1", "steps": args.steps, "seeds": args.seeds, "seed": args.seed,
        "config": run.config, "greedy_mean_per_seed": [float(x) for x in greedy],
        "greedy_mean": float(greedy.mean()), "greedy_std_over_seeds": float(greedy.std()),
        "seeds_at_zoo_level": int(np.sum(greedy >= ZOO_MEAN - ZOO_STD)), "zoo_level": ZOO_MEAN - ZOO_STD,
        "seeds_at_zoo_mean": int(np.sum(greedy >= ZOO_MEAN)),
        "train_seconds_incl_compile": train_seconds, "chunks": log,
        "command": f"python benchmarks/pendulum_continuous.py --algo {args.algo} --seeds {args.seeds} --steps {args.steps}"
                   + (" --set " + " ".join(args.set) if args.set else ""),
    }
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    suffix = "" if args.steps == 20_000 else f"_{args.steps}"
    (out / f"pendulum_{args.algo}{suffix}.json").write_text(json.dumps(result, indent=1))
    print(json.dumps({k: result[k] for k in ("algo", "greedy_mean_per_seed", "greedy_mean", "seeds_at_zoo_level", "seeds_at_zoo_mean",
                                              "train_seconds_incl_compile")}))
    return result


if __name__ == "__main__":
    main()
