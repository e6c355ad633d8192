"""Recurrent against feed-forward agents on the cue-memory task, IQL, VDN and QMIX, over seeds.

    python benchmarks/marl_memory.py [--seeds 8] [--steps 6000] [--delay 2 4]

``cue-memory`` (qlearn.envs.coop): both agents see a random cue at the first step only and must
both play it ``delay`` steps later (team reward 1, else 0). The optimum is 1; any memoryless
policy gets 0.5 at best (it sees no cue when it acts). Each algorithm and agent kind trains all
seeds in one jitted program with the defaults (PyMARL's GRU of 64 units for ``agent="rnn"``,
the (64,) MLP for ``"mlp"``; ε 1 → 0.05 over half the run). The score is exact: the team return
of each seed's greedy joint policy after every 1,000-step chunk (rnn: the greedy policy played
from both start states, the transitions being deterministic; mlp: policy evaluation). Writes
``benchmarks/results/marl_memory.json``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql

ALGOS = ("idqn", "vdn", "qmix")
AGENTS = ("mlp", "rnn")
OUT = Path(__file__).parent / "results"


def run_one(algo: str, agent: str, delay: int, steps: int, seeds: int) -> dict:
    from qlearn.train.marl.trainer import MarlTrainer

    t0 = time.perf_counter()
    trainer = MarlTrainer(ql.make("cue-memory", delay=delay), algo, steps=steps, seeds=seeds, chunk_steps=1000,
                          agent=agent)
    curve = []
    while not trainer.done:
        curve.append(trainer.run_chunk()["greedy_return_per_seed"])
    final = np.array(curve[-1])
    return {"algo": algo, "agent": agent, "delay": delay, "steps": steps, "seeds": seeds,
            "greedy_return_final": final.tolist(), "seeds_optimal": int(np.sum(final == 1.0)),
            "seeds_at_memoryless_bound": int(np.sum(final == 0.5)), "curve_mean": np.mean(curve, 1).tolist(),
            "wall_seconds": round(time.perf_counter() - t0, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=8)
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--delay", type=int, nargs="+", default=[2, 4])
    args = parser.parse_args()
    rows = []
    for delay in args.delay:
        for algo in ALGOS:
            for agent in AGENTS:
                row = run_one(algo, agent, delay, args.steps, args.seeds)
                rows.append(row)
                print(f"delay {delay} {algo:5s} {agent}: optimal {row['seeds_optimal']}/{args.seeds}, "
                      f"at 0.5 {row['seeds_at_memoryless_bound']}/{args.seeds}, final {row['greedy_return_final']} "
                      f"({row['wall_seconds']} s)", flush=True)
    OUT.mkdir(exist_ok=True)
    command = "python benchmarks/marl_memory.py " + " ".join(
        [f"--seeds {args.seeds}", f"--steps {args.steps}", "--delay " + " ".join(map(str, args.delay))])
    (OUT / "marl_memory.json").write_text(json.dumps({"command": command, "optimum": 1.0, "memoryless_bound": 0.5,
                                                      "runs": rows}, indent=1))


if __name__ == "__main__":
    main()
