"""``qlearn sweep``: a grid (or random search) of configs x seeds, as few compiled programs as
their shapes allow; a results table on the terminal (one JSON object with ``--json``), the
table, the JSON and a plot in the sweep directory, and ``--resume DIR`` after an interruption.

``--grid NAME=V1,V2,...`` (repeatable) names a hyperparameter of ``--algo`` (dashes or
underscores) and its values; a schedule keeps its own commas (``--grid epsilon=0.1,linear:1,0.05,0.5``).
With ``--search N`` the values may be ``uniform:LO,HI``, ``loguniform:LO,HI`` or ``int:LO,HI``.
Flags of the algorithm's hyperparameters (``--gamma 0.99``) fix them for every config.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import re
import signal
from pathlib import Path
from typing import Any

from qlearn.cli.flags import add_config_flags, config_fields, convert_value, family_defaults, hyperparameters_from_args
from qlearn.cli.output import EXIT_INTERRUPTED, Output, Parser, check_unknown, help_formatter
from qlearn.errors import QLearnError, check_range, unknown_name

DEFAULT_ALGO = "q-learning"


def _parser(algo: str | None) -> argparse.ArgumentParser:
    from qlearn.sweeps.result import METRICS

    p = Parser(
        prog="qlearn sweep", formatter_class=help_formatter, add_help=algo is not None,
        description="Train every config of a grid (or a random search) for several seeds, as few compiled\n"
        "programs as their shapes allow, and rank the configs.",
        epilog="Examples: qlearn sweep frozenlake-8x8 --steps 200000 --grid alpha=0.05,0.1,0.2,poly:0.8 \\\n"
        "             --grid epsilon=0.05,0.1,linear:1,0.05,0.5 --gamma 0.99\n"
        "          qlearn sweep cliffwalking --algo sarsa --episodes 500 --search 20 \\\n"
        "             --grid alpha=loguniform:0.01,1 --grid epsilon=uniform:0.01,0.3 --metric final_return\n"
        "          qlearn sweep --resume runs/sweep-frozenlake-8x8-q-learning-20261215-080000",
    )
    p.add_argument("env", nargs="?", default=None, metavar="ENV", help="environment: a built-in name (qlearn list)")
    p.add_argument("--algo", default=DEFAULT_ALGO, help=f"algorithm (default: {DEFAULT_ALGO})")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="a hyperparameter and its values (repeatable; the configs are every combination)")
    p.add_argument("--search", type=int, default=None, metavar="N",
                   help="draw N configs at random from the --grid values/distributions instead")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--steps", type=int, default=None, metavar="N", help="env steps per seed")
    budget.add_argument("--episodes", type=int, default=None, metavar="N", help="episodes per seed")
    p.add_argument("--seeds", type=int, default=None, metavar="K",
                   help=f"seeds per config (default: the family's, as qlearn train: {family_defaults('seeds')})")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="base random seed (default: 0)")
    p.add_argument("--metric", default=None, choices=METRICS,
                   help="what the table ranks by (default: exact_value on finite MDPs, else final_return)")
    p.add_argument("--out", default=None, metavar="DIR", help="sweep directory (default: runs/sweep-<env>-<algo>-<time>)")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the interrupted sweep in DIR")
    p.add_argument("--checkpoint-every", type=float, default=60.0, metavar="SECONDS",
                   help="checkpoint interval in seconds (default: 60)")
    p.add_argument("--backend", default="local", choices=("local", "ray"),
                   help="local: this process; ray: Ray Tune trials (needs qlearn[distributed])")
    p.add_argument("--address", default=None, metavar="ADDR", help="Ray cluster address for --backend ray")
    p.add_argument("--configs-per-trial", type=int, default=None, metavar="N",
                   help="--backend ray: at most N configs per Tune trial (default: one trial per program)")
    p.add_argument("--asha", action="store_true", help="--backend ray: stop weak trials early (Tune's ASHA)")
    p.add_argument("--no-plots", action="store_true", help="skip sweep.png")
    p.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE",
                   help="keyword argument for the environment (repeatable)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    p.add_argument("--quiet", action="store_true", help="no progress bar or messages on stderr")
    return p


def parse_grid(items: list[str], config_cls: type) -> dict[str, list]:
    """``["alpha=0.05,0.1", ...]`` -> ``{"alpha": [0.05, 0.1], ...}`` with values converted as
    the matching ``--flag`` would convert them."""
    from qlearn.sweeps.space import parse_values

    fields = {f.name: f for f in config_fields(config_cls)}
    grid: dict[str, list] = {}
    for item in items:
        name, sep, text = item.partition("=")
        if not sep:
            raise QLearnError(f"--grid takes NAME=V1,V2,..., got {item!r}.")
        name = name.strip().replace("-", "_")
        if name not in fields:
            raise unknown_name("hyperparameter for --grid", name, fields)
        if name in grid:
            raise QLearnError(f"--grid {name} is given twice; list all its values in one --grid.")
        values = parse_values(name, text)
        grid[name] = [convert_value(fields[name], v) if not _is_distribution(v) else v for v in values]
    return grid


def _is_distribution(value: Any) -> bool:
    from qlearn.sweeps.space import DISTRIBUTIONS

    return isinstance(value, str) and value.split(":", 1)[0].strip().lower() in DISTRIBUTIONS


def _default_dir(env_name: str, algo: str) -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = Path("runs") / re.sub(r"[^A-Za-z0-9._-]+", "-", f"sweep-{env_name}-{algo}-{stamp}").strip("-")
    path, n = base, 2
    while path.exists():
        path, n = base.with_name(f"{base.name}-{n}"), n + 1
    return path


class _Bar:
    """A rich progress bar over the sweep's total work (seed-steps or seed-episodes), on stderr."""

    def __init__(self, enabled: bool, label: str):
        self.enabled, self.label, self._bar, self._task = enabled, label, None, None

    def __enter__(self):
        if self.enabled:
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("{task.description}"), BarColumn(bar_width=20),
                                 TextColumn("{task.percentage:>3.0f}%"), TimeElapsedColumn(), TimeRemainingColumn(),
                                 console=Console(stderr=True))
            self._bar.__enter__()
            self._task = self._bar.add_task(self.label, total=1)
        return self

    def __call__(self, done: int, total: int) -> None:
        if self._bar is not None:
            self._bar.update(self._task, completed=done, total=total)

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.__exit__(*exc)


def cmd_sweep(argv: list[str]) -> int:
    from qlearn.agents.registry import algo_for_env, get_algo

    pre = _parser(None)
    known, _ = pre.parse_known_args([a for a in argv if a not in ("-h", "--help")])
    entry = get_algo(known.algo) if known.env is None else algo_for_env(known.algo, known.env)
    parser = _parser(entry.name)
    add_config_flags(parser, entry.config_cls, entry.name)
    args, extras = parser.parse_known_args(argv)
    check_unknown(parser, extras)
    out = Output(json_mode=args.json, quiet=args.quiet)
    kwargs: dict[str, Any] = {"checkpoint_every": check_range("--checkpoint-every", args.checkpoint_every, 0, None)}
    if args.resume is not None:
        given = [flag for flag in ("env", "grid", "search", "steps", "episodes", "out", "env_arg")
                 if getattr(args, flag) not in (None, [])]
        if given or hyperparameters_from_args(args, entry.config_cls):
            raise QLearnError("--resume continues a sweep with its saved settings; give only --resume DIR "
                              "(and --json, --quiet, --no-plots, --checkpoint-every).")
        directory = Path(args.resume)
        from qlearn.sweeps.runner import SWEEP_FILE

        if not (directory / SWEEP_FILE).is_file():
            raise QLearnError(f"'{directory}' holds no sweep (no {SWEEP_FILE}).")
        kwargs["resume"] = directory
        env_name = "sweep"
    else:
        if not args.grid and args.search is None:
            raise QLearnError("give at least one --grid NAME=V1,V2,... (or --search N with --grid distributions).")
        grid = parse_grid(args.grid, entry.config_cls)
        fixed = hyperparameters_from_args(args, entry.config_cls)
        entry.config_cls(**{**fixed, **{k: v[0] for k, v in grid.items() if not _is_distribution(v[0])}})
        env_name = args.env or entry.family.default_env
        if args.seeds is None:
            args.seeds = entry.family.default_seeds
        if args.env_arg:
            from qlearn.cli.flags import _parse_env_args
            import qlearn as ql

            entry.family.prepare_backend(args.seeds)
            env: Any = ql.make(env_name, **_parse_env_args(args.env_arg))
        else:
            entry.family.prepare_backend(args.seeds)
            env = entry.family.resolve_env(env_name)  # a bad name fails here, before any file
        directory = Path(args.out) if args.out else _default_dir(env_name, entry.name)
        kwargs.update(env=env, algo=entry.name, grid=grid, search=args.search, steps=args.steps,
                      episodes=args.episodes, seeds=args.seeds, seed=args.seed, metric=args.metric,
                      backend=args.backend, directory=directory, **fixed)
        ray_options = {k: v for k, v in (("configs_per_trial", args.configs_per_trial),
                                          ("asha", args.asha or None)) if v is not None}
        if args.backend != "ray" and (args.address is not None or ray_options):
            raise QLearnError("--address, --configs-per-trial and --asha are for --backend ray.")
        if args.address is not None:
            kwargs["address"] = args.address
        if ray_options:
            if ray_options.get("configs_per_trial") is not None:
                check_range("--configs-per-trial", ray_options["configs_per_trial"], 1, None, integer=True)
            kwargs["ray_options"] = ray_options
    from qlearn.backend import enable_compile_cache
    from qlearn.sweeps import sweep

    enable_compile_cache()
    out.note(f"Sweep: writing to {directory}")
    previous = signal.getsignal(signal.SIGINT)
    try:
        with _Bar(not args.quiet and not args.json, f"sweep {entry.name}") as bar:
            result = sweep(progress=bar, **kwargs)
    except KeyboardInterrupt:
        out.note(f"interrupted: resume with  qlearn sweep --resume {directory}")
        return EXIT_INTERRUPTED
    finally:
        signal.signal(signal.SIGINT, previous)
    return _finish(result, directory, args, out)


def _finish(result: Any, directory: Path, args: argparse.Namespace, out: Output) -> int:
    from qlearn.io.checkpoint import atomic_write_text

    metric = args.metric or result.metric
    table = result.table(metric)
    best = result.best(metric)
    directory.mkdir(parents=True, exist_ok=True)
    atomic_write_text(directory / "table.txt", str(table) + "\n")
    atomic_write_text(directory / "results.json", result.to_json(metric) + "\n")
    plot = None
    if not args.no_plots:
        plot = directory / "sweep.png"
        result.plot(plot, metric)
    out.print(str(table))
    out.print("")
    out.print(f"best by {metric}: " + ", ".join(f"{k}={v}" for k, v in best.config.items())
              + f"  ({best.row['mean']:.4g} ± {best.row['se']:.2g})")
    out.print(f"{len(result.configs)} configs x {result.seeds} seeds in {result.programs} compiled program(s), "
              f"{result.wall_seconds:.1f} s; results in {directory}")
    out.result({**result.to_dict(metric), "directory": str(directory), "plot": str(plot) if plot else None})
    return 0

