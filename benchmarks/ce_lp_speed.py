"""CE-Q's correlated-equilibrium LP: B^-1 updated by eta matrices (refreshed every ``REFRESH``
pivots, what CE-Q runs) against a fresh inverse at every pivot, side by side in one process.

    python benchmarks/ce_lp_speed.py [--games 300] [--size 5] [--repeats 5]
        [--out benchmarks/results/ce_lp_speed.json]

Both contenders run the same simplex (``qlearn.core.zero_sum.simplex_eta_jax``, Dantzig's
entering column, the lexicographic ratio test) on the same random games (half Gaussian payoffs,
half tied integers in -2..2), each objective's solve jitted over the batch under ``lax.map`` as
CE-Q runs it per seed; refresh 1 inverts every basis afresh, the cost of the revised simplex
CE-Q used before. Reported per objective: ms per solve (median of ``--repeats`` interleaved
timings after a warm-up), the ratio, how many first solves failed their check (and so needed
the nudged solve), and the largest difference in welfare from scipy's HiGHS over the games
whose solves passed. Writes the JSON and its section of ``benchmarks/RESULTS.md``.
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

sys.path.insert(0, str(Path(__file__).resolve().parent))


def games(n: int, size: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    half = n // 2
    cont = [rng.normal(size=(2, size, size)) for _ in range(half)]
    ties = [rng.integers(-2, 3, size=(2, size, size)).astype(float) for _ in range(n - half)]
    return np.stack(cont + ties)


def contender(objective: str, refresh: int):
    """The jitted batch solve CE-Q's update makes, and the first attempt alone (no nudged retry)."""
    import jax

    from qlearn.core.correlated import CHECK_TOL, _solve, solve_ce_jax

    weights = {"utilitarian": (0.5, 0.5), "egalitarian": None}[objective]
    solve = jax.jit(lambda U: jax.lax.map(lambda u: solve_ce_jax(u[0], u[1], objective, refresh), U))
    first = jax.jit(lambda U: jax.lax.map(lambda u: _solve(u[0], u[1], CHECK_TOL, weights, refresh), U))
    return solve, first


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--games", type=int, default=300)
    p.add_argument("--size", type=int, default=5)
    p.add_argument("--repeats", type=int, default=5)
    p.add_argument("--out", default="benchmarks/results/ce_lp_speed.json")
    args = p.parse_args(argv)

    import jax
    import jax.numpy as jnp

    from _report import replace_section, versions
    from qlearn.core.correlated import REFRESH
    from qlearn.planning.equilibria import correlated

    uptime = subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip()
    G = games(args.games, args.size)
    U = jnp.asarray(G, jnp.float32)
    pick = {"utilitarian": np.sum, "egalitarian": np.min}
    rows = []
    for objective, f in pick.items():
        ref = np.array([f(correlated(g, objective).values) for g in G])
        span = G.max(axis=(1, 2, 3)) - G.min(axis=(1, 2, 3))
        fns = {r: contender(objective, r) for r in (1, REFRESH)}
        times = {r: [] for r in fns}
        stats = {}
        for r, (solve, first) in fns.items():
            _, values, ok = jax.block_until_ready(solve(U))  # compile and warm up
            _, ok1 = first(U)
            ok, ok1 = np.asarray(ok), np.asarray(ok1)
            err = np.abs(np.array([f(v) for v in np.asarray(values, np.float64)]) - ref) / span
            stats[r] = {"first_solve_failed": int((~ok1).sum()), "failed_after_nudge": int((~ok).sum()),
                        "welfare_error_over_span_max": float(err[ok].max()),
                        "welfare_error_over_span_p99": float(np.quantile(err[ok], 0.99))}
        for _ in range(args.repeats):  # interleaved
            for r, (solve, _) in fns.items():
                t = time.perf_counter()
                jax.block_until_ready(solve(U))
                times[r].append((time.perf_counter() - t) / args.games * 1e3)
        ms = {r: float(np.median(times[r])) for r in fns}
        rows.append({"objective": objective, "ms_per_solve": {str(r): ms[r] for r in fns},
                     "ratio": ms[1] / ms[REFRESH], "stats": {str(r): stats[r] for r in fns},
                     "all_ms": {str(r): times[r] for r in fns}})
        print(json.dumps(rows[-1]), flush=True)
    result = {"command": "python benchmarks/ce_lp_speed.py " + " ".join(sys.argv[1:] if argv is None else argv),
              "games": args.games, "size": args.size, "refresh": REFRESH, "rows": rows,
              "machine": f"{os.cpu_count()} CPUs, {platform.platform()}", "uptime_before": uptime,
              "uptime_after": subprocess.run(["uptime"], capture_output=True, text=True).stdout.strip(),
              "versions": versions("jax", "jaxlib", "scipy"), "date": time.strftime("%Y-%m-%d")}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=1))
    lines = ["<!-- ce-lp-speed:start -->", "## CE-Q's correlated-equilibrium LP: eta updates against fresh inverses",
             "", f"`{result['command'].strip()}` — {args.games} random {args.size} x {args.size} games (half Gaussian, "
             f"half tied integers), one process, medians of {args.repeats} interleaved timings; "
             f"{result['machine']}; `uptime` before: `{uptime}`; jax {result['versions']['jax']}.", "",
             f"| objective | ms per solve, fresh inverse each pivot | ms per solve, eta updates (refresh {REFRESH}) | ratio "
             "| first solves failing their check (fresh / eta) | welfare error / span over passed solves, 99th percentile and max (fresh; eta) |",
             "|---|---:|---:|---:|---:|---:|"]
    for row in rows:
        s1, s2 = row["stats"]["1"], row["stats"][str(REFRESH)]
        lines.append(f"| {row['objective']} | {row['ms_per_solve']['1']:.3f} | {row['ms_per_solve'][str(REFRESH)]:.3f} "
                     f"| {row['ratio']:.2f}× | {s1['first_solve_failed']} / {s2['first_solve_failed']} "
                     f"| {s1['welfare_error_over_span_p99']:.1e}, {s1['welfare_error_over_span_max']:.1e}; "
                     f"{s2['welfare_error_over_span_p99']:.1e}, {s2['welfare_error_over_span_max']:.1e} |")
    lines += ["", "<!-- ce-lp-speed:end -->", ""]
    replace_section(Path(__file__).resolve().parent / "RESULTS.md", "ce-lp-speed", "\n".join(lines), "Benchmark results")
    return result


if __name__ == "__main__":
    main()
