"""NAF, DDPG and TD3 on the linear–quadratic regulator (``lqr``) against its exact Riccati solution
(issue 26): how close each learned greedy action is to −Kx over the start region, and each
policy's return against V*.

    python benchmarks/lqr_continuous.py [--algos naf,ddpg,td3] [--steps 30000] [--seeds 2] [--dims 1]

Each algorithm at its defaults on ``lqr`` (and, where that diverges, at a tenth of its learning
rate) (γ 0.99, 200-step episodes from rest at a position in
[−1, 1]^dims), ``--seeds`` seeds. The action error is the RMS over a grid of start-region
states (positions in [−1, 1], velocities in [−1, 1]) of |μ(x) + Kx|, reported beside the RMS of
|Kx| itself (the error of the policy that does nothing). The return is the mean undiscounted
return of 20 greedy episodes (``run.evaluate()``) beside the exact optimal policy's return on the
same 200-step episodes (rolled out here) and the zero policy's.

Writes ``benchmarks/results/lqr_continuous.json`` and ``lqr_continuous.md``.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql

ROOT = Path(__file__).resolve().parents[1]


def grid(dims: int, n: int = 9) -> np.ndarray:
    axis = np.linspace(-1.0, 1.0, n)
    return np.array(list(itertools.product(*([axis] * (2 * dims)))), np.float32)


def rollout_return(env, policy, episodes: int = 200, seed: int = 0) -> float:
    """Mean undiscounted return over 200-step episodes from the start distribution (NumPy)."""
    rng = np.random.default_rng(seed)
    total = 0.0
    for _ in range(episodes):
        x = np.concatenate([rng.uniform(-1, 1, env.dims), np.zeros(env.dims)])
        for _ in range(env.max_steps):
            u = np.clip(policy(x), -env.action_bound, env.action_bound)
            total -= x @ env.Q @ x + u @ env.R @ u
            x = env.A @ x + env.B @ u
    return total / episodes


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--algos", default="naf,ddpg,td3")
    p.add_argument("--steps", type=int, default=30_000)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--dims", type=int, default=1)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = p.parse_args()
    handle = ql.make("lqr", dims=args.dims)
    env = handle.env
    sol = ql.solve(handle)
    xs = grid(args.dims)
    target = sol.action(xs)
    out = {"dims": args.dims, "steps": args.steps, "seeds": args.seeds, "K": sol.K.tolist(), "v_star_mean": sol.value,
           "optimal_return": rollout_return(env, sol.action), "zero_return": rollout_return(env, lambda x: np.zeros(env.dims)),
           "rms_kx": float(np.sqrt(np.mean(np.sum(target ** 2, 1)))), "algos": {}}
    print(f"K = {np.round(sol.K, 4).tolist()}; optimal return {out['optimal_return']:.2f}, "
          f"zero policy {out['zero_return']:.2f}; RMS |Kx| over the grid {out['rms_kx']:.3f}", flush=True)
    for algo in args.algos.split(","):
        for hp in ({}, {"learning_rate": 1e-4}):  # the defaults; a tenth of DDPG/TD3/NAF's 1e-3 if they diverge
            label = algo if not hp else f"{algo}, learning_rate 1e-4"
            t0 = time.perf_counter()
            try:
                run = ql.train(handle, algo=algo, steps=args.steps, seeds=args.seeds, seed=0, **hp)
            except ql.QLearnError as e:  # a diverged run is a result: recorded, then the lower rate is tried
                out["algos"][label] = {"seconds": time.perf_counter() - t0, "diverged": str(e)}
                print(f"  {label}: {e}", flush=True)
                continue
            seconds = time.perf_counter() - t0
            rows = []
            for k in range(args.seeds):
                mu = np.asarray(run.predict(xs, seed_index=k), np.float64).reshape(len(xs), args.dims)
                rows.append({"action_rms_error": float(np.sqrt(np.mean(np.sum((mu - target) ** 2, 1))))})
            returns = np.asarray(run.evaluate(episodes=20), float)
            for k, r in enumerate(returns):
                rows[k]["return"] = float(r)
            out["algos"][label] = {"seconds": seconds, "seeds": rows}
            print(f"  {label}: action RMS error {np.mean([r['action_rms_error'] for r in rows]):.3f} "
                  f"(per seed {[round(r['action_rms_error'], 3) for r in rows]}), return {returns.mean():.2f} "
                  f"[{seconds:.0f} s]", flush=True)
            break
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "lqr_continuous.json").write_text(json.dumps(out, indent=1))
    lines = ["# NAF, DDPG and TD3 on `lqr` against the Riccati solution", "",
             f"`python benchmarks/lqr_continuous.py --steps {args.steps} --seeds {args.seeds} --dims {args.dims}`: "
             f"each algorithm at its defaults, {args.steps:,} env steps per seed. K = {np.round(sol.K, 4).tolist()}.", "",
             f"Optimal policy's return on the 200-step episodes: {out['optimal_return']:.2f}; the zero policy's: "
             f"{out['zero_return']:.2f}. RMS |Kx| over the grid (the zero policy's action error): {out['rms_kx']:.3f}.", "",
             "| algorithm | action RMS error per seed | mean return (20 greedy episodes) | seconds |", "|---|---|---|---|"]
    for algo, r in out["algos"].items():
        if "diverged" in r:
            lines.append(f"| {algo} | diverged ({r['diverged'].split(':')[0]}) | — | {r['seconds']:.0f} |")
            continue
        errors = ", ".join(f"{s['action_rms_error']:.3f}" for s in r["seeds"])
        mean_return = np.mean([s["return"] for s in r["seeds"]])
        lines.append(f"| {algo} | {errors} | {mean_return:.2f} | {r['seconds']:.0f} |")
    (path / "lqr_continuous.md").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
