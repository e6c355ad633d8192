"""DQN on ``american-put-jax`` against the exact CRR price and Longstaff & Schwartz's least-squares
Monte Carlo price of the same contract (issue 26).

    python benchmarks/american_put_dqn.py [--steps 200000] [--seeds 2] [--episodes 20000]

DQN at its defaults (γ is the env's, 1: rewards are discounted to time 0), ``--seeds`` seeds;
each learned exercise policy is priced by ``--episodes`` greedy episodes (``run.evaluate``: a
Monte Carlo price, with its standard error), beside the LS price (100,000 paths), the CRR
price of the 50-step tree (``ql.solve("american-put")``), the European price (hold to maturity)
and exercising at once (4.0). Writes ``benchmarks/results/american_put_dqn.json`` and ``.md``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

import qlearn as ql
from qlearn.envs.applications import baseline_values
from qlearn.planning.stopping import longstaff_schwartz_put

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200_000)
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--episodes", type=int, default=20_000)
    p.add_argument("--out", default=str(ROOT / "benchmarks" / "results"))
    args = p.parse_args()
    tree = ql.make("american-put")
    crr = ql.solve(tree).value
    european = baseline_values(tree, tree.gamma)["exercise-at-maturity"]
    ls, ls_se = longstaff_schwartz_put()
    t0 = time.perf_counter()
    run = ql.train("american-put-jax", algo="dqn", steps=args.steps, seeds=args.seeds, seed=0)
    seconds = time.perf_counter() - t0
    returns = run.evaluate_episodes(args.episodes)
    prices = returns.mean(1)
    ses = returns.std(1, ddof=1) / np.sqrt(args.episodes)
    out = {"steps": args.steps, "seeds": args.seeds, "episodes": args.episodes, "crr": crr, "european": european,
           "longstaff_schwartz": ls, "longstaff_schwartz_se": ls_se, "dqn_prices": prices.tolist(),
           "dqn_se": ses.tolist(), "train_seconds": seconds}
    print(json.dumps(out, indent=1))
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "american_put_dqn.json").write_text(json.dumps(out, indent=1))
    rows = "\n".join(f"| DQN seed {k} ({args.steps:,} steps) | {v:.4f} ± {s:.4f} |" for k, (v, s) in enumerate(zip(prices, ses)))
    (path / "american_put_dqn.md").write_text(f"""# DQN on `american-put-jax` against the put's price

`python benchmarks/american_put_dqn.py --steps {args.steps} --seeds {args.seeds} --episodes {args.episodes}`:
DQN at its defaults (γ 1, rewards discounted to time 0), each learned exercise policy priced by
{args.episodes:,} greedy episodes (± one standard error). Training took {seconds:.0f} s.

| policy | price |
|---|---|
| CRR tree, 50 steps (exact, `ql.solve("american-put")`) | {crr:.4f} |
| Longstaff–Schwartz, 100,000 paths | {ls:.4f} ± {ls_se:.4f} |
{rows}
| exercise at once | 4.0000 |
| European (hold to maturity) | {european:.4f} |
""")


if __name__ == "__main__":
    main()
