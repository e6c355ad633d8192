"""Training logs: one JSON object per line (``metrics.jsonl``), optionally TensorBoard too.

:class:`MetricsLog` appends records and flushes each one, so a run killed at any moment leaves
every complete line readable; :func:`read_metrics` skips a torn last line. Values are made
JSON-safe (numpy scalars and arrays to Python, NaN and infinities to ``null``).

TensorBoard event files are written with tensorboardX, an optional extra
(``pip install "qlearn[tensorboard]"``); asking for them without it is a one-sentence error.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from qlearn.errors import QLearnError


def json_safe(value: Any) -> Any:
    """Convert numpy values, tuples and non-finite floats into plain JSON (NaN/inf -> None)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.ndarray) or hasattr(value, "__array__") and not isinstance(value, (str, bytes)):
        arr = np.asarray(value)
        return json_safe(arr.item()) if arr.ndim == 0 else json_safe(arr.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return f if math.isfinite(f) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


class MetricsLog:
    """Append-only JSONL log, optionally mirrored to TensorBoard scalars."""

    def __init__(self, path: str | os.PathLike, *, tensorboard_dir: str | os.PathLike | None = None):
        self.path = Path(path)
        self._file = open(self.path, "a", encoding="utf-8")
        self._tb = make_tensorboard_writer(tensorboard_dir) if tensorboard_dir is not None else None

    def log(self, record: dict[str, Any], *, step: int | None = None) -> None:
        """Write one record as a JSON line; numeric fields also go to TensorBoard at ``step``."""
        record = json_safe(record)
        self._file.write(json.dumps(record, sort_keys=True) + "\n")
        self._file.flush()
        if self._tb is not None and step is not None:
            self._scalars(record, step)

    def log_many(self, records: list[dict[str, Any]], *, step_key: str | None = None) -> None:
        """Write many records with one flush (per-episode aggregates at the end of a run); with
        TensorBoard, ``record[step_key]`` is each record's step there."""
        records = [json_safe(r) for r in records]
        self._file.write("".join(json.dumps(r, sort_keys=True) + "\n" for r in records))
        self._file.flush()
        if self._tb is not None and step_key is not None:
            for record in records:
                step = record.get(step_key)
                if isinstance(step, list):  # a bin [first, last]
                    step = step[-1]
                if isinstance(step, int):
                    self._scalars(record, step)

    def _scalars(self, record: dict[str, Any], step: int) -> None:
        prefix = record.get("type", "train")
        for key, value in record.items():
            if isinstance(value, (int, float)) and not isinstance(value, bool):
                self._tb.add_scalar(f"{prefix}/{key}", value, global_step=int(step))

    def close(self) -> None:
        self._file.close()
        if self._tb is not None:
            self._tb.close()

    def __enter__(self) -> "MetricsLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def make_tensorboard_writer(directory: str | os.PathLike):
    """A tensorboardX SummaryWriter, or a clear error when the extra is not installed."""
    try:
        from tensorboardX import SummaryWriter
    except ImportError:
        raise QLearnError(
            "--tensorboard needs the tensorboardX package; install it with pip install \"qlearn[tensorboard]\"."
        ) from None
    return SummaryWriter(logdir=str(directory))


def read_metrics(path: str | os.PathLike) -> list[dict[str, Any]]:
    """All complete records of a JSONL log; a torn or corrupt line (a crash mid-write) is skipped."""
    path = Path(path)
    if not path.is_file():
        return []
    out = []
    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            line = line.strip()
            if not line:
                continue
            try:
                record = json.loads(line)
            except json.JSONDecodeError:
                continue
            if isinstance(record, dict):
                out.append(record)
    return out


def rewrite_metrics(path: str | os.PathLike, records: list[dict[str, Any]]) -> None:
    """Atomically replace a log with ``records`` (used on resume to drop lines past the checkpoint)."""
    from qlearn.io.checkpoint import atomic_write_text

    text = "".join(json.dumps(json_safe(r), sort_keys=True) + "\n" for r in records)
    atomic_write_text(path, text)
