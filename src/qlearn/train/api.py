"""The facade: ``qlearn.train``, ``qlearn.evaluate``, ``qlearn.load``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from qlearn.agents.registry import get_algo
from qlearn.errors import QLearnError


def train(
    env: Any,
    algo: str = "q-learning",
    *,
    steps: int | None = None,
    episodes: int | None = None,
    seeds: int = 1,
    seed: int = 0,
    callback=None,
    record_transitions: bool = False,
    **hyperparameters: Any,
):
    """Train ``algo`` on ``env`` and return a Run.

    ``env`` is a registered name (``"gridworld"``, ``"gymnasium:Taxi-v4"``, ``"CartPole-v1"``),
    an environment object or a :class:`~qlearn.TabularMDP`. Give one budget, ``steps`` or
    ``episodes`` (tabular default: 1,000 episodes). ``seeds`` independent runs train at once;
    ``seed`` makes the whole thing reproducible bit for bit. ``callback(trainer, metrics)`` runs
    on the host between jitted chunks; returning False stops early.
    """
    entry = get_algo(algo)
    if entry.kind == "deep":
        from qlearn.train.deep import train_deep

        if episodes is not None:
            raise QLearnError(f"algorithm '{algo}' takes a steps budget, not episodes.")
        if record_transitions:
            raise QLearnError(f"record_transitions is only available for tabular algorithms, not '{algo}'.")
        return train_deep(env, algo, steps=steps, seeds=seeds, seed=seed, callback=callback, **hyperparameters)
    from qlearn.train.tabular import TabularTrainer

    if steps is None and episodes is None:
        episodes = 1000
    trainer = TabularTrainer(env, algo, steps=steps, episodes=episodes, seeds=seeds, seed=seed,
                             record_transitions=record_transitions, **hyperparameters)
    return trainer.run(callback)


def load(directory):
    """Load a run saved by ``run.save(dir)`` (or a ``qlearn train`` output directory)."""
    from qlearn.io.checkpoint import load_checkpoint

    meta, arrays = load_checkpoint(Path(directory))
    kind = meta.get("kind")
    if kind == "tabular":
        from qlearn.train.tabular import TabularTrainer

        return TabularTrainer.from_checkpoint(meta, arrays).result()
    if kind == "deep":
        from qlearn.train.deep import load_deep

        return load_deep(directory)
    raise QLearnError(f"checkpoint in '{directory}' is of unknown kind {kind!r}.")


def evaluate(run, episodes: int | None = None, **kwargs):
    """Greedy-policy returns of a run: per seed (tabular), or (seeds, episodes) for deep runs."""
    if getattr(run, "kind", None) == "tabular":
        return run.evaluate(episodes, **kwargs)
    from qlearn.train.deep import evaluate_deep

    return evaluate_deep(run, episodes=20 if episodes is None else episodes, **kwargs)
