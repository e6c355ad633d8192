"""``qlearn.sweep``: every config of a grid (or a random search) and every seed, in as few
compiled programs as their shapes allow, with progress over the whole work, checkpoints and
resume.

Each config becomes its family's trainer (``TabularTrainer`` for the tabular learners,
games and options; the deep trainer for DQN and the rest). Tabular trainers that can share a
program (:func:`qlearn.sweeps.group.group_key`) run as one
:class:`~qlearn.sweeps.group.TabularGroup`, deep trainers on a JAX env that differ only in
run-time hyperparameters (``DeepTrainer.group_key``) as one
:class:`~qlearn.sweeps.deep_group.DeepGroup`: configs are seeds of one chunk; on the Gymnasium
host loop as one :class:`~qlearn.sweeps.host_group.HostGroup` (one vector env, one jitted call
per step for all). The rest (configs of other shapes, the distributed family) run one after another,
each its own program (the compile caches still share what they can). A sweep's configs all get
the same seeds, so config c's runs are those ``qlearn.train(..., seeds=n, seed=seed, **config_c)``
returns (bit for bit, except a deep sweep of one seed per config: see ``deep_group``): the
configs see common random numbers, which sharpens their comparison.

A sweep with a ``directory`` writes ``sweep.json`` (what it is, every config) and one trainer
checkpoint per config under ``configs/NNN/`` every ``checkpoint_every`` seconds and at the end;
``qlearn.sweep(resume=directory)`` (``qlearn sweep --resume DIR``) continues it bit for bit.
"""

from __future__ import annotations

import json
import time as _time
from pathlib import Path
from typing import Any

from qlearn.agents.registry import algo_for_env, get_algo
from qlearn.errors import QLearnError, check_range
from qlearn.sweeps.deep_group import DeepGroup
from qlearn.sweeps.group import TabularGroup, group_key
from qlearn.sweeps.host_group import HostGroup
from qlearn.sweeps.result import Sweep
from qlearn.sweeps.space import grid_configs, promote_schedules, search_configs

SWEEP_FORMAT = "qlearn-sweep"
SWEEP_FORMAT_VERSION = 1
SWEEP_FILE = "sweep.json"


def _group_chunk(member_seeds: int, total_seeds: int) -> int:
    """The group's chunk length: what each member would choose alone, cut so that the chunk's
    per-seed output buffers of all the group's seeds stay under the engine's bound. (Not the
    length a run of ``total_seeds`` seeds would choose: a sweep gains nothing from progress
    that fine, and each chunk costs a transfer of every member's state.)"""
    from qlearn.train.tabular import trainer as t

    chunk = max(t.DEFAULT_CHUNK, t.CHUNK_SEED_STEPS // member_seeds)
    return max(1, min(chunk, t.MAX_CHUNK_ELEMENTS // total_seeds))


class SweepRunner:
    """Builds the trainers of a sweep, groups them, and runs the groups (see the module docstring)."""

    def __init__(self, spec: dict[str, Any], env: Any, trainers: list | None = None):
        self.spec = spec
        entry = get_algo(spec["algo"])
        self.family = entry.family
        self.trainer_cls = self.family.trainer_cls()
        self.tabular = self.family.sweep_batching == "tabular"
        self.deep = self.family.sweep_batching == "deep"
        self.env = env
        n = len(spec["configs"])
        self.trainers: list = trainers if trainers is not None else [None] * n
        self.runs: list = [None] * n
        self.groups: list[list[int]] = []
        if self.tabular:
            self._build_tabular_groups()
        elif self.deep:
            self._build_deep_groups()
        else:
            self.groups = [[i] for i in range(n)]

    # ------------------------------------------------------------------ building
    def _kwargs(self, i: int, chunk_size: int | None = None) -> dict[str, Any]:
        s = self.spec
        kw: dict[str, Any] = {"seeds": s["seeds"], "seed": s["seed"], **s["fixed"], **s["run_configs"][i]}
        kw.update({k: v for k, v in (("steps", s["steps"]), ("episodes", s["episodes"])) if v is not None})
        if chunk_size is not None and "chunk_size" not in s["fixed"]:
            kw["chunk_size"] = chunk_size
        return kw

    def _make(self, i: int, chunk_size: int | None = None):
        try:
            return self.trainer_cls(self.env, self.spec["algo"], **self._kwargs(i, chunk_size))
        except QLearnError as e:
            raise QLearnError(f"sweep config {i} ({_describe(self.spec['configs'][i])}): {e}") from None

    def _build_tabular_groups(self) -> None:
        n = len(self.spec["configs"])
        if any(t is None for t in self.trainers):
            first = [self._make(i) for i in range(n)]
            keys: dict[tuple, list[int]] = {}
            for i, t in enumerate(first):
                keys.setdefault(group_key(t), []).append(i)
            for members in keys.values():
                chunk = _group_chunk(first[members[0]].seeds, sum(first[i].seeds for i in members))
                for i in members:
                    self.trainers[i] = first[i] if first[i].chunk_size == chunk else self._make(i, chunk)
        keys = {}
        for i, t in enumerate(self.trainers):
            keys.setdefault(group_key(t), []).append(i)
        self.groups = list(keys.values())

    def _build_deep_groups(self) -> None:
        keys: dict[Any, list[int]] = {}
        for i in range(len(self.spec["configs"])):
            if self.trainers[i] is None:
                self.trainers[i] = self._make(i)
            t = self.trainers[i]
            key = None if t.done else t.group_key()
            keys.setdefault(key if key is not None else ("alone", i), []).append(i)
        self.groups = list(keys.values())

    # ------------------------------------------------------------------ running
    def total_work(self) -> int:
        s = self.spec
        return len(s["configs"]) * s["seeds"] * int(s["steps"] or s["episodes"])

    def work_done(self) -> int:
        s, done = self.spec, 0
        for i, t in enumerate(self.trainers):
            if self.runs[i] is not None or (t is not None and t.done):
                done += s["seeds"] * int(s["steps"] or s["episodes"])
            elif t is not None:
                done += _progress(t, s)
        return done

    def run(self, *, directory: Path | None, checkpoint_every: float, progress=None) -> Sweep:
        start = _time.perf_counter()
        last_save = _time.monotonic()
        wall = float(self.spec.get("wall_seconds", 0.0))
        try:
            for members in self.groups:
                if self.tabular or (self.deep and len(members) > 1):
                    group = TabularGroup([self.trainers[i] for i in members]) if self.tabular else (
                        HostGroup if self.trainers[members[0]].host is not None else DeepGroup)(
                        [self.trainers[i] for i in members],
                        lambda j, members=members: f"{members[j]} ({_describe(self.spec['configs'][members[j]])})")
                    while not group.done:
                        group.run_chunk()
                        if progress is not None:
                            progress(self.work_done(), self.total_work())
                        if directory is not None and _time.monotonic() - last_save > checkpoint_every:
                            self.save(directory, wall + _time.perf_counter() - start)
                            last_save = _time.monotonic()
                else:
                    (i,) = members
                    if self.runs[i] is None:
                        self._run_one(i, directory, progress)
        except KeyboardInterrupt:
            if directory is not None:
                self.save(directory, wall + _time.perf_counter() - start)
            raise
        wall += _time.perf_counter() - start
        for i, t in enumerate(self.trainers):
            if self.runs[i] is None:
                self.runs[i] = t.result()
        if directory is not None:
            self.save(directory, wall)
        return Sweep(algo=self.spec["algo"], env=self.env, configs=self.spec["configs"], runs=self.runs,
                     seeds=self.spec["seeds"], seed=self.spec["seed"], programs=len(self.groups),
                     wall_seconds=wall, metric=self.spec.get("metric"), directory=directory)

    def _run_one(self, i: int, directory: Path | None, progress) -> None:
        if self.trainers[i] is None:
            self.trainers[i] = self._make(i)
        trainer = self.trainers[i]
        while not trainer.done:
            trainer.run_chunk()
            if progress is not None:
                progress(self.work_done(), self.total_work())
        self.runs[i] = trainer.result()
        if directory is not None:
            self.save(directory, None)

    # ------------------------------------------------------------------ checkpoints
    def save(self, directory: Path, wall_seconds: float | None) -> None:
        from qlearn.io.checkpoint import atomic_write_text
        from qlearn.io.logging import json_safe

        directory.mkdir(parents=True, exist_ok=True)
        if wall_seconds is not None:
            self.spec["wall_seconds"] = wall_seconds
        for i, t in enumerate(self.trainers):
            if t is not None:
                t.checkpoint(directory / "configs" / f"{i:03d}")
        self.spec["saved"] = [t is not None for t in self.trainers]
        atomic_write_text(directory / SWEEP_FILE, json.dumps(json_safe(self.spec), indent=2))


def _progress(trainer: Any, spec: dict) -> int:
    import numpy as np

    state = getattr(trainer, "state", None)
    if state is not None and hasattr(state, "steps") and hasattr(state, "ep_count"):
        counts = np.asarray(state.steps if spec["steps"] else state.ep_count)
        return int(np.minimum(counts, int(spec["steps"] or spec["episodes"])).sum())
    return int(getattr(trainer, "step", 0)) * spec["seeds"]


def _describe(config: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v}" for k, v in config.items())


def _env_spec(env: Any) -> Any:
    spec = getattr(env, "spec", None)
    return spec if isinstance(spec, dict) and "name" in spec else None


def sweep(
    env: Any = None,
    algo: str = "q-learning",
    *,
    grid: dict[str, Any] | None = None,
    search: int | None = None,
    steps: int | None = None,
    episodes: int | None = None,
    seeds: int | None = None,
    seed: int = 0,
    metric: str | None = None,
    directory: Any = None,
    resume: Any = None,
    checkpoint_every: float = 60.0,
    progress=None,
    backend: str = "local",
    address: str | None = None,
    ray_options: dict[str, Any] | None = None,
    **fixed: Any,
) -> Sweep:
    """Train every config of ``grid`` (or ``search`` random draws from it) for ``seeds`` seeds
    (default: the family's, as in ``qlearn.train``: 16 tabular and games, 8 marl, 1 deep).

    ``grid`` maps hyperparameter names to lists of values (``{"alpha": [0.05, 0.1, "poly:0.8"]}``);
    with ``search=N`` a name may also map to ``"uniform:lo,hi"``, ``"loguniform:lo,hi"`` or
    ``"int:lo,hi"`` (``qlearn.sweeps.space``). Other keywords are hyperparameters (or family
    options) shared by every config. ``metric`` is what :meth:`Sweep.table` and :meth:`Sweep.best`
    rank by (``qlearn.sweeps.result``; default ``exact_value`` on finite MDPs). ``directory``
    keeps checkpoints to resume from (``resume=directory``); ``progress(done, total)`` is called
    between chunks with the work done and the total, in seed-steps (or seed-episodes).
    ``backend="ray"`` splits the sweep into Ray Tune trials (``qlearn.sweeps.tune``) on a local
    Ray or the cluster at ``address``; ``ray_options`` go to
    :func:`~qlearn.sweeps.tune.run_on_ray` (``configs_per_trial``, ``asha``, ``cpus_per_trial`` ...).
    """
    if backend not in ("local", "ray"):
        raise QLearnError(f"backend must be 'local' or 'ray', got {backend!r}.")
    if (address is not None or ray_options) and backend != "ray":
        raise QLearnError("address= and ray_options= are for a Ray sweep; they need backend='ray'.")
    if resume is not None:
        return resume_sweep(resume, checkpoint_every=checkpoint_every, progress=progress)
    if env is None:
        raise QLearnError("sweep needs an environment (a registered name, an env or a TabularMDP).")
    entry = algo_for_env(algo, env)  # h-dqn on a finite env sweeps its tabular twin, h-q
    algo, family = entry.name, entry.family
    family.check_budget(algo, steps, episodes)
    if seeds is None:
        seeds = family.default_seeds  # as qlearn.train and the CLI
    if steps is None and episodes is None:
        if family.budgets[0] == "steps":
            steps = family.default_budget
        else:
            episodes = family.default_budget
    seeds = int(check_range("seeds", seeds, 1, None, integer=True))
    if grid is None:
        grid = {}
    if search is not None:
        search = int(check_range("search", search, 1, None, integer=True))
        configs = search_configs(grid, search, seed) if grid else [{}] * search
    else:
        configs = grid_configs(grid) if grid else [{}]
    clash = sorted(set(fixed) & {k for c in configs for k in c})
    if clash:
        raise QLearnError(f"hyperparameter '{clash[0]}' is both swept and fixed; give it in one place.")
    spec = {
        "format": SWEEP_FORMAT, "format_version": SWEEP_FORMAT_VERSION, "algo": algo,
        "env": _env_spec(env) if not isinstance(env, str) else {"name": env, "kwargs": {}},
        "steps": steps, "episodes": episodes, "seeds": seeds, "seed": int(seed), "metric": metric,
        "grid": grid, "search": search, "fixed": fixed, "configs": configs,
        "run_configs": promote_schedules(configs),
    }
    family.prepare_backend(seeds * len(configs))
    resolved = family.resolve_env(env)
    if backend == "ray":
        from qlearn.sweeps.tune import run_on_ray

        return run_on_ray(spec, resolved, address=address, progress=progress, **(ray_options or {}))
    runner = SweepRunner(spec, resolved)
    return runner.run(directory=Path(directory) if directory is not None else None,
                      checkpoint_every=checkpoint_every, progress=progress)


def resume_sweep(directory: Any, *, checkpoint_every: float = 60.0, progress=None) -> Sweep:
    """Continue the sweep saved in ``directory`` (see the module docstring)."""
    directory = Path(directory)
    path = directory / SWEEP_FILE
    try:
        spec = json.loads(path.read_text())
    except FileNotFoundError:
        raise QLearnError(f"'{directory}' holds no sweep (no {SWEEP_FILE}).") from None
    except (OSError, ValueError) as e:
        raise QLearnError(f"cannot read '{path}': {e}.") from None
    if spec.get("format") != SWEEP_FORMAT or spec.get("format_version") != SWEEP_FORMAT_VERSION:
        raise QLearnError(f"'{path}' is not a qlearn sweep of format version {SWEEP_FORMAT_VERSION}.")
    family = get_algo(spec["algo"]).family
    family.prepare_backend(spec["seeds"] * len(spec["configs"]))
    trainer_cls = family.trainer_cls()
    saved = spec.get("saved") or [False] * len(spec["configs"])
    trainers = [trainer_cls.restore(directory / "configs" / f"{i:03d}") if ok else None for i, ok in enumerate(saved)]
    if spec["env"] is not None:
        from qlearn.envs.registry import make

        env = family.resolve_env(spec["env"]["name"]) if not spec["env"].get("kwargs") else \
            make(spec["env"]["name"], **spec["env"]["kwargs"])
    elif trainers and trainers[0] is not None:
        env = trainers[0].env
    else:
        raise QLearnError(f"the sweep in '{directory}' was over an unnamed environment and saved no trainer to "
                          "rebuild it from.")
    if family.sweep_batching == "tabular" and any(t is None for t in trainers):
        trainers = None  # built afresh, with the same grouping
    runner = SweepRunner(spec, env, trainers)
    return runner.run(directory=directory, checkpoint_every=checkpoint_every, progress=progress)
