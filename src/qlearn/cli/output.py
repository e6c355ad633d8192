"""Where the CLI's output goes, and how a malformed command line ends.

Results go to stdout (or, with ``--json``, one JSON object and nothing else there); messages and
progress go to stderr. argparse's own complaints become :class:`UsageError` (a ``QLearnError``),
so every user mistake ends the same way: ``error: <one sentence>`` on stderr, exit 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from qlearn.errors import QLearnError, unknown_name

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130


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


class Parser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose complaints are :class:`UsageError` sentences, not exits."""

    def error(self, message: str) -> None:  # type: ignore[override]
        message = message[0].upper() + message[1:] if message else message
        raise UsageError(f"{message.rstrip('.')} (see '{self.prog} --help').")


def help_formatter(prog: str) -> argparse.HelpFormatter:
    return argparse.RawDescriptionHelpFormatter(prog, max_help_position=32, width=100)


def simple_parser(prog: str, description: str) -> argparse.ArgumentParser:
    """The parser of a command with a fixed flag set (everything but ``train``), with ``--json``."""
    p = Parser(prog=prog, description=description, formatter_class=help_formatter)
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout and nothing else")
    return p


def check_unknown(parser: argparse.ArgumentParser, extras: list[str]) -> None:
    """Refuse what ``parse_known_args`` left over, suggesting the closest known flag."""
    if not extras:
        return
    first = extras[0]
    if first.startswith("-"):
        options = [s for a in parser._actions for s in a.option_strings if s.startswith("--")]
        flag = first.split("=", 1)[0]
        raise unknown_name(f"{parser.prog} option", flag, options)
    raise UsageError(f"Unexpected argument '{first}' (see '{parser.prog} --help').")
