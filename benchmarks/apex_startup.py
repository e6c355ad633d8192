"""Ape-X start-up: the first chunk's seconds (Ray's processes start, every program compiles) with
JAX's persistent compilation cache off, cold, and warm from a run with other values.

    pip install ".[distributed]" && python benchmarks/apex_startup.py    # writes results/apex_startup.json

Each row is a fresh Python process that trains ``--steps`` env steps of Ape-X DQN on CartPole-v1
(``--actors`` actors, one chunk) in a fresh local Ray and reports the chunk's seconds:

- ``no cache``: every process compiles its programs (the driver's learner step, each actor's
  rollout and priorities, the replay actor's programs);
- ``cache, cold``: the same with an empty cache directory (``qlearn.backend.enable_compile_cache``);
- ``cache, warm, other values``: the next run in that directory, with another learning rate,
  γ and actor ε (the run-time values): it compiles nothing that the first run compiled.

The three kinds run in turn, ``--repeats`` times (medians reported). The machine is shared and
noisy: compare the rows of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _report import versions  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results" / "apex_startup.json"

CHILD = r"""
import json, sys, time
import qlearn as ql
from qlearn.distributed.trainer import ApexTrainer
cache, steps, actors, lr, gamma, eps = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]), float(sys.argv[5]), float(sys.argv[6])
if cache:
    from qlearn.backend import enable_compile_cache
    enable_compile_cache(cache)
t = time.perf_counter()
trainer = ApexTrainer("CartPole-v1", steps=steps, chunk_steps=steps, actors=actors, learning_rate=lr, gamma=gamma,
                      actor_epsilon=eps, learning_starts=500)
built = time.perf_counter() - t
metrics = trainer.run_chunk()
first = time.perf_counter() - t - built
trainer.close()
print(json.dumps({"construct_s": built, "first_chunk_s": first, "total_s": time.perf_counter() - t,
                  "env_steps": metrics["step"]}))
"""


def child(cache: str, steps: int, actors: int, lr: float, gamma: float, eps: float) -> dict:
    out = subprocess.run([sys.executable, "-c", CHILD, cache, str(steps), str(actors), str(lr), str(gamma), str(eps)],
                         capture_output=True, text=True, env={**os.environ, "QLEARN_CACHE_DIR": ""})
    if out.returncode != 0:
        raise SystemExit(f"the child run failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=2000, help="env steps of all actors (one chunk)")
    p.add_argument("--actors", type=int, default=2)
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out", default=str(RESULTS))
    args = p.parse_args(argv)

    rows: dict[str, list[dict]] = {"no cache": [], "cache, cold": [], "cache, warm, other values": []}
    for r in range(args.repeats):
        with tempfile.TemporaryDirectory(prefix="qlearn-apex-cache-") as cache:
            rows["no cache"].append(child("", args.steps, args.actors, 1e-3, 0.99, 0.4))
            rows["cache, cold"].append(child(cache, args.steps, args.actors, 1e-3, 0.99, 0.4))
            rows["cache, warm, other values"].append(child(cache, args.steps, args.actors, 5e-4, 0.98, 0.3))
        print(f"repeat {r + 1}: " + ", ".join(f"{k} {v[-1]['total_s']:.1f} s" for k, v in rows.items()), flush=True)
    table = {k: {m: statistics.median(x[m] for x in v) for m in ("construct_s", "first_chunk_s", "total_s")} for k, v in rows.items()}
    for k, v in table.items():
        print(f"{k:28s} first chunk {v['first_chunk_s']:6.1f} s, process {v['total_s']:6.1f} s")
    record = {"benchmark": "apex_startup",
              "command": "python benchmarks/apex_startup.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "medians": table, "runs": rows, "machine": {"cpus": os.cpu_count(), "platform": platform.platform(),
                                                          "load_average": os.getloadavg()},
              "versions": versions("qlearn", "jax", "jaxlib", "ray"), "date": time.strftime("%Y-%m-%d %H:%M:%S")}
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(record, indent=1))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
