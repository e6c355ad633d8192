"""Deep runs that differ only in run-time hyperparameters: compiled once, side by side in one process.

    python benchmarks/deep_compile_once.py [--steps 5000] [--repeats 3]

DQN on gymnax CartPole-v1 (qlearn's defaults but ``net_arch=(64, 64)``, ``learning_starts=500``,
``train_freq=4``, ``gradient_steps=1``: short runs whose cost is dominated by compilation, as in
a notebook or a sweep), XLA's default options, what users get. Two measurements:

1. **A second ``qlearn.train`` with another learning rate and ε** — end to end, compile included:
   with the program cache kept (the run-time values are inputs of the cached program) against
   the cache emptied before the call (what every such call cost before #8's change: the config
   was part of the program). Medians of ``--repeats`` interleaved pairs.
2. **A new process** (``qlearn train`` in a subprocess, which turns on JAX's persistent
   compilation cache) with a fresh cache directory: a first run, then one with another learning
   rate and ε (its programs now come from the cache: the values are not in the compiled code),
   then — the control — one with another ``batch_size`` (a shape: compiled again).
3. **A sweep of 4 learning rates × 2 final ε (8 configs) × 2 seeds**: ``qlearn.sweep`` (one
   program) against 8 ``qlearn.train`` calls in turn, both from an empty cache (cold: compile
   included) — once each, the sweep first.

Writes ``benchmarks/results/deep_compile_once.json`` and its section of ``benchmarks/RESULTS_dqn.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import qlearn as ql
from qlearn.train.deep import driver as deep_driver
from qlearn.train.deep import evaluation as deep_eval

HERE = Path(__file__).resolve().parent
ENV = "CartPole-v1"
BASE = dict(net_arch=(64, 64), learning_starts=500, train_freq=4, gradient_steps=1)
GRID = {"learning_rate": [3e-4, 1e-3, 2.3e-3, 5e-3], "exploration_final_eps": [0.02, 0.1]}


def clear():
    deep_driver._PROGRAMS.clear()
    deep_eval._EVALUATORS.clear()


def timed(fn):
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def cross_process(steps: int) -> dict:
    """Wall seconds of three ``qlearn train`` subprocesses sharing one fresh compilation cache."""
    import subprocess
    import sys
    import tempfile

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "QLEARN_CACHE_DIR": os.path.join(tmp, "cache")}
        runs = {
            "first": ["--learning-rate", "0.001", "--exploration-final-eps", "0.05"],
            "other_values": ["--learning-rate", "0.003", "--exploration-final-eps", "0.1"],
            "other_shape": ["--learning-rate", "0.001", "--exploration-final-eps", "0.05", "--batch-size", "32"],
        }
        for name, extra in runs.items():
            cmd = [sys.executable, "-m", "qlearn", "train", ENV, "--algo", "dqn", "--steps", str(steps), "--quiet",
                   "--no-plots", "--out", os.path.join(tmp, name), "--net-arch", "64,64", "--learning-starts", "500",
                   "--train-freq", "4", "--gradient-steps", "1", *extra]
            t = time.perf_counter()
            subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL)
            out[name] = time.perf_counter() - t
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--steps", type=int, default=5000)
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    steps = args.steps

    def train(lr, eps, seeds=1):
        return ql.train(ENV, "dqn", steps=steps, seeds=seeds, learning_rate=lr, exploration_final_eps=eps, **BASE)

    clear()
    first = timed(lambda: train(1e-3, 0.05))  # compiles
    kept, emptied = [], []
    for r in range(args.repeats):
        lr, eps = 2e-3 + 1e-4 * r, 0.1 + 0.01 * r  # a value no earlier call used
        kept.append(timed(lambda: train(lr, eps)))
        clear()
        emptied.append(timed(lambda: train(lr * 1.5, eps / 2)))
        clear()
        train(1e-3, 0.05)  # back to one cached program
    processes = cross_process(steps)
    from qlearn.sweeps.space import grid_configs

    configs = grid_configs(GRID)
    clear()
    t_sweep = timed(lambda: ql.sweep(ENV, "dqn", steps=steps, seeds=2, grid=GRID, **BASE))
    clear()
    deep_driver._PROGRAMS.clear()

    def one_by_one():
        for c in configs:
            ql.train(ENV, "dqn", steps=steps, seeds=2, **BASE, **c)

    t_one = timed(one_by_one)
    res = {
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count()},
        "versions": {"jax": __import__("jax").__version__, "qlearn": ql.__version__},
        "steps": steps, "repeats": args.repeats, "env": ENV, "config": {**BASE, "net_arch": list(BASE["net_arch"])},
        "first_call_s": first,
        "second_call_cache_kept_s": kept, "second_call_cache_emptied_s": emptied,
        "median_kept_s": statistics.median(kept), "median_emptied_s": statistics.median(emptied),
        "new_process_s": processes,
        "sweep_configs": len(configs), "sweep_seeds": 2, "sweep_one_program_s": t_sweep, "sweep_one_by_one_s": t_one,
    }
    out = HERE / "results" / "deep_compile_once.json"
    out.parent.mkdir(exist_ok=True)
    out.write_text(json.dumps(res, indent=2))
    ratio = res["median_emptied_s"] / res["median_kept_s"]
    section = "\n".join([
        "<!-- deep-compile-once:start -->",
        "## Deep runs that change only run-time hyperparameters compile nothing (#8)",
        "",
        f"`python benchmarks/deep_compile_once.py --steps {steps} --repeats {args.repeats}` — DQN on gymnax "
        f"{ENV}, {steps} env steps per run, {os.cpu_count()} CPUs, XLA defaults; {platform.platform()}.",
        "",
        "| what | seconds |",
        "|---|---|",
        f"| first `ql.train` (compiles) | {first:.2f} |",
        f"| a second `ql.train`, another learning rate and ε, program cache kept (median) | {res['median_kept_s']:.2f} |",
        f"| the same with the cache emptied first (as every such call cost before) | {res['median_emptied_s']:.2f} |",
        f"| → ratio | {ratio:.1f}× |",
        f"| a new process (`qlearn train`, persistent cache), first run | {processes['first']:.2f} |",
        f"| a new process, another learning rate and ε (programs from the cache) | {processes['other_values']:.2f} |",
        f"| a new process, another `batch_size` (a shape: compiles) | {processes['other_shape']:.2f} |",
        f"| `ql.sweep`, {len(configs)} configs × 2 seeds, one program, cold | {t_sweep:.2f} |",
        f"| the same {len(configs)} configs as `ql.train` calls in turn, cold (share the cached program) | {t_one:.2f} |",
        "",
        "<!-- deep-compile-once:end -->",
        "",
    ])
    from _report import replace_section

    replace_section(HERE / "RESULTS_dqn.md", "deep-compile-once", section, "DQN benchmarks")
    print(section)


if __name__ == "__main__":
    main()
