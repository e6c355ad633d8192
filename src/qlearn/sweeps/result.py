"""A finished sweep: one run per config, a table of a metric over seeds, the best config, a plot.

Metrics, each one number per seed of a config's run (the table gives their mean ± standard error
over seeds, min and max):

- ``exact_value``: the exact expected discounted return of the seed's greedy policy from the start
  distribution (finite MDPs; the table's ``optimum`` column is the optimal value V* for the
  config's γ, so the gap is what is left to learn);
- ``q_error``: max over allowed (s, a) of |Q(s, a) − Q*(s, a)|, Q* by value iteration for the
  config's γ (finite MDPs, learners whose table is over actions; lower is better);
- ``final_return``: mean undiscounted return of the seed's last 10 % of episodes (at least one);
- ``mean_return``: mean return of all its episodes (the area under the learning curve);
- ``eval_return``: ``run.evaluate()``: the mean return of sampled episodes of the greedy policy
  (100 per seed for the tabular and games families, 20 for deep and multi-agent runs).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from qlearn.errors import QLearnError, unknown_name

METRICS = ("exact_value", "q_error", "final_return", "mean_return", "eval_return")
LOWER_IS_BETTER = ("q_error",)


def _finite_single_agent(run: Any) -> bool:
    return getattr(run, "mdp", None) is not None  # games' runs have none: their oracle is per agent


def _final_returns(run: Any, fraction: float = 0.1) -> np.ndarray:
    out = []
    for k in range(run.seeds):
        r = np.asarray(run.episode_returns[k], np.float64)
        r = r[np.isfinite(r)]
        if len(r) == 0:
            out.append(np.nan)
            continue
        tail = max(1, int(np.ceil(fraction * len(r))))
        out.append(float(np.mean(r[-tail:])))
    return np.asarray(out)


def _q_error(run: Any) -> np.ndarray:
    from qlearn.planning import solve

    q = np.asarray(run.q)
    mdp = run.mdp
    if q.ndim != 3 or q.shape[1:] != (mdp.num_states, mdp.num_actions) or mdp.time_limit:
        raise QLearnError(f"metric 'q_error' needs a stationary Q-table over actions; '{run.algo}' on this env "
                          "has none (use exact_value).")
    q_star = solve(mdp, gamma=float(run.config["gamma"])).q
    live = mdp.action_mask & ~mdp.terminal[:, None]
    return np.max(np.where(live[None], np.abs(q - q_star[None]), 0.0), axis=(1, 2))


def seed_metric(run: Any, metric: str) -> np.ndarray:
    """The ``metric`` of each seed of ``run``, (seeds,)."""
    if metric not in METRICS:
        raise unknown_name("sweep metric", metric, METRICS)
    if metric in ("final_return", "mean_return"):
        if metric == "final_return":
            return _final_returns(run)
        r = np.asarray(run.episode_returns, np.float64)
        return np.array([np.nanmean(row) if np.isfinite(row).any() else np.nan for row in r])
    if metric == "eval_return":
        return np.asarray(run.evaluate(), np.float64)  # the contract: (seeds,), sampled
    if not _finite_single_agent(run):
        raise QLearnError(f"metric '{metric}' needs a finite single-agent MDP; use final_return or eval_return.")
    if metric == "exact_value":
        return np.asarray(run.evaluate(exact=True), np.float64)
    return _q_error(run)


def default_metric(run: Any) -> str:
    return "exact_value" if _finite_single_agent(run) else "final_return"


def _optimum(run: Any) -> float:
    """V* from the start for the run's γ, over the horizon its policies have (``exact_values``'
    rule: the time limit, or UCB-Q's per-step length)."""
    from qlearn.planning.compare import exact_values

    return float(exact_values(run.mdp, run.greedy_policy()[:1], float(run.config["gamma"]), values=[0.0])["optimal_value"])


def _cell(value: Any) -> str:
    return f"{value:.4g}" if isinstance(value, float) else str(value)


class SweepTable(list):
    """The rows of :meth:`Sweep.table` (dicts), printed as an aligned text table."""

    def __str__(self) -> str:
        if not self:
            return "(no configs)"
        names = list(self[0]["config"])
        metric = self[0]["metric"]
        head = [*names, f"{metric} mean", "± s.e.", "min", "max"] + (["optimum"] if self[0]["optimum"] is not None else [])
        rows = []
        for r in self:
            cells = [_cell(r["config"][n]) for n in names]
            cells += [f"{r['mean']:.4g}", f"{r['se']:.2g}", f"{r['min']:.4g}", f"{r['max']:.4g}"]
            if r["optimum"] is not None:
                cells.append(f"{r['optimum']:.4g}")
            rows.append(cells)
        widths = [max(len(h), *(len(c[i]) for c in rows)) for i, h in enumerate(head)]
        line = lambda cells: "  ".join(c.rjust(w) for c, w in zip(cells, widths))  # noqa: E731
        return "\n".join([line(head), line(["-" * w for w in widths]), *map(line, rows)])


@dataclass
class SweepEntry:
    """One config of a sweep: its index, the hyperparameters varied, its run, and a table row."""

    index: int
    config: dict[str, Any]
    run: Any
    row: dict[str, Any]


class Sweep:
    """What ``qlearn.sweep`` returns: ``configs`` (the varied hyperparameters of each config),
    ``runs`` (one run per config, each with ``seeds`` seeds), ``programs`` (how many compiled
    programs ran them), ``wall_seconds``, and :meth:`table`, :meth:`best`, :meth:`plot`,
    :meth:`to_dict`."""

    def __init__(self, *, algo: str, env: Any, configs: list[dict], runs: list, seeds: int, seed: int,
                 programs: int, wall_seconds: float, metric: str | None = None, directory: Any = None):
        self.algo, self.env, self.configs, self.runs = algo, env, configs, runs
        self.seeds, self.seed, self.programs, self.wall_seconds = seeds, seed, programs, wall_seconds
        self.metric = metric or default_metric(runs[0])
        self.directory = directory
        self._cache: dict[str, list[np.ndarray]] = {}
        self._optima: dict[float, float] = {}  # V* by γ: one value iteration per γ, not per row and call

    def values(self, metric: str | None = None) -> np.ndarray:
        """(configs, seeds): ``metric`` of every seed of every config."""
        metric = metric or self.metric
        if metric not in self._cache:
            self._cache[metric] = [seed_metric(run, metric) for run in self.runs]
        return np.stack(self._cache[metric])

    def table(self, metric: str | None = None) -> SweepTable:
        """One row per config: mean ± standard error over seeds of ``metric``, min, max, and the
        optimum where the env is a finite MDP and the metric is ``exact_value``."""
        metric = metric or self.metric
        values = self.values(metric)
        rows = SweepTable()
        for i, (config, v) in enumerate(zip(self.configs, values)):
            v = v[np.isfinite(v)]
            n = len(v)
            rows.append({
                "index": i, "config": dict(config), "metric": metric,
                "mean": float(np.mean(v)) if n else float("nan"),
                "se": float(np.std(v, ddof=1) / np.sqrt(n)) if n > 1 else 0.0,
                "min": float(np.min(v)) if n else float("nan"), "max": float(np.max(v)) if n else float("nan"),
                "seeds": n, "optimum": self._optimum(self.runs[i]) if metric == "exact_value" else None,
            })
        return rows

    def _optimum(self, run: Any) -> float | None:
        if not _finite_single_agent(run):
            return None
        gamma = float(run.config["gamma"])
        if gamma not in self._optima:
            self._optima[gamma] = _optimum(run)
        return self._optima[gamma]

    def best(self, metric: str | None = None) -> SweepEntry:
        """The config with the best mean ``metric`` (the highest; the lowest for ``q_error``)."""
        metric = metric or self.metric
        rows = self.table(metric)
        means = np.array([r["mean"] for r in rows])
        means = np.where(np.isfinite(means), means, np.inf if metric in LOWER_IS_BETTER else -np.inf)
        i = int(np.argmin(means) if metric in LOWER_IS_BETTER else np.argmax(means))
        return SweepEntry(i, dict(self.configs[i]), self.runs[i], rows[i])

    def to_dict(self, metric: str | None = None) -> dict[str, Any]:
        """JSON-able: the table, the best config, and how the sweep ran."""
        metric = metric or self.metric
        best = self.best(metric)
        return {
            "algo": self.algo, "env": _env_name(self.env), "metric": metric, "configs": len(self.configs),
            "seeds": self.seeds, "seed": self.seed, "programs": self.programs, "wall_seconds": self.wall_seconds,
            "table": [{**r, "values": [float(x) for x in self.values(metric)[r["index"]]]} for r in self.table(metric)],
            "best": {"index": best.index, "config": best.config, "mean": best.row["mean"], "se": best.row["se"]},
        }

    def to_json(self, metric: str | None = None) -> str:
        from qlearn.io.logging import json_safe

        return json.dumps(json_safe(self.to_dict(metric)), indent=2)

    def plot(self, path: Any = None, metric: str | None = None):
        """Learning curves (mean over seeds per config) beside the metric per config (mean ± s.e.,
        the optimum as a line); saved to ``path`` when given. Returns the matplotlib Figure."""
        from qlearn.viz.sweep import plot_sweep

        return plot_sweep(self, path, metric or self.metric)

    def __repr__(self) -> str:
        return (f"Sweep({self.algo!r}, {len(self.configs)} configs x {self.seeds} seeds, {self.programs} "
                f"program(s), {self.wall_seconds:.3g} s)")


def _env_name(env: Any) -> str:
    spec = getattr(env, "spec", None)
    if isinstance(spec, dict) and "name" in spec:
        return str(spec["name"])
    return str(getattr(env, "name", None) or env)
