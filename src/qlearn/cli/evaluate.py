"""``qlearn eval DIR``: a saved run's greedy policy, by sampled episodes or exactly (``--exact``)."""

from __future__ import annotations

from typing import Any

import numpy as np

from qlearn.cli.output import Output, simple_parser
from qlearn.cli.results import load_run


def cmd_eval(argv: list[str]) -> int:
    p = simple_parser("qlearn eval", "Evaluate the greedy policy of a saved run.")
    p.add_argument("dir", metavar="DIR", help="run directory written by qlearn train")
    p.add_argument("--episodes", type=int, default=100, metavar="N", help="episodes to sample per seed (default: 100)")
    p.add_argument("--exact", action="store_true", help="exact expected return by policy evaluation (finite envs)")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    from qlearn.errors import check_range

    check_range("--episodes", args.episodes, 1, None, integer=True)
    run = load_run(args.dir)
    result: dict[str, Any] = {"run_dir": args.dir, "algo": run.algo, "family": run.kind}
    extra, lines = run.summary_extra()  # what the family adds: the optimum, exploitability, the joint optimum
    if args.exact:
        values = run.evaluate(exact=True)  # one sentence where the run's env has no model
        gamma = run.discount()
        result.update({"mode": "exact", "gamma": gamma, "greedy_value": [float(v) for v in values],
                       "greedy_value_mean": float(np.mean(values))})
        out.print(f"Exact value of the greedy policy from the start (γ = {gamma:g}):")
        for i, v in enumerate(values):
            out.print(f"  seed {i:>3}: {v:.6f}")
        if "optimal_value" in extra:  # a single-agent finite MDP: its optimum by value iteration
            out.print(f"Optimal: {extra['optimal_value']:.6f}; optimal in {extra['seeds_optimal']} of "
                      f"{len(values)} seeds.")
    else:
        returns = run.evaluate_episodes(args.episodes)
        per_seed = np.nanmean(returns, axis=1)
        result["mode"] = "sampled"
        result["episodes"] = args.episodes
        result["return_mean_per_seed"] = [float(x) for x in per_seed]
        result["return_mean"] = float(np.mean(per_seed))
        result["return_std"] = float(np.std(per_seed))
        out.print(f"Greedy policy over {args.episodes} episodes per seed: mean return {result['return_mean']:.4f} "
                  f"(± {result['return_std']:.4f} across {len(per_seed)} seed{'s' * (len(per_seed) > 1)})")
    for key, value in extra.items():
        result.setdefault(key, value)
    for line in lines:
        out.print(line)
    out.result(result)
    return 0
