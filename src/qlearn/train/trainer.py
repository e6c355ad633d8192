"""The trainer protocol every family's trainer meets, and the part of it they share.

A trainer is built as ``Trainer(env, algo, *, steps=None, episodes=None, seeds=None, seed=0,
callback=None, **options_and_hyperparameters)`` and has ``run_chunk() -> Metrics`` (one chunk,
``qlearn.train.contract.Metrics``), ``done``, ``step``, ``run(callback) -> Run``, ``train()``,
``result() -> Run``, ``checkpoint(dir)``, ``restore(dir, env=None, callback=None)`` (a classmethod)
and ``load_run(dir, meta, arrays)`` (what ``qlearn.load`` calls); its checkpoints record
``"kind": <family name>``; ``seeds=None`` is the family's ``default_seeds``, as in ``qlearn.train``,
``qlearn.sweep`` and the CLI. :class:`TrainerBase` holds what they share: the common arguments'
checks, ``run`` / ``train`` and the callback between chunks, and the per-seed episode lists of
the trainers whose chunks report episodes seed by seed (deep, marl).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from qlearn.errors import QLearnError, check_range
from qlearn.train.contract import upgrade_metrics
from qlearn.train.stats import padded_episodes, unpadded_episodes


def check_callback(callback: Any) -> Callable | None:
    if callback is not None and not callable(callback):
        raise QLearnError(f"callback must be callable or None, got {callback!r}.")
    return callback


class TrainerBase:
    """What every family's trainer shares (the module docstring has the protocol)."""

    kind = ""  # the family's name, recorded in checkpoints
    callback: Callable[[Any, dict], Any] | None = None
    stopped = False  # a callback returned False

    @classmethod
    def default_seeds(cls) -> int:
        """The family's default number of seeds (``Family.default_seeds``): one default for the
        trainers, ``qlearn.train``, ``qlearn.sweep`` and the CLI."""
        from qlearn.agents.registry import get_family

        return get_family(cls.kind).default_seeds

    def _check_budget(self, what: str, steps: Any, seeds: Any, seed: Any, chunk_steps: Any, default_chunk: int,
                      callback: Any) -> None:
        """``steps`` (env steps per seed, required), ``seeds``, ``seed``, ``chunk_steps`` and
        ``callback``, checked the same way by the deep, marl and distributed trainers."""
        if steps is None:
            raise QLearnError(f"steps must be given for {what}, got None.")
        self.steps = int(check_range("steps", steps, 1, integer=True))
        self.seeds = int(check_range("seeds", self.default_seeds() if seeds is None else seeds, 1, integer=True))
        self.seed = int(check_range("seed", seed, 0, integer=True))
        self.chunk_steps = int(check_range("chunk_steps", default_chunk if chunk_steps is None else chunk_steps, 1,
                                           integer=True))
        self.callback = check_callback(callback)

    # -- driving -------------------------------------------------------------------------------
    def run(self, callback: Callable[[Any, dict], Any] | None = None):
        """Run chunks to the end of the budget, ``callback(trainer, metrics)`` after each (False
        stops, with the state consistent, so it can be checkpointed); return the Run."""
        if callback is not None:
            self.callback = check_callback(callback)
        try:
            while not self.done:
                self.run_chunk()
        finally:
            self.close()
        return self.result()

    def train(self):
        return self.run()

    def close(self) -> None:
        """Release what the trainer holds outside this process (Ray's actors); nothing by default."""

    def _book_metrics(self, metrics: dict) -> dict:
        """Keep a chunk's metrics and hand them to the callback."""
        self.metrics.append(metrics)
        if self.callback is not None and self.callback(self, metrics) is False:
            self.stopped = True
        return metrics

    # -- episodes, per seed (deep, marl) --------------------------------------------------------
    def _start_episodes(self) -> None:
        self._returns: list[list[np.ndarray]] = [[] for _ in range(self.seeds)]
        self._lengths: list[list[np.ndarray]] = [[] for _ in range(self.seeds)]

    def _book_episodes(self, summary: dict) -> tuple[list[np.ndarray], np.ndarray, list[int]]:
        """Keep the episodes a chunk finished (``summary``'s ``done``, ``episode_return`` and
        ``episode_length``, (seeds, T) each); return each seed's returns of this chunk, all its
        lengths and each seed's running count."""
        chunk_returns = []
        for s in range(self.seeds):
            done = np.asarray(summary["done"][s])
            self._returns[s].append(np.asarray(summary["episode_return"][s])[done].astype(np.float32))
            self._lengths[s].append(np.asarray(summary["episode_length"][s])[done].astype(np.int64))
            chunk_returns.append(self._returns[s][-1])
        lengths = np.concatenate([self._lengths[s][-1] for s in range(self.seeds)])
        counts = [sum(len(r) for r in per) for per in self._returns]
        return chunk_returns, lengths, counts

    def episode_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(returns, lengths, counts): (seeds, E) padded with NaN / -1, and episodes per seed."""
        return padded_episodes(self._returns, self._lengths)

    def _restore_common(self, meta: dict, arrays: dict) -> None:
        """The end of every ``restore``: chunk count, metrics (in today's schema), wall time and
        the episodes so far."""
        self.chunk_index = int(meta["chunk_index"])
        self.metrics = upgrade_metrics(meta["metrics"], self.seeds)
        self.wall_seconds = float(meta["wall_seconds"])
        if "counts" in arrays:
            self._returns, self._lengths = unpadded_episodes(arrays["returns"], arrays["lengths"], arrays["counts"])
