"""User-facing errors.

Every mistake a user can make (a bad hyperparameter, an unknown name, a malformed array or file)
raises :class:`QLearnError` with one sentence naming the parameter, the value and what is
allowed. The CLI prints that sentence and exits non-zero; it never shows a traceback for one.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class QLearnError(ValueError):
    """A user mistake, explained in one sentence."""


class QLearnWarning(UserWarning):
    """A run that goes on but is going wrong (e.g. values beyond any return the task can give),
    explained in one sentence."""


def unknown_name(kind: str, value: object, choices: Iterable[str]) -> QLearnError:
    """An error for an unknown name that suggests the closest known one."""
    choices = sorted(choices)
    close = difflib.get_close_matches(str(value), choices, n=1, cutoff=0.5)
    hint = f" Did you mean '{close[0]}'?" if close else ""
    return QLearnError(f"Unknown {kind} '{value}'.{hint} Known: {', '.join(choices)}.")


def check_range(
    name: str,
    value: object,
    low: float | None = None,
    high: float | None = None,
    *,
    low_open: bool = False,
    high_open: bool = False,
    integer: bool = False,
) -> float:
    """Validate a number against an interval and return it; raise a one-sentence error otherwise."""
    lo_b = "(" if low_open else "["
    hi_b = ")" if high_open else "]"
    interval = f"{lo_b}{'-inf' if low is None else low}, {'inf' if high is None else high}{hi_b}"
    what = "an integer" if integer else "a number"
    if isinstance(value, bool) or not isinstance(value, (int, float)) and not hasattr(value, "__float__"):
        raise QLearnError(f"{name} must be {what} in {interval}, got {value!r}.")
    try:
        number = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise QLearnError(f"{name} must be {what} in {interval}, got {value!r}.") from None
    if number != number:
        raise QLearnError(f"{name} must be {what} in {interval}, got NaN.")
    if integer and number != int(number):
        raise QLearnError(f"{name} must be {what} in {interval}, got {value!r}.")
    bad = (
        (low is not None and (number < low or (low_open and number == low)))
        or (high is not None and (number > high or (high_open and number == high)))
    )
    if bad:
        raise QLearnError(f"{name} must be {what} in {interval}, got {value!r}.")
    return int(number) if integer else number
