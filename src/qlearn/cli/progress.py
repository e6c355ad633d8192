"""The progress bar of ``qlearn train``: rich, on stderr, fed between chunks."""

from __future__ import annotations

import time
from typing import Any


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
        episodes = _first(record, "episodes")  # the running count per seed (qlearn.train.contract.Metrics)
        if self._first_step is None:
            self._first_step = (step, time.monotonic())
        s0, t0 = self._first_step
        dt = time.monotonic() - t0
        rate = (step - s0) * self.seeds / dt if dt > 0 and step > s0 else None
        ret = _first(record, "return_mean")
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
