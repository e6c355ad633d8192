"""The run directory: everything one training run leaves behind, and how to resume it.

::

    runs/gridworld-q-learning-20260101-120000/
      config.json         algorithm, env spec, every hyperparameter, seeds, budget, versions
      metrics.jsonl       one line per jitted chunk, then one per episode (aggregated over seeds)
      summary.json        final numbers: returns, exact greedy value vs optimum, wall time, paths
      checkpoint.json     the trainer's checkpoint (``trainer.checkpoint(dir)``, at intervals, on
      checkpoint-*.npz    Ctrl-C and at the end as ``run.save(dir)``): ``qlearn.load(dir)`` reads it
                          at any time and ``qlearn train --resume dir`` continues from it
      learning_curve.png  return and episode length per episode, mean and 10–90 % band over seeds
      q_values.png        grid worlds: max_a Q heatmap with greedy arrows (beside the optimum)

config.json and summary.json are written atomically (temp file + fsync + rename), so a crash at any moment
leaves the previous version readable; checkpoints use :mod:`qlearn.io.checkpoint`, which does
the same. :class:`Recorder` is the ``callback`` handed to ``qlearn.train``: between jitted chunks
it logs, feeds the progress display, checkpoints at intervals and stops training when asked
(Ctrl-C), leaving the trainer consistent so the checkpoint can be resumed bit for bit.
"""

from __future__ import annotations

import datetime as _dt
import errno
import json
import os
import re
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from qlearn.errors import QLearnError
from qlearn.io.checkpoint import atomic_write_text
from qlearn.io.logging import MetricsLog, json_safe, read_metrics, rewrite_metrics

RUN_FORMAT = "qlearn-run"
RUN_FORMAT_VERSION = 1
CONFIG = "config.json"
METRICS = "metrics.jsonl"
SUMMARY = "summary.json"
LEARNING_CURVE = "learning_curve.png"
Q_VALUES = "q_values.png"
TENSORBOARD = "tensorboard"


def os_error_sentence(action: str, path: str | os.PathLike, err: OSError) -> QLearnError:
    """One sentence for a failed file operation (disk full, read-only, not a directory ...)."""
    reason = err.strerror or (errno.errorcode.get(err.errno, "") if err.errno else "") or str(err)
    return QLearnError(f"cannot {action} '{path}': {reason}.")


def default_run_dir(env_name: str, algo: str, root: str | os.PathLike = "runs") -> Path:
    """``runs/<env>-<algo>-<timestamp>`` (with ``-2``, ``-3`` ... if that exists already)."""
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    base = re.sub(r"[^A-Za-z0-9._-]+", "-", f"{env_name}-{algo}-{stamp}").strip("-")
    path = Path(root) / base
    n = 2
    while path.exists():
        path = Path(root) / f"{base}-{n}"
        n += 1
    return path


class RunDir:
    """Paths and files of one run directory."""

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    # paths
    @property
    def config_path(self) -> Path:
        return self.path / CONFIG

    @property
    def metrics_path(self) -> Path:
        return self.path / METRICS

    @property
    def summary_path(self) -> Path:
        return self.path / SUMMARY

    @property
    def checkpoint_path(self) -> Path:
        """The trainer checkpoints into the run directory itself, so ``qlearn.load(dir)`` reads it."""
        return self.path

    @property
    def tensorboard_path(self) -> Path:
        return self.path / TENSORBOARD

    # creation and opening
    @classmethod
    def create(cls, path: str | os.PathLike) -> "RunDir":
        """A new run directory; refuse one that already holds a run (that is what --resume is for)."""
        rd = cls(path)
        if rd.path.exists() and not rd.path.is_dir():
            raise QLearnError(f"output directory '{rd.path}' is a file, not a directory.")
        if rd.config_path.exists():
            raise QLearnError(
                f"'{rd.path}' already holds a run; continue it with --resume {rd.path} or choose another --out."
            )
        try:
            rd.path.mkdir(parents=True, exist_ok=True)
            probe = rd.path / ".qlearn-write-test"
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as e:
            raise os_error_sentence("write the run directory", rd.path, e) from None
        return rd

    @classmethod
    def open(cls, path: str | os.PathLike) -> "RunDir":
        """An existing run directory (it must hold a config.json)."""
        rd = cls(path)
        if not rd.path.is_dir():
            raise QLearnError(f"run directory '{rd.path}' does not exist.")
        if not rd.config_path.is_file():
            raise QLearnError(f"'{rd.path}' is not a qlearn run directory ({CONFIG} is missing).")
        return rd

    # JSON files
    def _write_json(self, path: Path, obj: dict[str, Any]) -> None:
        try:
            atomic_write_text(path, json.dumps(json_safe(obj), indent=2, sort_keys=True) + "\n")
        except OSError as e:
            raise os_error_sentence("write", path, e) from None

    def _read_json(self, path: Path, what: str) -> dict[str, Any]:
        try:
            obj = json.loads(path.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise QLearnError(f"'{self.path}' has no {what} ({path.name} is missing).") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError):
            raise QLearnError(f"{what} '{path}' is truncated or not valid JSON.") from None
        if not isinstance(obj, dict):
            raise QLearnError(f"{what} '{path}' is not a JSON object.")
        return obj

    def write_config(self, config: dict[str, Any]) -> None:
        from qlearn import __version__

        record = {"format": RUN_FORMAT, "format_version": RUN_FORMAT_VERSION, "qlearn_version": __version__}
        record.update(config)
        self._write_json(self.config_path, record)

    def read_config(self) -> dict[str, Any]:
        config = self._read_json(self.config_path, "run config")
        if config.get("format") != RUN_FORMAT:
            raise QLearnError(f"'{self.config_path}' is not a qlearn run config.")
        if config.get("format_version") != RUN_FORMAT_VERSION:
            raise QLearnError(
                f"run config '{self.config_path}' has format version {config.get('format_version')!r}; "
                f"this qlearn reads version {RUN_FORMAT_VERSION}."
            )
        return config

    def update_config(self, **changes: Any) -> None:
        config = self.read_config()
        config.update(changes)
        for key in ("format", "format_version", "qlearn_version"):  # write_config sets these
            config.pop(key, None)
        self.write_config(config)

    def write_summary(self, summary: dict[str, Any]) -> None:
        self._write_json(self.summary_path, summary)

    def read_summary(self) -> dict[str, Any]:
        return self._read_json(self.summary_path, "run summary")

    def read_metrics(self) -> list[dict[str, Any]]:
        return read_metrics(self.metrics_path)

    def has_checkpoint(self) -> bool:
        from qlearn.io.checkpoint import META_NAME

        return (self.checkpoint_path / META_NAME).is_file()

    def discard_if_unused(self) -> None:
        """Remove what a fresh run wrote if it never reached a checkpoint (so --out can be reused)."""
        if self.has_checkpoint():
            return
        import shutil

        for name in (CONFIG, METRICS, SUMMARY):
            try:
                (self.path / name).unlink()
            except OSError:
                pass
        shutil.rmtree(self.tensorboard_path, ignore_errors=True)
        try:
            self.path.rmdir()  # only if empty: never delete what someone else put there
        except OSError:
            pass

    def truncate_metrics(self, step: int) -> None:
        """Keep the chunk records up to ``step`` (the checkpoint's); drop everything after it."""
        kept = [r for r in read_metrics(self.metrics_path) if r.get("type") == "chunk" and r.get("step", 0) <= step]
        try:
            rewrite_metrics(self.metrics_path, kept)
        except OSError as e:
            raise os_error_sentence("rewrite", self.metrics_path, e) from None


# --- trainers ---------------------------------------------------------------------------------


def trainer_name(trainer: Any) -> str:
    cls = type(trainer)
    return f"{cls.__module__}:{cls.__qualname__}"


def restore_trainer(directory: str | os.PathLike) -> Any:
    """The trainer of the checkpoint in ``directory``, ready to continue: its family (the
    checkpoint's ``kind``) names the trainer class, so a run directory resumes whatever module
    that class lives in today (config.json's ``trainer`` is a record for readers, not imported)."""
    from qlearn.agents.registry import get_family
    from qlearn.io.checkpoint import read_checkpoint_meta

    family = get_family(read_checkpoint_meta(directory).get("kind"))
    return family.trainer_cls().restore(directory)


def save_trainer_checkpoint(trainer: Any, directory: Path) -> None:
    try:
        trainer.checkpoint(directory)
    except OSError as e:
        raise os_error_sentence("write the checkpoint to", directory, e) from None


# --- the callback between chunks ----------------------------------------------------------------


class Recorder:
    """The ``callback(trainer, metrics)`` of ``qlearn.train``: log, show progress, checkpoint, stop.

    ``checkpoint_every`` is in seconds of wall time (0: after every chunk); a checkpoint is also
    written when training stops (finished or interrupted). ``request_stop()`` (from a SIGINT
    handler) makes the next call return ``False``, which ends training with the trainer's state
    consistent.
    """

    def __init__(
        self,
        rundir: RunDir,
        log: MetricsLog,
        *,
        checkpoint_every: float = 60.0,
        progress: Callable[[Any, dict[str, Any]], None] | None = None,
        chunk_index: int = 0,
        wall_offset: float = 0.0,
        on_first_chunk: Callable[[Any], None] | None = None,
    ):
        self.rundir = rundir
        self.log = log
        self.checkpoint_every = checkpoint_every
        self.progress = progress
        self.trainer: Any = None
        self.chunks = chunk_index
        self.stop_requested = False
        self._last_checkpoint = time.monotonic()
        self._start = time.monotonic()
        self._wall_offset = wall_offset
        self.checkpoint_step: int | None = None
        self.budget_spent = False
        self._on_first_chunk = on_first_chunk

    @property
    def wall_seconds(self) -> float:
        return self._wall_offset + time.monotonic() - self._start

    def request_stop(self) -> None:
        self.stop_requested = True

    def __call__(self, trainer: Any, metrics: dict[str, Any]) -> bool:
        if self.trainer is None and self._on_first_chunk is not None:
            self._on_first_chunk(trainer)
        self.trainer = trainer
        self.chunks += 1
        step = int(getattr(trainer, "step", metrics.get("step", 0)))
        # Our chunk count (1-based, continued across --resume) and step win over the trainer's.
        record = {"type": "chunk", **_scalars(metrics), "chunk": self.chunks, "step": step,
                  "wall_seconds": round(self.wall_seconds, 4)}
        self.log.log(record, step=step)
        if self.progress is not None:
            self.progress(trainer, record)
        done = bool(getattr(trainer, "done", False))
        self.budget_spent = done  # as of this chunk (a trainer may count a requested stop as done later)
        if not done and (self.stop_requested or time.monotonic() - self._last_checkpoint >= self.checkpoint_every):
            self.checkpoint()
        return not self.stop_requested

    def checkpoint(self) -> None:
        if self.trainer is None:
            return
        save_trainer_checkpoint(self.trainer, self.rundir.checkpoint_path)
        self.checkpoint_step = int(getattr(self.trainer, "step", 0))
        self._last_checkpoint = time.monotonic()


def _scalars(metrics: dict[str, Any]) -> dict[str, Any]:
    """The scalar entries of a chunk's metrics (arrays per seed are reduced to their mean)."""
    out: dict[str, Any] = {}
    for key, value in (metrics or {}).items():
        if isinstance(value, (str, bool, int, float, np.integer, np.floating)):
            out[key] = value
            continue
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            continue
        if arr.size == 0:
            continue
        with np.errstate(all="ignore"):
            out[key] = float(np.nanmean(arr)) if np.isfinite(arr).any() else None
    return out
