"""Flags generated from an algorithm's ``Config`` dataclass, and the flags that build an environment.

One ``--field-name`` per field of ``get_algo(name).config_cls`` (help = ``metadata["help"]``, its
default shown from the field). Text is converted by the field's declared type (``float``, ``int``,
``tuple[int, ...]`` as ``256,256``, ``bool`` as ``--x/--no-x``); fields typed ``Any`` (numbers or
schedules) pass text through for the Config to parse, so every value is validated in one place,
the Config's ``__post_init__``. ``--layout`` / ``--start`` / ``--walls`` / ``--env-arg`` become
keyword arguments of ``qlearn.make`` (:func:`build_env`).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path
from typing import Any

from qlearn.errors import QLearnError

DEFAULT_ENV = "gridworld"


# --- hyperparameter flags generated from Config dataclasses -------------------------------------------


def config_fields(config_cls: type) -> list[dataclasses.Field]:
    return [f for f in dataclasses.fields(config_cls) if f.init]


def flag_name(field_name: str) -> str:
    return "--" + field_name.replace("_", "-")


RESERVED = {"env", "algo", "steps", "episodes", "seeds", "seed", "out", "json", "quiet", "resume",
            "tensorboard", "layout", "grid", "start", "walls", "env_arg", "checkpoint_every", "no_plots", "help"}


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
            metavar = f.metadata.get("metavar") or (
                "X|SCHEDULE" if declared in ("Any", "typing.Any", "object") else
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
    """Every hyperparameter of a Config, as JSON-able data (for config.json)."""
    if hasattr(config, "to_dict"):
        return dict(config.to_dict())
    return {f.name: plain(getattr(config, f.name)) for f in config_fields(type(config))}


def plain(value: Any) -> Any:
    """A hyperparameter value as JSON-able data (a constant schedule as its number)."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return value
    if hasattr(value, "value_") and type(value).__name__ == "Constant":
        return float(value.value_)
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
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
    """``--layout`` is either the grid itself (``"0,0,0,1;0,-1,0,0"``) or a file holding it."""
    path = Path(value)
    looks_like_grid = any(ch in value for ch in ",;\n") or value.strip().lstrip("-").replace(".", "").isdigit()
    if not looks_like_grid:
        if not path.is_file():
            raise QLearnError(f"--layout '{value}' is neither a grid like '0,0,0,1;0,-1,0,0' nor an existing file.")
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
    if getattr(args, "layout", None) is not None:
        if args.env not in (None, DEFAULT_ENV):
            raise QLearnError(f"--layout describes a grid world; it cannot be combined with env '{args.env}'.")
        env_kwargs["grid"] = grid_text(args.layout)
        return ql.make("gridworld", **env_kwargs), "grid"
    name = args.env or DEFAULT_ENV
    return ql.make(name, **env_kwargs), name


def layout_of(env: Any):
    """The grid layout of a grid world (for drawing), or None for other environments."""
    layout = getattr(env, "layout", None)
    return layout() if callable(layout) else None


def is_finite(env: Any) -> bool:
    return hasattr(env, "to_mdp") and hasattr(env, "num_states")


class RenamedFlag(argparse.Action):
    """A flag that was renamed: using it is one sentence naming the new one (``--grid`` became
    ``--layout`` in train and solve, since ``qlearn sweep --grid`` is a hyperparameter grid)."""

    def __init__(self, option_strings, dest, new: str = "", why: str = "", **kwargs):
        self.new, self.why = new, why
        super().__init__(option_strings, dest, help=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        raise QLearnError(f"{option_string} is now {self.new}{self.why}.")


def add_layout_flags(group, what: str = "your own grid world") -> None:
    """``--layout GRID|FILE``, ``--start`` and ``--walls`` (qlearn train and solve)."""
    group.add_argument("--layout", default=None, metavar="GRID|FILE",
                       help=f"{what}: cell rewards as '0,0,0,1;0,-1,0,0;...' (rows by ';'), or a file; "
                       "positive cells are goals")
    group.add_argument("--grid", action=RenamedFlag, new="--layout", why=" (a grid world's cells; qlearn sweep --grid "
                       "is the hyperparameter grid)")
    group.add_argument("--start", default=None, metavar="ROW,COL", help="start cell of a grid world (default: 0,0)")
    group.add_argument("--walls", default=None, metavar="R,C;R,C", help="wall cells of a grid world")


def family_defaults(what: str) -> str:
    """The families' defaults for the help text, e.g. '16 tabular, 1 deep'."""
    from qlearn.agents.registry import list_families

    families = list_families()
    if what == "seeds":
        return ", ".join(f"{f.default_seeds} {f.name}" for f in families)
    parts = [f"{f.default_budget} {f.name}" for f in families if f.budgets[0] == what]
    if what == "steps":  # a family whose episodes budget cannot end on a continuing task
        parts += [f"{f.continuing_budget} {f.name} on an env that never ends an episode"
                  for f in families if f.continuing_budget is not None]
    return ", ".join(parts)
