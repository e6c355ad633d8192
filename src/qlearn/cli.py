"""The ``qlearn`` command: train, eval, solve, plot, list.

``qlearn train`` with no arguments is the introduction's job: Q-learning on the 4x4 GridWorld
(α 0.1, γ 0.9, ε 0.1, 1000 episodes, 16 seeds), the learned greedy policy drawn as arrows, its
exact value against the optimum, and a run directory with the learning curve and Q-value plots.

Flags for an algorithm's hyperparameters are generated from its ``Config`` dataclass
(``qlearn.agents.registry.get_algo(name).config_cls``): one ``--field-name`` per field, its
help the field's ``metadata["help"]``, its default the field's default. Because the flag set
depends on ``--algo``, ``train`` parses in two passes with :mod:`argparse` (first ``--algo``,
then the full parser for that algorithm); see docs/design.md, "CLI".

Output contract: with ``--json`` every command prints exactly one JSON object on stdout and
nothing else there; progress and messages go to stderr. A user mistake (``QLearnError``) or a
failed file operation (``OSError``) prints ``error: <one sentence>`` on stderr and exits 2;
Ctrl-C during training checkpoints between chunks and exits 130.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shlex
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from qlearn.backend import enable_compile_cache
from qlearn.errors import QLearnError, unknown_name

COMMANDS = {
    "train": "Train an agent (no arguments: Q-learning on the introduction's GridWorld).",
    "eval": "Evaluate a saved run's greedy policy (sampled episodes, or exactly with --exact).",
    "solve": "Solve a finite environment exactly: V*, Q* and an optimal policy.",
    "plot": "Redraw a run's plots (learning curve, Q-values).",
    "list": "List the environments and algorithms.",
}
DEFAULT_ENV = "gridworld"
DEFAULT_ALGO = "q-learning"
DEFAULT_SEEDS = 16
DEFAULT_TABULAR_EPISODES = 1000
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


# --- output helpers -------------------------------------------------------------------------------


class Output:
    """Where things go: results to stdout (or one JSON object), messages and progress to stderr."""

    def __init__(self, *, json_mode: bool = False, quiet: bool = False):
        self.json_mode = json_mode
        self.quiet = quiet

    def print(self, text: str = "") -> None:
        """Human-readable result text: stdout, unless --json (then nothing)."""
        if not self.json_mode:
            print(text, flush=True)

    def note(self, text: str) -> None:
        """A message about what is happening: stderr, unless --quiet."""
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def result(self, obj: dict[str, Any]) -> None:
        if self.json_mode:
            from qlearn.io.logging import json_safe

            print(json.dumps(json_safe(obj), sort_keys=True), flush=True)


class UsageError(QLearnError):
    """A malformed command line (argparse's complaint, as one sentence)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # type: ignore[override]
        message = message[0].upper() + message[1:] if message else message
        raise UsageError(f"{message.rstrip('.')} (see '{self.prog} --help').")


def _formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32, width=100)


def _check_unknown(parser: argparse.ArgumentParser, extras: list[str]) -> None:
    if not extras:
        return
    first = extras[0]
    if first.startswith("-"):
        options = [s for a in parser._actions for s in a.option_strings if s.startswith("--")]
        flag = first.split("=", 1)[0]
        raise unknown_name(f"{parser.prog} option", flag, options)
    raise UsageError(f"Unexpected argument '{first}' (see '{parser.prog} --help').")


# --- hyperparameter flags generated from Config dataclasses -------------------------------------------


def config_fields(config_cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(config_cls) if f.init]


def flag_name(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


RESERVED = {"env", "algo", "steps", "episodes", "seeds", "seed", "out", "json", "quiet", "resume",
            "tensorboard", "grid", "start", "walls", "env_arg", "checkpoint_every", "no_plots", "help"}


def _default_text(f: dataclasses.Field) -> str:
    if f.default is not dataclasses.MISSING:
        value = f.default
    elif f.default_factory is not dataclasses.MISSING:  # type: ignore[misc]
        value = f.default_factory()  # type: ignore[misc]
    else:
        return "required"
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value)
    return str(value) if not isinstance(value, str) else value


def add_config_flags(parser: argparse.ArgumentParser, config_cls: type, algo: str) -> list[str]:
    """One flag per Config field; returns the field names that got a flag."""
    group = parser.add_argument_group(f"hyperparameters of {algo} (from {config_cls.__name__})")
    names = []
    for f in config_fields(config_cls):
        if f.name in RESERVED:
            continue
        help_text = f.metadata.get("help", "") if f.metadata else ""
        if "default" not in help_text.lower():  # some help sentences explain their default themselves
            help_text = f"{help_text} (default: {_default_text(f)})"
        help_text = help_text.replace("%", "%%")
        default = f.default if f.default is not dataclasses.MISSING else None
        if isinstance(default, bool):
            group.add_argument(flag_name(f.name), dest=f"hp_{f.name}", default=None,
                               action=argparse.BooleanOptionalAction, help=help_text)
        else:
            declared = str(f.type)
            metavar = ("X|SCHEDULE" if declared in ("Any", "typing.Any", "object") else
                       "N,N" if declared.startswith("tuple") else
                       "N" if isinstance(default, int) or declared.startswith("int") else
                       "X" if isinstance(default, float) or declared.startswith("float") else "VALUE")
            group.add_argument(flag_name(f.name), dest=f"hp_{f.name}", default=None, metavar=metavar,
                               help=help_text)
        names.append(f.name)
    return names


def convert_value(f: dataclasses.Field, text: Any) -> Any:
    """Command-line text to the field's type; text that does not convert is passed on for the
    Config to reject with its own sentence (or to parse, as schedules are)."""
    if not isinstance(text, str):
        return text
    default = f.default if f.default is not dataclasses.MISSING else None
    declared = f.type if isinstance(f.type, str) else getattr(f.type, "__name__", "")
    if isinstance(default, bool):
        return text
    if declared in ("Any", "typing.Any", "object"):  # a number or a schedule text: the Config parses it
        try:
            return float(text)
        except ValueError:
            return text
    if isinstance(default, int) or declared in ("int",):
        try:
            return int(text)
        except ValueError:
            try:
                return float(text)
            except ValueError:
                raise QLearnError(f"{flag_name(f.name)} must be an integer, got {text!r}.") from None
    if isinstance(default, float) or declared in ("float",):
        try:
            return float(text)
        except ValueError:
            raise QLearnError(f"{flag_name(f.name)} must be a number, got {text!r}.") from None
    if declared.startswith("tuple"):  # e.g. net_arch: "256,256"
        try:
            return tuple(int(x) for x in text.replace(" ", "").split(",") if x)
        except ValueError:
            raise QLearnError(f"{flag_name(f.name)} must be integers separated by commas, got {text!r}.") from None
    if default is None and declared.startswith(("int |", "int|", "float |", "float|")):
        if text.lower() in ("none", "null"):
            return None
        try:
            return int(text) if declared.startswith("int") else float(text)
        except ValueError:
            raise QLearnError(f"{flag_name(f.name)} must be a number or none, got {text!r}.") from None
    return text


def hyperparameters_from_args(args: argparse.Namespace, config_cls: type) -> dict[str, Any]:
    """The hyperparameters the user set on the command line (others keep the Config defaults)."""
    out = {}
    for f in config_fields(config_cls):
        value = getattr(args, f"hp_{f.name}", None)
        if value is not None:
            out[f.name] = convert_value(f, value)
    return out


def config_to_dict(config: Any) -> dict[str, Any]:
    if hasattr(config, "to_dict"):
        return dict(config.to_dict())
    return {f.name: _plain(getattr(config, f.name)) for f in config_fields(type(config))}


def _plain(value: Any) -> Any:
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if hasattr(value, "value_") and type(value).__name__ == "Constant":
        return float(value.value_)
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items()}
    return str(value)


# --- environments ----------------------------------------------------------------------------------


def _parse_cells(flag: str, text: str) -> list[tuple[int, int]]:
    cells = []
    for part in text.replace(" ", "").split(";"):
        if not part:
            continue
        try:
            r, c = (int(x) for x in part.split(","))
        except ValueError:
            raise QLearnError(f"{flag} must list cells as 'row,col' separated by ';', got {text!r}.") from None
        cells.append((r, c))
    return cells


def _parse_env_args(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise QLearnError(f"--env-arg must look like KEY=VALUE, got {item!r}.")
        raw = raw.strip()
        lowered = raw.lower()
        if lowered in ("true", "false"):
            value: Any = lowered == "true"
        elif lowered in ("none", "null"):
            value = None
        else:
            try:
                value = json.loads(raw)
            except json.JSONDecodeError:
                value = raw
        out[key.strip().replace("-", "_")] = value
    return out


def grid_text(value: str) -> str:
    """``--grid`` is either the grid itself (``"0,0,0,1;0,-1,0,0"``) or a file holding it."""
    path = Path(value)
    looks_like_grid = any(ch in value for ch in ",;\n") or value.strip().lstrip("-").replace(".", "").isdigit()
    if not looks_like_grid:
        if not path.is_file():
            raise QLearnError(f"--grid '{value}' is neither a grid like '0,0,0,1;0,-1,0,0' nor an existing file.")
        try:
            return path.read_text()
        except (OSError, UnicodeDecodeError) as e:
            raise QLearnError(f"cannot read grid file '{value}': {getattr(e, 'strerror', None) or e}.") from None
    return value


def build_env(args: argparse.Namespace) -> tuple[Any, str]:
    """The environment and its short name (for the run directory)."""
    import qlearn as ql

    env_kwargs = _parse_env_args(getattr(args, "env_arg", None) or [])
    if getattr(args, "start", None):
        cells = _parse_cells("--start", args.start)
        env_kwargs["start"] = cells[0] if len(cells) == 1 else cells
    if getattr(args, "walls", None):
        env_kwargs["walls"] = _parse_cells("--walls", args.walls)
    if getattr(args, "grid", None) is not None:
        if args.env not in (None, DEFAULT_ENV):
            raise QLearnError(f"--grid describes a grid world; it cannot be combined with env '{args.env}'.")
        env_kwargs["grid"] = grid_text(args.grid)
        return ql.make("gridworld", **env_kwargs), "grid"
    name = args.env or DEFAULT_ENV
    return ql.make(name, **env_kwargs), name


def layout_of(env: Any):
    """The grid layout of a grid world (for drawing), or None for other environments."""
    layout = getattr(env, "layout", None)
    return layout() if callable(layout) else None


def is_finite(env: Any) -> bool:
    return hasattr(env, "to_mdp") and hasattr(env, "num_states")


# --- exact evaluation --------------------------------------------------------------------------------


def exact_values(mdp: Any, policies: np.ndarray, gamma: float) -> dict[str, Any]:
    """Exact expected discounted return from the start distribution: each policy vs the optimum.

    Both sides use the same horizon: the MDP's time limit when it has one, or the length of
    finite-horizon policies (UCB-Q's (seeds, H, S)); ``qlearn.solve`` with that horizon is then
    the true optimum, so "optimal" means optimal for the task the agent was trained on.
    """
    import qlearn as ql

    policies = np.asarray(policies)
    if policies.ndim == 1:  # one policy; otherwise the first axis is the seeds
        policies = policies[None]
    horizon = policies.shape[1] if policies.ndim == 3 else mdp.time_limit
    if policies.ndim == 3 and mdp.time_limit:
        horizon = min(horizon, mdp.time_limit)
    solution = ql.solve(mdp, gamma=gamma, horizon=horizon)
    optimal = float(solution.value)
    values = [float(ql.evaluate_policy(mdp, p, gamma=gamma)) for p in policies]
    values_arr = np.asarray(values)
    tol = 1e-6 * max(1.0, abs(optimal))
    return {
        "gamma": float(gamma),
        "optimal_value": optimal,
        "greedy_value": values,
        "greedy_value_mean": float(values_arr.mean()),
        "seeds_optimal": int(np.sum(values_arr >= optimal - tol)),
        "solution": solution,
    }


def first_step(policy: np.ndarray) -> np.ndarray:
    """A stationary policy (S,) as is; a finite-horizon one (H, S): its first step."""
    return policy[0] if policy.ndim == 2 else policy


def optimal_return(mdp: Any, solution: Any) -> float | None:
    """Expected undiscounted return of the optimal policy (what episode returns approach), if finite."""
    if mdp is None or solution is None:
        return None
    import qlearn as ql

    try:
        return float(ql.evaluate_policy(mdp, np.asarray(solution.policy), gamma=1.0))
    except QLearnError:
        return None


def optimal_length(mdp: Any, solution: Any) -> float | None:
    """Expected number of steps per episode under the optimal policy (1 reward per step, γ = 1), if finite."""
    if mdp is None or solution is None:
        return None
    import qlearn as ql

    terminal = mdp.terminal if mdp.terminal.any() else mdp.terminates
    try:
        steps = ql.TabularMDP(mdp.transitions, np.ones((mdp.num_states, mdp.num_actions)), terminal=terminal,
                              initial=mdp.initial, time_limit=mdp.time_limit, action_mask=mdp.action_mask)
        value = float(ql.evaluate_policy(steps, np.asarray(solution.policy), gamma=1.0))
    except QLearnError:
        return None
    return value if np.isfinite(value) else None


def stationary_q(solution: Any) -> np.ndarray:
    """Q* (S, A) of a solution; for a finite-horizon one, the first step's."""
    q = np.asarray(solution.q, dtype=float)
    return q[0] if q.ndim == 3 else q


# --- train -------------------------------------------------------------------------------------------


def _train_parser(algo: str | None) -> argparse.ArgumentParser:
    p = _Parser(
        prog="qlearn train",
        formatter_class=_formatter,
        description="Train an agent. With no arguments: Q-learning on the introduction's 4x4 GridWorld\n"
        "(α 0.1, γ 0.9, ε 0.1, 1000 episodes, 16 seeds), drawn and checked against the exact optimum.",
        epilog="SCHEDULE: linear:START,END,FRACTION (reach END after FRACTION of the budget),\n"
        "          exponential:START,END,DECAY (START * DECAY^t, clipped at END), or for --alpha\n"
        "          poly:OMEGA (1/n(s,a)^OMEGA per visit). Time t counts episodes under --episodes,\n"
        "          env steps under --steps.\n"
        "The hyperparameter flags depend on --algo: see 'qlearn train --algo NAME --help'.\n"
        "Examples: qlearn train cliffwalking --algo sarsa --alpha 0.5\n"
        "          qlearn train --grid '0,0,1;0,-1,0' --walls 0,1 --epsilon exponential:1,0.01,0.99",
        add_help=algo is not None,
    )
    p.add_argument("env", nargs="?", default=None, metavar="ENV",
                   help=f"environment: a built-in name (qlearn list) or gymnasium:ID (default: {DEFAULT_ENV})")
    p.add_argument("--algo", default=DEFAULT_ALGO, help=f"algorithm (default: {DEFAULT_ALGO}; see qlearn list)")
    budget = p.add_mutually_exclusive_group()
    budget.add_argument("--steps", type=int, default=None, metavar="N", help="env steps per seed")
    budget.add_argument("--episodes", type=int, default=None, metavar="N",
                        help=f"episodes per seed (default for tabular algorithms: {DEFAULT_TABULAR_EPISODES})")
    p.add_argument("--seeds", type=int, default=None, metavar="K",
                   help=f"independent runs trained at once (default: {DEFAULT_SEEDS} tabular, 1 deep)")
    p.add_argument("--seed", type=int, default=None, metavar="S", help="base random seed (default: 0)")
    p.add_argument("--out", default=None, metavar="DIR", help="run directory (default: runs/<env>-<algo>-<time>)")
    p.add_argument("--resume", default=None, metavar="DIR", help="continue the interrupted run in DIR")
    p.add_argument("--checkpoint-every", type=float, default=60.0, metavar="SECONDS",
                   help="checkpoint interval in seconds of training; 0 = after every chunk (default: 60)")
    p.add_argument("--tensorboard", action="store_true", help="also write TensorBoard event files (needs qlearn[tensorboard])")
    p.add_argument("--no-plots", action="store_true", help="skip the PNGs (draw them later with qlearn plot DIR)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    p.add_argument("--quiet", action="store_true", help="no progress bar or messages on stderr")
    env_group = p.add_argument_group("environment options")
    env_group.add_argument("--grid", default=None, metavar="GRID|FILE",
                           help="your own grid world: cell rewards as '0,0,0,1;0,-1,0,0;...' (rows by ';'), or a file; "
                           "positive cells are goals")
    env_group.add_argument("--start", default=None, metavar="ROW,COL", help="start cell of a grid world (default: 0,0)")
    env_group.add_argument("--walls", default=None, metavar="R,C;R,C", help="wall cells of a grid world")
    env_group.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE",
                           help="keyword argument for the environment (repeatable), e.g. is_slippery=false")
    return p


def _algo_from_argv(argv: list[str]) -> str:
    pre = _train_parser(None)
    known, _ = pre.parse_known_args([a for a in argv if a not in ("-h", "--help")])
    return known.algo


def cmd_train(argv: list[str]) -> int:
    from qlearn.agents.registry import get_algo

    algo_name = _algo_from_argv(argv)
    entry = get_algo(algo_name)
    parser = _train_parser(algo_name)
    hp_names = add_config_flags(parser, entry.config_cls, entry.name)
    args, extras = parser.parse_known_args(argv)
    _check_unknown(parser, extras)
    args.argv = list(argv)
    out = Output(json_mode=args.json, quiet=args.quiet)
    if args.resume is None:
        entry.family.prepare_backend(args.seeds or 1)  # before resolving the env starts JAX's backend
    enable_compile_cache()
    if args.resume is not None:
        given = [flag_name(n) for n in hp_names if getattr(args, f"hp_{n}") is not None]
        for flag in ("env", "steps", "episodes", "seeds", "seed", "grid", "start", "walls", "env_arg", "out"):
            value = getattr(args, flag)
            if value not in (None, []):
                given.append(flag.upper() if flag == "env" else flag_name(flag))
        if "--algo" in argv or any(a.startswith("--algo=") for a in argv):
            given.append("--algo")
        if given:
            raise QLearnError(f"--resume continues a run with its saved settings; drop {', '.join(given)}.")
        return _resume(args, out)
    return _train_fresh(args, entry, out)


def _validate_budget(args: argparse.Namespace, entry: Any) -> tuple[int | None, int | None]:
    from qlearn.errors import check_range

    family = entry.family
    if args.seeds is None:
        args.seeds = family.default_seeds
    check_range("--seeds", args.seeds, 1, None, integer=True)
    args.seed = 0 if args.seed is None else args.seed
    check_range("--seed", args.seed, 0, 2**31 - 1, integer=True)
    check_range("--checkpoint-every", args.checkpoint_every, 0, None)
    family.check_budget(entry.name, args.steps, args.episodes, prefix="--")
    if args.steps is not None:
        check_range("--steps", args.steps, 1, None, integer=True)
        return args.steps, None
    if args.episodes is not None:
        check_range("--episodes", args.episodes, 1, None, integer=True)
        return None, args.episodes
    default = family.default_budget_kwargs()
    return default.get("steps"), default.get("episodes")


def _train_fresh(args: argparse.Namespace, entry: Any, out: Output) -> int:
    import qlearn as ql
    from qlearn.io.rundir import RunDir, default_run_dir

    steps, episodes = _validate_budget(args, entry)
    hyper = hyperparameters_from_args(args, entry.config_cls)
    config = entry.config_cls(**hyper)  # validates every value before anything is written
    if not entry.family.finite_env and not (args.grid or args.start or args.walls or args.env_arg):
        from qlearn.train.deep import resolve_env

        env_name = args.env or entry.family.default_env
        env = resolve_env(env_name)  # JAX (gymnax) names and gymnasium:ID; fails here, before any file
    else:
        env, env_name = build_env(args)
    if entry.family.finite_env and not is_finite(env):
        raise QLearnError(
            f"algorithm '{entry.name}' is tabular and needs a finite environment; '{env_name}' is not one "
            "(use a deep algorithm such as dqn)."
        )
    rundir = RunDir.create(args.out if args.out else default_run_dir(env_name, entry.name))
    spec = getattr(env, "spec", None)
    rundir.write_config({
        "algo": entry.name,
        "algo_kind": entry.kind,  # the family, for readers of the run directory
        "env": env_name,
        "env_spec": spec if isinstance(spec, dict) else None,
        "hyperparameters": config_to_dict(config),
        "hyperparameters_given": {k: _plain(v) for k, v in hyper.items()},
        "seeds": args.seeds,
        "seed": args.seed,
        "steps": steps,
        "episodes": episodes,
        "trainer": None,
        "command": "qlearn train " + shlex.join(args.argv),
    })
    out.note(f"Training {entry.name} on {env_name}: {args.seeds} seed(s) x "
             + (f"{episodes} episodes" if episodes else f"{steps} steps") + f"; writing to {rundir.path}")
    budget = {"steps": steps, "episodes": episodes}

    def start(callback):
        return ql.train(env, algo=entry.name, steps=steps, episodes=episodes, seeds=args.seeds,
                        seed=args.seed, callback=callback, **hyper)

    try:
        code = _drive(args, out, rundir, start, env=env, env_name=env_name, algo=entry.name, budget=budget,
                      seeds=args.seeds)
    except BaseException:
        rundir.discard_if_unused()  # a run that failed before its first checkpoint leaves nothing behind
        raise
    if code == EXIT_INTERRUPTED:
        rundir.discard_if_unused()
    return code


def _resume(args: argparse.Namespace, out: Output) -> int:
    import qlearn as ql
    from qlearn.io.rundir import RunDir, restore_trainer

    rundir = RunDir.open(args.resume)
    config = rundir.read_config()
    from qlearn.agents.registry import get_algo

    get_algo(config.get("algo")).family.prepare_backend(int(config.get("seeds", 1)))
    if rundir.summary_path.is_file():
        summary = rundir.read_summary()
        if summary.get("status") == "complete":
            out.note(f"The run in {rundir.path} is already complete; nothing to resume.")
            out.print(f"Run in {rundir.path} is complete (see {rundir.summary_path}).")
            out.result(summary)
            return 0
    if not rundir.has_checkpoint() or not config.get("trainer"):
        raise QLearnError(f"'{rundir.path}' has no checkpoint to resume from.")
    trainer = restore_trainer(config["trainer"], rundir.checkpoint_path)
    step = int(getattr(trainer, "step", 0))
    rundir.truncate_metrics(step)
    kept = rundir.read_metrics()
    env = getattr(trainer, "env", None)
    if env is None and config.get("env_spec"):
        env = ql.make(config["env_spec"]["name"], **config["env_spec"].get("kwargs", {}))
    out.note(f"Resuming {config['algo']} on {config['env']} at step {step} in {rundir.path}")

    def start(callback):
        while not trainer.done:
            metrics = trainer.run_chunk()
            if callback(trainer, metrics) is False:
                break
        return trainer.result()

    budget = {"steps": config.get("steps"), "episodes": config.get("episodes")}
    wall = float(kept[-1].get("wall_seconds") or 0.0) if kept else 0.0
    return _drive(args, out, rundir, start, env=env, env_name=config["env"], algo=config["algo"], budget=budget,
                  seeds=int(config.get("seeds", 1)), resumed_from=step, chunk_index=len(kept), wall_offset=wall)


def _drive(args, out: Output, rundir, start, *, env, env_name: str, algo: str, budget: dict, seeds: int,
           resumed_from: int | None = None, chunk_index: int = 0, wall_offset: float = 0.0) -> int:
    """Run training with logging, progress, interval checkpoints and Ctrl-C; then write results.

    ``start(callback)`` trains (calling ``callback(trainer, metrics)`` between chunks) and returns
    the Run; ``chunk_index`` / ``wall_offset`` continue the chunk count and clock of a resumed run.
    """
    from qlearn.io.logging import MetricsLog
    from qlearn.io.rundir import Recorder, trainer_name

    tb_dir = rundir.tensorboard_path if args.tensorboard else None
    log = MetricsLog(rundir.metrics_path, tensorboard_dir=tb_dir)
    progress = Progress(budget=budget, seeds=seeds, enabled=not args.quiet and sys.stderr.isatty(),
                        label=algo)

    def record_trainer(trainer):  # --resume restores this class
        if rundir.read_config().get("trainer") != trainer_name(trainer):
            rundir.update_config(trainer=trainer_name(trainer))

    recorder = Recorder(rundir, log, checkpoint_every=args.checkpoint_every, progress=progress.update,
                        on_first_chunk=record_trainer, chunk_index=chunk_index, wall_offset=wall_offset)
    previous = _install_sigint(recorder)
    t0 = time.monotonic()
    try:
        with progress:
            run = start(recorder)
    except KeyboardInterrupt:
        # A second Ctrl-C, mid-chunk: the trainer's state is not trusted; the last checkpoint stays.
        log.close()
        if rundir.has_checkpoint():
            print(f"interrupted; the last checkpoint is kept; resume with: qlearn train --resume {rundir.path}",
                  file=sys.stderr)
        else:
            print("interrupted before the first checkpoint; nothing to resume.", file=sys.stderr)
        out.result({"status": "interrupted", "run_dir": str(rundir.path), "checkpoint_step": recorder.checkpoint_step})
        return EXIT_INTERRUPTED
    finally:
        if previous is not None:
            signal.signal(signal.SIGINT, previous)
    stopped_early = recorder.stop_requested and not recorder.budget_spent
    if stopped_early:
        log.close()
        step = recorder.checkpoint_step
        print(f"interrupted at step {step}; checkpoint written to {rundir.checkpoint_path}; "
              f"resume with: qlearn train --resume {rundir.path}", file=sys.stderr)
        out.result({"status": "interrupted", "run_dir": str(rundir.path), "checkpoint_step": step,
                    "resume": f"qlearn train --resume {rundir.path}"})
        return EXIT_INTERRUPTED
    wall = time.monotonic() - t0
    try:
        summary = finish_run(rundir, run, env=env, env_name=env_name, algo=algo, log=log, out=out,
                             plots=not args.no_plots)
    finally:
        log.close()
    summary["wall_seconds"] = float(getattr(run, "wall_seconds", None) or wall)
    if resumed_from is not None:
        summary["resumed_from_step"] = resumed_from
    rundir.write_summary(summary)
    out.result(summary)
    return 0


def _install_sigint(recorder):
    """First Ctrl-C: stop after the current chunk and checkpoint. Second: stop now."""
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None

    def handler(signum, frame):
        if recorder.stop_requested:
            raise KeyboardInterrupt
        recorder.request_stop()
        print("\nstopping after this chunk and writing a checkpoint (Ctrl-C again to stop now)...",
              file=sys.stderr, flush=True)

    return signal.signal(signal.SIGINT, handler)


def finish_run(rundir, run: Any, *, env: Any, env_name: str, algo: str, log, out: Output,
               plots: bool = True) -> dict[str, Any]:
    """Save the finished Run, log per-episode aggregates, draw the plots, print the result; return the summary."""
    from qlearn.io.checkpoint import META_NAME
    from qlearn.io.rundir import episode_records, final_returns, os_error_sentence

    returns = np.atleast_2d(np.asarray(run.episode_returns, dtype=float))
    lengths = getattr(run, "episode_lengths", None)
    log.log_many(episode_records(returns, lengths), step_key="episode")
    try:
        run.save(rundir.path)
    except OSError as e:
        raise os_error_sentence("save the run to", rundir.path, e) from None
    summary: dict[str, Any] = {
        "status": "complete",
        "env": env_name,
        "algo": algo,
        "seeds": int(returns.shape[0]),
        "steps": _int_or_none(getattr(run, "steps", None)),
        "episodes": [int(x) for x in np.asarray(getattr(run, "num_episodes", [returns.shape[1]] * returns.shape[0]))],
        "final_return": final_returns(returns),
        "run_dir": str(rundir.path),
    }
    trainer = getattr(run, "trainer", None)
    if bool(getattr(trainer, "budget_exhausted", False)):
        summary["budget_exhausted"] = True
        out.note(f"note: some seeds hit the step limit ({getattr(trainer, 'max_steps', '?')} steps) before finishing "
                 "their episodes; their curves are shorter.")
    finals = [x for x in summary["final_return"] if x is not None]
    summary["final_return_mean"] = float(np.mean(finals)) if finals else None
    mdp = getattr(run, "mdp", None)
    exact = None
    if mdp is not None and hasattr(run, "greedy_policy"):
        exact = exact_values(mdp, np.asarray(run.greedy_policy()), float(run.config["gamma"]))
        summary.update({k: v for k, v in exact.items() if k != "solution"})
    paths = {"run_dir": str(rundir.path), "config": str(rundir.config_path), "metrics": str(rundir.metrics_path),
             "summary": str(rundir.summary_path), "checkpoint": str(rundir.checkpoint_path / META_NAME)}
    if plots:
        paths.update(draw_plots(rundir.path, run, env=env, env_name=env_name, algo=algo,
                                solution=exact["solution"] if exact else None))
    summary["paths"] = paths
    _print_train_result(out, run, env, env_name, algo, summary, exact)
    return summary


def _int_or_none(x: Any) -> int | None:
    try:
        return int(x)
    except (TypeError, ValueError):
        return None


def draw_plots(directory: Path, run: Any, *, env: Any, env_name: str, algo: str, solution: Any = None) -> dict[str, str]:
    from qlearn.io.rundir import LEARNING_CURVE, Q_VALUES, os_error_sentence
    from qlearn.viz.plots import plot_learning_curve, plot_q_values

    paths = {}
    returns = np.atleast_2d(np.asarray(run.episode_returns, dtype=float))
    seeds = returns.shape[0]
    try:
        if returns.shape[1] > 0:
            paths["learning_curve"] = str(plot_learning_curve(
                returns, Path(directory) / LEARNING_CURVE, episode_lengths=getattr(run, "episode_lengths", None),
                title=f"{algo} on {env_name}: {seeds} seed{'s' * (seeds > 1)}",
                reference_return=optimal_return(getattr(run, "mdp", None), solution),
                reference_length=optimal_length(getattr(run, "mdp", None), solution),
                reference_label="optimal policy's expected"))
        layout = layout_of(env)
        q = getattr(run, "q", None)
        if layout is not None and q is not None:
            q0 = np.asarray(q)[0]
            q0 = q0[0] if q0.ndim == 3 else q0  # UCB-Q: (H, S, A), draw the first step
            policy = first_step(np.asarray(run.greedy_policy())[0])
            ref_q = stationary_q(solution) if solution is not None else None
            ref_policy = first_step(np.asarray(solution.policy)) if solution is not None else None
            paths["q_values"] = str(plot_q_values(
                layout, q0, Path(directory) / Q_VALUES, policy=policy, reference_q=ref_q, reference_policy=ref_policy,
                title=f"{algo}, seed 0: max_a Q and greedy action"))
    except OSError as e:
        raise os_error_sentence("write plots to", directory, e) from None
    return paths


def _print_train_result(out: Output, run, env, env_name: str, algo: str, summary: dict, exact: dict | None) -> None:
    from qlearn.viz.text import render_policy, render_policy_table

    seeds = summary["seeds"]
    eps = summary["episodes"]
    budget = f"{eps[0]} episodes" if len(set(eps)) == 1 else f"{min(eps)}–{max(eps)} episodes"
    out.print(f"{algo} on {env_name}: {seeds} seed{'s' * (seeds > 1)}, {budget} each")
    if hasattr(run, "greedy_policy"):
        policy = first_step(np.atleast_2d(np.asarray(run.greedy_policy()))[0])  # UCB-Q: its first step
        layout = layout_of(env)
        out.print("")
        if layout is not None:
            out.print(render_policy(layout, policy, title="Learned greedy policy (seed 0):",
                                    arrows=getattr(env, "action_arrows", None)))
        elif len(policy) <= 200:
            out.print("Learned greedy policy (seed 0), state: action")
            out.print(render_policy_table(policy, action_names=getattr(env, "action_names", None)))
    if exact is not None:
        out.print("")
        v0 = exact["greedy_value"][0]
        out.print(f"Exact value of this policy from the start: {v0:.4f}   optimal: {exact['optimal_value']:.4f}"
                  f"   (γ = {exact['gamma']:g}, value iteration)")
        out.print(f"Greedy policy is optimal in {exact['seeds_optimal']} of {seeds} seeds"
                  f" (mean value {exact['greedy_value_mean']:.4f}).")
    if summary.get("final_return_mean") is not None:
        out.print(f"Mean return over each seed's last 10% of episodes: {summary['final_return_mean']:.3f}")
    out.print("")
    out.print(f"Run written to {summary['run_dir']}/")
    for key, label in (("learning_curve", "learning curve"), ("q_values", "Q-values")):
        if key in summary.get("paths", {}):
            out.print(f"  {label:<15} {summary['paths'][key]}")
    exact_flag = " --exact" if exact is not None else ""
    out.print(f"Next: qlearn eval {summary['run_dir']}{exact_flag}   |   qlearn train --help")


# --- progress ----------------------------------------------------------------------------------------


class Progress:
    """A rich progress bar on stderr fed between chunks; silent when disabled (not a TTY, --quiet)."""

    def __init__(self, *, budget: dict, seeds: int, enabled: bool, label: str):
        self.enabled = enabled
        self.budget = budget
        self.seeds = seeds
        self.label = label
        self._progress = None
        self._task = None
        self._t0 = time.monotonic()
        self._first_step = None
        self._episodes = 0.0

    def __enter__(self):
        if not self.enabled:
            return self
        from rich.console import Console
        from rich.progress import BarColumn, Progress as RichProgress, TextColumn, TimeElapsedColumn

        self._progress = RichProgress(
            TextColumn("{task.description}"), BarColumn(bar_width=12), TextColumn("{task.percentage:>3.0f}%"),
            TextColumn("{task.fields[info]}"), TimeElapsedColumn(),
            console=Console(stderr=True), transient=False,
        )
        self._progress.__enter__()
        total = self.budget.get("steps") or self.budget.get("episodes") or 1
        self._task = self._progress.add_task(self.label, total=total, info="compiling (a few seconds)…")
        return self

    def __exit__(self, *exc):
        if self._progress is not None:
            self._progress.__exit__(*exc)

    def update(self, trainer: Any, record: dict[str, Any]) -> None:
        if self._progress is None:
            return
        step = int(record.get("step", 0))
        if "chunk_episodes" in record:  # tabular: "episodes" is the running mean per seed
            episodes = _first(record, "episodes")
        else:  # deep: "episodes" counts this chunk's episodes over all seeds
            self._episodes += (_first(record, "episodes") or 0) / self.seeds
            episodes = self._episodes
        if self._first_step is None:
            self._first_step = (step, time.monotonic())
        s0, t0 = self._first_step
        dt = time.monotonic() - t0
        rate = (step - s0) * self.seeds / dt if dt > 0 and step > s0 else None
        ret = _first(record, "mean_return", "return_mean")
        parts = [f"{_si(step)} steps"]
        if episodes is not None:
            parts.append(f"{_si(episodes)} ep")
        if ret is not None:
            parts.append(f"return {ret:.3g}")
        if rate:
            parts.append(f"{_si(rate)} steps/s")
        completed = step if self.budget.get("steps") else (episodes if episodes is not None else 0)
        self._progress.update(self._task, completed=completed, info=" · ".join(parts))


def _si(x: float) -> str:
    """1234567 -> '1.23M' (progress bar numbers that fit a narrow terminal)."""
    x = float(x)
    for unit, scale in (("G", 1e9), ("M", 1e6), ("k", 1e3)):
        if abs(x) >= scale:
            return f"{x / scale:.3g}{unit}"
    return f"{x:.0f}"


def _first(record: dict[str, Any], *keys: str) -> Any:
    for k in keys:
        v = record.get(k)
        if isinstance(v, (int, float)) and not isinstance(v, bool):
            return v
    return None


# --- eval, solve, plot, list ---------------------------------------------------------------------------


def _simple_parser(prog: str, description: str) -> argparse.ArgumentParser:
    p = _Parser(prog=prog, description=description, formatter_class=_formatter)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    return p


def load_run(directory: str) -> Any:
    """The Run saved in a run directory (for an interrupted run: as of its last checkpoint)."""
    import qlearn as ql

    if not Path(directory).is_dir():
        raise QLearnError(f"run directory '{directory}' does not exist.")
    return ql.load(directory)


def cmd_eval(argv: list[str]) -> int:
    p = _simple_parser("qlearn eval", "Evaluate the greedy policy of a saved run.")
    p.add_argument("dir", metavar="DIR", help="run directory written by qlearn train")
    p.add_argument("--episodes", type=int, default=100, metavar="N", help="episodes to sample per seed (default: 100)")
    p.add_argument("--exact", action="store_true", help="exact expected return by policy evaluation (finite envs)")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    from qlearn.errors import check_range

    check_range("--episodes", args.episodes, 1, None, integer=True)
    run = load_run(args.dir)
    result: dict[str, Any] = {"run_dir": args.dir, "algo": getattr(run, "algo", None)}
    if args.exact:
        mdp = getattr(run, "mdp", None)
        if mdp is None:
            raise QLearnError(f"--exact needs a finite environment; the run in '{args.dir}' has none.")
        gamma = float(run.config["gamma"])
        exact = exact_values(mdp, np.asarray(run.greedy_policy()), gamma)
        result.update({k: v for k, v in exact.items() if k != "solution"})
        result["mode"] = "exact"
        out.print(f"Exact value of the greedy policy from the start (γ = {gamma:g}):")
        for i, v in enumerate(exact["greedy_value"]):
            out.print(f"  seed {i:>3}: {v:.6f}")
        out.print(f"Optimal: {exact['optimal_value']:.6f}; optimal in {exact['seeds_optimal']} of "
                  f"{len(exact['greedy_value'])} seeds.")
    else:
        import qlearn as ql

        per_seed = _per_seed_returns(ql.evaluate(run, episodes=args.episodes))
        result["mode"] = "sampled"
        result["episodes"] = args.episodes
        result["return_mean_per_seed"] = [float(x) for x in per_seed]
        result["return_mean"] = float(np.mean(per_seed))
        result["return_std"] = float(np.std(per_seed))
        out.print(f"Greedy policy over {args.episodes} episodes per seed: mean return {result['return_mean']:.4f} "
                  f"(± {result['return_std']:.4f} across {len(per_seed)} seed{'s' * (len(per_seed) > 1)})")
    out.result(result)
    return 0


def _per_seed_returns(evaluation: Any) -> np.ndarray:
    """Mean return per seed from ``qlearn.evaluate``: (seeds,) for tabular runs, (seeds, episodes) for deep."""
    arr = np.asarray(evaluation, dtype=float)
    return arr if arr.ndim <= 1 else np.nanmean(arr.reshape(arr.shape[0], -1), axis=1)


def cmd_solve(argv: list[str]) -> int:
    import qlearn as ql
    from qlearn.errors import check_range
    from qlearn.viz.text import render_policy, render_policy_table, render_q_table, render_values

    p = _simple_parser("qlearn solve", "Solve a finite environment exactly (value iteration): V*, Q*, π*.")
    p.add_argument("env", nargs="?", default=DEFAULT_ENV, metavar="ENV", help=f"environment (default: {DEFAULT_ENV})")
    p.add_argument("--gamma", type=float, default=0.9, metavar="X", help="discount factor in [0, 1] (default: 0.9)")
    p.add_argument("--grid", default=None, metavar="GRID|FILE", help="your own grid world (as for qlearn train)")
    p.add_argument("--start", default=None, metavar="ROW,COL", help="start cell of a grid world")
    p.add_argument("--walls", default=None, metavar="R,C;R,C", help="wall cells of a grid world")
    p.add_argument("--env-arg", action="append", default=[], metavar="KEY=VALUE", help="keyword argument for the environment")
    p.add_argument("--plot", default=None, metavar="PNG", help="also draw V* and π* to this PNG (grid worlds)")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    check_range("--gamma", args.gamma, 0.0, 1.0)
    env, env_name = build_env(args)
    if not is_finite(env):
        raise QLearnError(f"'{env_name}' is not a finite environment, so it has no exact solution here.")
    mdp = env.to_mdp()
    solution = ql.solve(mdp, gamma=args.gamma)
    v = np.asarray(solution.v, dtype=float)
    q = np.asarray(solution.q, dtype=float)
    policy = np.asarray(solution.policy)
    start_value = float(solution.value)
    layout = layout_of(env)
    out.print(f"{env_name}: {mdp.num_states} states, {mdp.num_actions} actions, γ = {args.gamma:g}")
    out.print(f"Optimal value from the start: {start_value:.6f}")
    out.print("")
    if layout is not None:
        out.print(render_values(layout, v, title="V* (optimal state values):"))
        out.print("")
        out.print(render_policy(layout, policy, title="An optimal policy π*:", arrows=getattr(env, "action_arrows", None)))
    elif mdp.num_states <= 200:
        out.print("An optimal policy π* (state: action):")
        out.print(render_policy_table(first_step(policy), action_names=getattr(env, "action_names", None)))
    else:
        out.print(f"(π* has {mdp.num_states} states; see --json.)")
    if mdp.num_states <= 64:
        out.print("")
        out.print(render_q_table(q, layout=layout, action_names=getattr(env, "action_names", None),
                                 title="Q* (optimal action values; * = best):"))
    else:
        out.print(f"(Q* has {mdp.num_states} x {mdp.num_actions} entries; see --json.)")
    result: dict[str, Any] = {"env": env_name, "gamma": args.gamma, "num_states": mdp.num_states,
                              "num_actions": mdp.num_actions, "optimal_value": start_value,
                              "v": v.tolist(), "q": q.tolist(), "policy": policy.tolist()}
    if args.plot and layout is not None:
        from qlearn.viz.plots import plot_q_values

        path = plot_q_values(layout, q, args.plot, title=f"{env_name}: V* and an optimal policy (γ = {args.gamma:g})")
        result["plot"] = str(path)
        out.print(f"\nPlot written to {path}")
    out.result(result)
    return 0


def cmd_plot(argv: list[str]) -> int:
    from qlearn.io.rundir import RunDir

    p = _simple_parser("qlearn plot", "Redraw a run's plots: learning_curve.png and (grid worlds) q_values.png.")
    p.add_argument("dir", metavar="DIR", help="run directory written by qlearn train")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    run = load_run(args.dir)
    rundir = RunDir(args.dir)
    config = rundir.read_config() if rundir.config_path.is_file() else {}
    env = getattr(run, "env", None)
    env_name = config.get("env") or getattr(env, "name", "env")
    algo = getattr(run, "algo", config.get("algo", "agent"))
    solution = None
    mdp = getattr(run, "mdp", None)
    if mdp is not None:  # the same optimum (and horizon) as qlearn train compared against
        solution = exact_values(mdp, np.asarray(run.greedy_policy()), float(run.config["gamma"]))["solution"]
    paths = draw_plots(Path(args.dir), run, env=env, env_name=env_name, algo=algo, solution=solution)
    for key, path in paths.items():
        out.print(f"{key.replace('_', ' ')}: {path}")
    out.result({"run_dir": args.dir, "paths": paths})
    return 0


def cmd_list(argv: list[str]) -> int:
    from qlearn.agents.registry import list_algos
    from qlearn.envs.registry import list_envs

    p = _simple_parser("qlearn list", "List the environments and algorithms.")
    args = p.parse_args(argv)
    out = Output(json_mode=args.json)
    envs = list_envs()
    algos = list_algos()
    width = max([len(e.name) for e in envs] + [len(a.name) for a in algos] + [10])
    out.print("Environments (qlearn train ENV; also gymnasium:ID for Gymnasium envs with a P table):")
    for e in envs:
        out.print(f"  {e.name:<{width}}  {e.kind:<7} {e.description}")
    out.print("")
    out.print("Algorithms (qlearn train --algo NAME):")
    for a in algos:
        out.print(f"  {a.name:<{width}}  {a.kind:<7} {a.description}")
    out.result({
        "envs": [{"name": e.name, "kind": e.kind, "description": e.description} for e in envs],
        "algorithms": [{"name": a.name, "kind": a.kind, "description": a.description} for a in algos],
    })
    return 0


# --- entry point --------------------------------------------------------------------------------------


HANDLERS = {"train": cmd_train, "eval": cmd_eval, "solve": cmd_solve, "plot": cmd_plot, "list": cmd_list}


def overview() -> str:
    from qlearn import __version__

    lines = [f"qlearn {__version__}: the Q-learning family, checked against exact solutions.", "",
             "usage: qlearn COMMAND [options]   (qlearn COMMAND --help for its options)", "", "commands:"]
    lines += [f"  {name:<6} {text}" for name, text in COMMANDS.items()]
    lines += ["", "Start with:  qlearn train      (Q-learning on the introduction's GridWorld, about a minute)"]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """Run the CLI; returns the exit status (the console script passes it to sys.exit)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    try:
        if not argv or argv[0] in ("-h", "--help", "help"):
            print(overview())
            return 0
        if argv[0] in ("-V", "--version"):
            from qlearn import __version__

            print(f"qlearn {__version__}")
            return 0
        command = argv[0]
        if command not in HANDLERS:
            raise unknown_name("command", command, HANDLERS)
        return HANDLERS[command](argv[1:])
    except QLearnError as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_USAGE
    except BrokenPipeError:  # e.g. `qlearn solve | head`: the reader left; say nothing more
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 128 + signal.SIGPIPE
    except OSError as e:
        from qlearn.io.rundir import os_error_sentence

        if e.filename:
            print(f"error: {os_error_sentence('use', e.filename, e)}", file=sys.stderr)
        else:
            print(f"error: {e.strerror or e}.", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("interrupted.", file=sys.stderr)
        return EXIT_INTERRUPTED
    except SystemExit as e:  # argparse's --help exits 0
        return int(e.code or 0) if isinstance(e.code, int) else (0 if e.code is None else EXIT_USAGE)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
