"""Where a cold start of the default DQN on CartPole-v1 goes: tracing, lowering and XLA compiling
each program, the first chunk, and the time to the first greedy evaluation ≥ 475.

    python benchmarks/dqn_cold_start.py [--repeats 5] [--baseline 8ef1af6] [--steps 50000]

Every run is a fresh Python process with JAX's persistent compilation cache off (no
``QLEARN_CACHE_DIR``/``JAX_COMPILATION_CACHE_DIR``; the script checks), qlearn's default DQN,
``chunk_steps=5000`` and an evaluation (20 greedy episodes) after each chunk, with the clock
paused during evaluation — as the "qlearn default" row of ``dqn_vs_sb3.py``; it stops at two
evaluations in a row ≥ 475 or at ``--steps``. Library imports are outside the clock.

Variants, interleaved run by run so that the machine's load hits them alike:

- ``baseline``: the library as of ``--baseline`` (``git archive`` of its ``src/`` into a
  temporary directory);
- ``current``: this working tree's ``src/``;
- ``current, ahead off``: the same with ``qlearn.train.deep.trainer.COMPILE_AHEAD = False`` (the init
  program compiles in the constructor, as before), to isolate that change.

Per program (``derive_keys``, ``init``, ``run``: the chunk program) the child records JAX's own
tracing, MLIR lowering and XLA compile spans (``jax.monitoring`` time spans, as
``jax_log_compiles`` prints them); also the wall time from the start to the end of the first
chunk, the process CPU time up to then, the steady chunks' env steps per second and the time to
the first evaluation ≥ 475. Medians over ``--repeats``. Writes
``benchmarks/results/dqn_cold_start.json`` and a section of ``benchmarks/RESULTS_dqn.md``.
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

from _report import fmt, median, replace_section, versions

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
SOLVED = 475.0
EVENTS = {
    "/jax/core/compile/jaxpr_trace_duration": "trace",
    "/jax/core/compile/jaxpr_to_mlir_module_duration": "lower",
    "/jax/core/compile/backend_compile_duration": "compile",
}
PROGRAMS = {"_derive_keys_impl": "derive_keys", "init": "init", "run": "run"}


def child(steps: int, eval_every: int, ahead: bool, first_only: bool = False) -> dict:
    from qlearn.backend import prepare_for_deep

    prepare_for_deep()
    import gymnax  # noqa: F401  (imports before the clock)
    import jax
    import jax.monitoring

    assert not jax.config.jax_compilation_cache_dir, "the persistent compilation cache must be off"
    from qlearn.train.deep import trainer as deep
    from qlearn.train.deep.trainer import DeepTrainer, evaluate_deep

    if not ahead:
        deep.COMPILE_AHEAD = False
    spans: list = []

    def on_span(event, start, end, **kw):
        if event in EVENTS:
            spans.append((EVENTS[event], kw.get("fun_name", "?"), start, end))

    jax.monitoring.register_event_time_span_listener(on_span)
    wall0, cpu0 = time.time(), time.process_time()
    t0 = time.perf_counter()
    paused = 0.0
    trainer = DeepTrainer("CartPole-v1", "dqn", steps=steps, seed=0, chunk_steps=eval_every)
    construct = time.perf_counter() - t0
    evals, clock, chunk_seconds = [], [], []
    first_chunk = cpu_first = None
    solved = stable = None
    while not trainer.done:
        c0 = time.perf_counter()
        trainer.run_chunk()
        chunk_seconds.append(time.perf_counter() - c0)
        if first_chunk is None:
            first_chunk, cpu_first = time.perf_counter() - t0, time.process_time() - cpu0
            if first_only:
                break
        now = time.perf_counter() - t0 - paused
        e0 = time.perf_counter()
        mean = float(evaluate_deep(trainer.result(), 20).mean())
        paused += time.perf_counter() - e0
        evals.append((trainer.step, mean))
        clock.append(now)
        if mean >= SOLVED and solved is None:
            solved = (now, trainer.step)
        if len(evals) > 1 and mean >= SOLVED and evals[-2][1] >= SOLVED:
            stable = (now, trainer.step)
            break
    programs: dict = {}
    for kind, name, start, end in spans:
        prog = PROGRAMS.get(name[4:-1] if name.startswith("jit(") else name)  # lowering and compile: "jit(<name>)"
        if prog is not None and (start - wall0) < first_chunk:  # the start, not the evaluator's
            programs.setdefault(prog, {}).setdefault(kind, 0.0)
            programs[prog][kind] += end - start
    steady = chunk_seconds[1:]
    if first_only:
        evals = []
    return {
        "construct_seconds": construct, "first_chunk_end_seconds": first_chunk, "cpu_to_first_chunk_end": cpu_first,
        "programs": programs,
        "steady_steps_per_second": (eval_every * len(steady) / sum(steady)) if steady else None,
        "solved_seconds": solved[0] if solved else None, "solved_step": solved[1] if solved else None,
        "stable_seconds": stable[0] if stable else None, "evals": evals,
        "cache_sizes": [trainer._init._cache_size(), trainer._run._cache_size()],
    }


def _run_child(src: Path, args, ahead: bool) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("QLEARN_CACHE_DIR", "JAX_COMPILATION_CACHE_DIR")}
    env["PYTHONPATH"] = str(src)
    cmd = [sys.executable, __file__, "--child", "--steps", str(args.steps), "--eval-every", str(args.eval_every)]
    if args.first_chunk_only:
        cmd.append("--first-chunk-only")
    if not ahead:
        cmd.append("--no-ahead")
    out = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=str(HERE))
    if out.returncode != 0:
        raise SystemExit(f"child failed ({src}):\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def _medians(runs: list[dict]) -> dict:
    m = {k: median([r[k] for r in runs]) for k in
         ("construct_seconds", "first_chunk_end_seconds", "cpu_to_first_chunk_end", "steady_steps_per_second",
          "solved_seconds", "stable_seconds")}
    m["solved_runs"] = sum(r["solved_seconds"] is not None for r in runs)
    for k in ("first_chunk_end_seconds", "cpu_to_first_chunk_end", "solved_seconds"):  # the least disturbed run
        vals = [r[k] for r in runs if r[k] is not None]
        m[f"min_{k}"] = min(vals) if vals else None
    progs = {}
    for prog in PROGRAMS.values():
        for kind in EVENTS.values():
            vals = [r["programs"].get(prog, {}).get(kind) for r in runs]
            if any(v is not None for v in vals):
                progs[f"{prog} {kind}"] = median(vals)
    m["programs"] = progs
    return m


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--baseline", default=None, help="a git revision whose src/ is the 'baseline' variant")
    ap.add_argument("--steps", type=int, default=50_000)
    ap.add_argument("--eval-every", type=int, default=5000)
    ap.add_argument("--no-ahead-variant", action="store_true", help="skip the 'current, ahead off' variant")
    ap.add_argument("--first-chunk-only", action="store_true",
                    help="stop every run after its first chunk (no evaluations, no time to solve): a quicker A/B")
    ap.add_argument("--json", default="dqn_cold_start.json", help="file name under benchmarks/results/")
    ap.add_argument("--no-markdown", action="store_true", help="do not rewrite the RESULTS_dqn.md section")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--no-ahead", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        print(json.dumps(child(args.steps, args.eval_every, not args.no_ahead, args.first_chunk_only)))
        return
    with tempfile.TemporaryDirectory(prefix="qlearn-cold-") as tmp:
        variants = {}
        if args.baseline:
            archive = subprocess.run(["git", "archive", args.baseline, "src"], cwd=ROOT, capture_output=True, check=True)
            subprocess.run(["tar", "-x", "-C", tmp], input=archive.stdout, check=True)
            variants["baseline"] = (Path(tmp) / "src", True)
        variants["current"] = (ROOT / "src", True)
        if not args.no_ahead_variant:
            variants["current, ahead off"] = (ROOT / "src", False)
        load_before = os.getloadavg()
        runs: dict = {name: [] for name in variants}
        for r in range(args.repeats):
            for name, (src, ahead) in variants.items():
                res = _run_child(src, args, ahead)
                runs[name].append(res)
                print(name, r, {k: (round(v, 2) if isinstance(v, float) else v) for k, v in res.items() if k != "evals"},
                      flush=True)
    out = {
        "command": "python benchmarks/dqn_cold_start.py " + " ".join(sys.argv[1:]),
        "machine": {"platform": platform.platform(), "cpus": os.cpu_count(), "load_average_before": load_before,
                    "load_average_after": os.getloadavg()},
        "versions": versions("jax", "jaxlib", "gymnax", "flax", "optax"),
        "git_commit": subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=ROOT).stdout.strip(),
        "baseline": args.baseline,
        "median": {name: _medians(r) for name, r in runs.items()},
        "runs": runs,
    }
    (HERE / "results").mkdir(exist_ok=True)
    (HERE / "results" / args.json).write_text(json.dumps(out, indent=1))
    if not args.no_markdown:
        write_markdown(out)
    print(json.dumps(out["median"], indent=1))


def write_markdown(out: dict) -> None:
    med = out["median"]
    names = list(med)
    rows = ["construct_seconds", "first_chunk_end_seconds", "cpu_to_first_chunk_end"]
    labels = {"construct_seconds": "`DeepTrainer(...)` returns (s)",
              "first_chunk_end_seconds": "start → end of the first chunk (s)",
              "cpu_to_first_chunk_end": "process CPU time to then (s)",
              "steady_steps_per_second": "steady env steps/s (chunks 2…)",
              "solved_seconds": "time to first greedy ≥ 475 (s)",
              "stable_seconds": "time to two in a row ≥ 475 (s)"}
    m = out["machine"]
    lines = [
        "<!-- dqn_cold_start:start -->",
        "## Cold start of the default DQN on CartPole-v1, broken down",
        "",
        f"Command: `{out['command']}` (commit {out['git_commit'][:10]}). Machine: {m['cpus']} CPUs, {m['platform']}; "
        f"load average before/after {m['load_average_before'][0]:.1f} / {m['load_average_after'][0]:.1f} (shared). "
        "Fresh processes, persistent compilation cache off, imports outside the clock; medians over "
        f"{len(out['runs'][names[0]])} interleaved runs per variant (and the fastest run). Per program: JAX's tracing, MLIR lowering and XLA "
        "compile spans (`jax.monitoring`); with the init compile on a worker thread the spans overlap, so they do not "
        "add up to the wall time.",
        "",
        "| | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    progs = sorted({k for n in names for k in med[n]["programs"]},
                   key=lambda k: (list(PROGRAMS.values()).index(k.split()[0]), list(EVENTS.values()).index(k.split()[1])))
    for k in progs:
        lines.append(f"| {k} (s) | " + " | ".join(fmt(med[n]["programs"].get(k), 2) for n in names) + " |")
    for k in rows + ["steady_steps_per_second", "solved_seconds", "stable_seconds"]:
        d = 0 if k == "steady_steps_per_second" else 2
        lines.append(f"| {labels[k]} | " + " | ".join(fmt(med[n][k], d) for n in names) + " |")
    for k in ("first_chunk_end_seconds", "cpu_to_first_chunk_end", "solved_seconds"):
        lines.append(f"| fastest run: {labels[k]} | " + " | ".join(fmt(med[n].get(f'min_{k}'), 2) for n in names) + " |")
    lines.append("| runs with a greedy ≥ 475 | " + " | ".join(
        f"{med[n]['solved_runs']}/{len(out['runs'][n])}" for n in names) + " |")
    lines += ["<!-- dqn_cold_start:end -->", ""]
    replace_section(HERE / "RESULTS_dqn.md", "dqn_cold_start", "\n".join(lines), "Deep Q-learning benchmark results")


if __name__ == "__main__":
    main()
