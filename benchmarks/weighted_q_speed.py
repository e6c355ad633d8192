"""Weighted Q-learning's Gaussian-max weights: the prefix-scan products against the cumprod they
replaced, side by side in one process.

    python benchmarks/weighted_q_speed.py [--repeats 5] [--trials 200]

1. The weights alone (``core.td.gaussian_max_weights``, 64 cells) on random values at A = 4
   (van Hasselt's grid) and A = 162 (roulette), and on Weighted Q's learned roulette values after
   100 trials, 2,000 calls in one jitted loop: µs per call, median of ``--repeats``, the variants
   interleaved. ``cumprod`` is the earlier implementation (jnp.cumprod, which XLA lowers on the CPU
   to an O(A²) reduce-window per cell), kept here as the reference.
2. End to end: Weighted Q on roulette (one run, ``--trials`` trials of 162 steps, ε 1, α 1/n,
   γ 0.95), env steps/s of a second chunk (compiled), each variant in its own subprocess so
   that neither reuses the other's compiled program; Q-learning's rate beside them.

Writes ``benchmarks/results/weighted_q_speed.json`` and the section ``weighted-q-speed`` of
``benchmarks/RESULTS.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))


def cumprod_weights(mu_t, sigma_t, mask_t, cells: int = 64):
    """The earlier implementation: the same rule with jnp.cumprod for the prefix and suffix products."""
    import jax
    import jax.numpy as jnp

    def ndtr(z):
        return 0.5 + 0.5 * jax.lax.erf(z * jnp.float32(0.7071067811865476))

    sigma = jnp.maximum(sigma_t, 1e-6)
    lo = jnp.min(jnp.where(mask_t, mu_t - 8.0 * sigma, jnp.inf))
    hi = jnp.max(jnp.where(mask_t, mu_t + 8.0 * sigma, -jnp.inf))
    edges = lo + (hi - lo) * jnp.linspace(0.0, 1.0, cells + 1, dtype=jnp.float32)
    mid = 0.5 * (edges[1:] + edges[:-1])
    mass = jnp.diff(ndtr((edges[None, :] - mu_t[:, None]) / sigma[:, None]), axis=1)
    cdf = jnp.where(mask_t[:, None], ndtr((mid[None, :] - mu_t[:, None]) / sigma[:, None]), 1.0)
    ones = jnp.ones_like(cdf[:1])
    before = jnp.cumprod(jnp.concatenate([ones, cdf[:-1]]), axis=0)
    after = jnp.cumprod(jnp.concatenate([ones, cdf[:0:-1]]), axis=0)[::-1]
    w = jnp.where(mask_t, jnp.sum(mass * before * after, axis=1), 0.0)
    return w / jnp.maximum(jnp.sum(w), 1e-30)


def learned_roulette_values(trials: int = 100):
    """Q(s, ·) and σ(s, ·) of Weighted Q after ``trials`` roulette trials (seed 0): the values the
    engine meets (a few σ are 0, many CDFs are 0 or 1), not random ones."""
    import jax.numpy as jnp

    from qlearn.train.tabular.trainer import TabularTrainer

    tr = TabularTrainer("roulette", "weighted-q", steps=trials * 162, seeds=1, seed=0, chunk_size=trials * 162,
                        gamma=0.95, epsilon=1.0, alpha="poly:1")
    tr.run_chunk()
    t = tr.state.learner.tables
    q = jnp.asarray(t["q"][0, 0])
    sigma = jnp.sqrt(jnp.maximum(t["q2"][0, 0] - q ** 2, 0.0) * t["omega"][0, 0])
    return q, sigma


def micro(repeats: int) -> dict:
    import jax
    import jax.numpy as jnp
    import numpy as np

    from qlearn.core.td import gaussian_max_weights

    variants = {"cumprod": cumprod_weights, "scan": gaussian_max_weights}
    cases = {}
    for A in (4, 162):
        rng = np.random.default_rng(A)
        cases[f"random, A={A}"] = (jnp.asarray(rng.normal(size=A), jnp.float32),
                                   jnp.asarray(rng.uniform(0.1, 2.0, size=A), jnp.float32))
    cases["roulette's learned values, A=162"] = learned_roulette_values()
    out = {}
    for label, (mu, sig) in cases.items():
        A = mu.shape[0]
        mask = jnp.ones(A, bool)

        def looped(f):
            def body(i, acc):
                return acc + f(mu + acc[0] * 1e-12, sig, mask)
            return jax.jit(lambda: jax.lax.fori_loop(0, 2000, body, jnp.zeros(A)))

        progs = {k: looped(f) for k, f in variants.items()}
        times = {k: [] for k in progs}
        for p in progs.values():
            p().block_until_ready()
        for _ in range(repeats):
            for k, p in progs.items():
                t = time.perf_counter()
                p().block_until_ready()
                times[k].append((time.perf_counter() - t) / 2000 * 1e6)
        diff = float(jnp.max(jnp.abs(cumprod_weights(mu, sig, mask) - gaussian_max_weights(mu, sig, mask))))
        med = {k: statistics.median(v) for k, v in times.items()}
        out[label] = {"us_per_call": med, "runs": times, "speedup": med["cumprod"] / med["scan"],
                      "max_abs_weight_difference": diff}
    return out


def end_to_end_child(variant: str, algo: str, trials: int) -> None:
    """Run in a subprocess: print one JSON line with env steps/s of a compiled chunk."""
    import qlearn.core.td as td
    from qlearn.train.tabular.trainer import TabularTrainer

    if variant == "cumprod":
        td.gaussian_max_weights = cumprod_weights
    A = 162
    trainer = TabularTrainer("roulette", algo, steps=2 * trials * A, seeds=1, seed=0, chunk_size=trials * A,
                             gamma=0.95, epsilon=1.0, alpha="poly:1")
    trainer.run_chunk()  # compiles
    t = time.perf_counter()
    trainer.run_chunk()
    dt = time.perf_counter() - t
    print(json.dumps({"steps_per_s": trials * A / dt, "seconds": dt}))


def end_to_end(trials: int, repeats: int) -> dict:
    cases = [("cumprod", "weighted-q"), ("scan", "weighted-q"), ("scan", "q-learning")]
    rates = {f"{a}/{v}": [] for v, a in cases}
    for _ in range(repeats):
        for v, a in cases:
            line = subprocess.run([sys.executable, __file__, "--child", v, a, str(trials)], check=True,
                                  capture_output=True, text=True).stdout.strip().splitlines()[-1]
            rates[f"{a}/{v}"].append(json.loads(line)["steps_per_s"])
    med = {k: statistics.median(v) for k, v in rates.items()}
    return {"steps_per_s": med, "runs": rates,
            "speedup": med["weighted-q/scan"] / med["weighted-q/cumprod"], "trials_per_chunk": trials}


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        end_to_end_child(sys.argv[2], sys.argv[3], int(sys.argv[4]))
        return
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--trials", type=int, default=200)
    args = ap.parse_args()
    from _report import replace_section, versions

    res = {"command": f"python benchmarks/weighted_q_speed.py --repeats {args.repeats} --trials {args.trials}",
           "machine": f"{platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f} at start",
           "versions": versions("jax", "jaxlib"), "weights": micro(args.repeats),
           "roulette": end_to_end(args.trials, max(1, args.repeats // 2 + 1))}
    (HERE / "results" / "weighted_q_speed.json").write_text(json.dumps(res, indent=1) + "\n")
    w, r = res["weights"], res["roulette"]["steps_per_s"]
    rows = "\n".join(f"| {c} | {w[c]['us_per_call']['cumprod']:.1f} | {w[c]['us_per_call']['scan']:.1f} | "
                     f"{w[c]['speedup']:.2f}× | "
                     f"{w[c]['max_abs_weight_difference']:.1e} |" for c in w)
    section = (
        "<!-- weighted-q-speed:start -->\n## Weighted Q: Gaussian-max weights\n\n"
        f"`{res['command']}` ({res['machine']}; jax {res['versions']['jax']}). "
        "µs per call of the 64-cell weights, median of the runs, the two variants interleaved:\n\n"
        "| inputs | cumprod (before) | prefix scans (now) | speed-up | max weight difference |\n"
        "|---|---|---|---|---|\n"
        f"{rows}\n\n"
        f"Roulette end to end (one run, {res['roulette']['trials_per_chunk']} trials of 162 steps per chunk, "
        "median over subprocesses): Weighted Q "
        f"{r['weighted-q/cumprod']:,.0f} → {r['weighted-q/scan']:,.0f} env steps/s "
        f"({res['roulette']['speedup']:.2f}×); Q-learning {r['q-learning/scan']:,.0f}.\n"
        "<!-- weighted-q-speed:end -->\n")
    replace_section(HERE / "RESULTS.md", "weighted-q-speed", section, "Benchmark results")
    print(section)


if __name__ == "__main__":
    main()
