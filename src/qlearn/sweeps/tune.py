"""``qlearn.sweep(..., backend="ray")``: the same sweep as Ray Tune trials, each trial a batch of
configs in one compiled program, on a local Ray the library starts or on a cluster by address.

The driver groups the configs exactly as the local sweep does (``qlearn.sweeps.group``), then
cuts each group into trials of at most ``configs_per_trial`` configs (default: the whole group,
so the trials are the local sweep's programs). A trial runs its configs as one
:class:`~qlearn.sweeps.group.TabularGroup` (deep configs: one trial each), reports after every
chunk (``score``: the mean return of that chunk's finished episodes over its configs, and
``done``: the fraction of its work) and ends with a Tune checkpoint holding each config's trainer
checkpoint. The driver rebuilds each config's Run from it, so the table is computed from the
same runs as the local sweep's: for tabular configs it is equal to the one-program table for
the same seeds (tested), because each config's seeds are bit for bit the same runs.

``sweep.trial_scores`` holds each trial's last reported ``score``. ``asha=True`` adds Tune's
ASHA scheduler on ``score`` (``grace`` reports before it may stop a
trial; use ``configs_per_trial=1`` so it stops configs, not batches). A stopped trial's configs
are kept with the state they had reached (their runs are shorter; ``sweep.stopped`` lists them).

Ray is the ``distributed`` extra; without it this says what to install. A cluster address that
does not answer fails within ``connect_timeout`` seconds, in one sentence.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
import time as _time
from pathlib import Path
from typing import Any

from qlearn.errors import QLearnError

INSTALL = 'backend="ray" needs Ray: pip install "qlearn[distributed]" (or pip install "ray[tune]").'


def _ray():
    try:
        import ray
        from ray import tune
    except ImportError:
        raise QLearnError(INSTALL) from None
    return ray, tune


def _probe(address: str, timeout: float) -> None:
    """Fail in one sentence, within ``timeout`` seconds, when nothing listens at ``address``
    (``ray.init`` itself retries a dead address for minutes)."""
    import socket

    target = address.split("://", 1)[-1]
    host, _, port = target.rpartition(":")
    if not host or not port.isdigit():
        raise QLearnError(f"a Ray address is HOST:PORT or ray://HOST:PORT, got {address!r}.")
    try:
        with socket.create_connection((host, int(port)), timeout=timeout):
            pass
    except OSError:
        raise QLearnError(f"no Ray cluster answered at {address!r} within {timeout:g} s; start one with "
                          "'ray start --head' (docs/sweeps.md) or check the address.") from None


def _init(ray, address: str | None, connect_timeout: float, num_cpus: int | None) -> bool:
    """Start a local Ray (``address=None``) or connect to one; True when this call started it."""
    if ray.is_initialized():
        return False
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "configure_logging": False}
    if address is None:
        kwargs["num_cpus"] = num_cpus or os.cpu_count() or 1
    else:
        if address != "auto":
            _probe(address, connect_timeout)
        kwargs["address"] = address
    try:
        ray.init(**kwargs)
    except Exception as e:  # noqa: BLE001 - Ray raises many kinds; one sentence for all
        where = f"at {address!r}" if address else "locally"
        text = str(e).strip()
        first = text.splitlines()[0] if text else type(e).__name__
        raise QLearnError(f"cannot start or reach Ray {where}: {first.rstrip('.')}.") from None
    return True


def plan_trials(runner: Any, configs_per_trial: int | None) -> list[list[int]]:
    """Config indices per trial: the runner's groups, each cut into pieces of at most
    ``configs_per_trial`` configs."""
    size = configs_per_trial or max(len(g) for g in runner.groups)
    return [g[i: i + size] for g in runner.groups for i in range(0, len(g), size)]


def chunk_score(trainers: list) -> float:
    """A trial's ``score``: the mean over its configs of the last chunk's ``return_mean`` (the
    schema every family's trainer emits, ``qlearn.train.contract.Metrics``); NaN before any
    episode has finished."""
    import numpy as np

    scores = [t.metrics[-1].get("return_mean") for t in trainers if t is not None and t.metrics]
    scores = [s for s in scores if s is not None]
    return float(np.mean(scores)) if scores else float("nan")


def _trial(config: dict, spec: dict, env: Any) -> None:
    """One Tune trial: its configs in one program, reports per chunk, a checkpoint at the end."""
    from ray import tune

    from qlearn.sweeps.runner import SweepRunner

    indices = config["indices"]
    sub = {**spec, "configs": [spec["configs"][i] for i in indices],
           "run_configs": [spec["run_configs"][i] for i in indices]}
    runner = SweepRunner(sub, env)
    every_report = bool(config.get("checkpoint_every_report"))

    def report(done: int, total: int, final: bool = False) -> None:
        metrics = {"score": chunk_score(runner.trainers), "fraction_done": done / max(total, 1)}
        if final or every_report:
            with tempfile.TemporaryDirectory() as d:
                for j, t in zip(indices, runner.trainers):
                    t.checkpoint(Path(d) / f"{j:03d}")
                tune.report(metrics, checkpoint=tune.Checkpoint.from_directory(d))
        else:
            tune.report(metrics)

    runner.run(directory=None, checkpoint_every=float("inf"), progress=report)
    report(runner.total_work(), runner.total_work(), final=True)


def run_on_ray(spec: dict, env: Any, *, address: str | None = None, progress=None, configs_per_trial: int | None = None,
               cpus_per_trial: float = 1.0, asha: bool = False, grace: int = 2, connect_timeout: float = 60.0,
               storage: str | None = None, num_cpus: int | None = None):
    """Run ``spec`` (built by :func:`qlearn.sweeps.runner.sweep`) as Tune trials; returns a Sweep."""
    ray, tune = _ray()
    from qlearn.agents.registry import get_algo
    from qlearn.sweeps.result import Sweep
    from qlearn.sweeps.runner import SweepRunner

    planner = SweepRunner(spec, env)  # builds the trainers only to group them (no program compiles)
    trials = plan_trials(planner, configs_per_trial)
    started = _init(ray, address, connect_timeout, num_cpus)
    trainable = tune.with_resources(tune.with_parameters(_trial, spec=spec, env=env), {"cpu": cpus_per_trial})
    scheduler = None
    if asha:
        from ray.tune.schedulers import ASHAScheduler

        scheduler = ASHAScheduler(metric="score", mode="max", grace_period=grace, time_attr="training_iteration")
    storage = storage or tempfile.mkdtemp(prefix="qlearn-tune-")
    start = _time.perf_counter()
    try:
        tuner = tune.Tuner(
            trainable,
            param_space={"indices": tune.grid_search(trials), "checkpoint_every_report": asha},
            tune_config=tune.TuneConfig(scheduler=scheduler, num_samples=1),
            run_config=tune.RunConfig(storage_path=str(Path(storage).resolve()), name="sweep", verbose=0),
        )
        with contextlib.redirect_stdout(sys.stderr):  # Tune's tables are messages; stdout is the CLI's
            results = tuner.fit()
        trainer_cls = get_algo(spec["algo"]).family.trainer_cls()
        runs: list = [None] * len(spec["configs"])
        stopped: list[int] = []
        scores: dict[tuple, float] = {}
        for result in results:
            if result.error is not None:
                raise QLearnError(f"a Tune trial of the sweep failed: {str(result.error).strip().splitlines()[-1]}")
            indices = result.config["indices"]
            scores[tuple(indices)] = float((result.metrics or {}).get("score", float("nan")))
            if result.checkpoint is None:
                raise QLearnError(f"the Tune trial of configs {indices} ended before its first checkpoint.")
            with result.checkpoint.as_directory() as d:
                for j in indices:
                    trainer = trainer_cls.restore(Path(d) / f"{j:03d}")
                    runs[j] = trainer.result()
                    if not trainer.done:
                        stopped.append(j)
            if progress is not None:
                progress(sum(r is not None for r in runs), len(runs))
    finally:
        if started:
            ray.shutdown()
    sweep = Sweep(algo=spec["algo"], env=env, configs=spec["configs"], runs=runs, seeds=spec["seeds"],
                  seed=spec["seed"], programs=len(trials), wall_seconds=_time.perf_counter() - start,
                  metric=spec.get("metric"))
    sweep.stopped = sorted(stopped)
    sweep.trials = trials
    sweep.trial_scores = [scores.get(tuple(t), float("nan")) for t in trials]  # each trial's last reported score
    return sweep
