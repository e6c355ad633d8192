"""How the drivers compile: ``jit`` with the run's XLA options, small program caches, and the
run-time hyperparameters that let one compiled program serve many configs.

Every family's drivers (deep: ``deep.driver``, the jitted one, and ``deep.host``, the Gymnasium
loop; the evaluators; ``DeepRun``; the marl trainer) import this module, and it imports none of them. :data:`COMPILER_OPTIONS` passes
XLA options to every deep program (the fast tests set ``{"xla_backend_optimization_level": 0}``:
tiny runs are dominated by compile time); it is one dict, also reachable as
``qlearn.train.deep.trainer.COMPILER_OPTIONS``.

Run-time hyperparameters. A Config may list in its ``run_time`` class attribute the float
fields its agent reads only as JAX values (DQN: the learning rate, γ, τ and the ε schedule's
numbers) — never in a Python ``if``, never as a shape. The drivers build the agent *inside* the
compiled program (``qlearn.train.deep.setup.agent_builder``) from a copy of the config whose
run-time fields are the program's inputs, one float32 per seed (:func:`run_time_values`), and key their program caches
by the rest (:func:`program_key`). So a second run that changes only those fields compiles
nothing, and the seeds of one program may each have their own values (a sweep's configs).
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Hashable
from dataclasses import fields
from typing import Any

import jax
import numpy as np

COMPILER_OPTIONS: dict = {}
CACHE_SIZE = 8  # compiled programs kept per cache (the oldest goes first)


def options_key() -> tuple:
    """The compiler options as part of a cache key."""
    return tuple(sorted((k, str(v)) for k, v in COMPILER_OPTIONS.items()))


def jit(fun, **kwargs):
    """``jax.jit`` with :data:`COMPILER_OPTIONS`."""
    return jax.jit(fun, compiler_options=dict(COMPILER_OPTIONS) or None, **kwargs)


def jit_once(fun, **kwargs):
    """``jax.jit`` for programs that run once per run (initialisation, key derivation): compiled
    without XLA's backend optimisations, which cost more compile time (≈ 0.4 s of 1 s for the DQN
    init here) than they could save in a single call."""
    return jax.jit(fun, compiler_options={**COMPILER_OPTIONS, "xla_backend_optimization_level": 0}, **kwargs)


def cached(cache: dict, key: Hashable | None, build: Callable[[], Any]) -> Any:
    """``cache[key]``, built on first use (``key`` None: built, not kept); at most
    :data:`CACHE_SIZE` entries."""
    if key is not None and key in cache:
        return cache[key]
    value = build()
    if key is not None:
        if len(cache) >= CACHE_SIZE:
            cache.pop(next(iter(cache)))
        cache[key] = value
    return value


# --- run-time hyperparameters (the module docstring) -------------------------------------------

def run_time_fields(config: Any) -> tuple[str, ...]:
    """The Config fields its agent reads as JAX values (see the module docstring)."""
    return tuple(getattr(type(config), "run_time", ()))


def program_key(algo: str, config: Any) -> tuple:
    """What a deep program depends on: the algorithm and every Config field but the run-time ones."""
    skip = set(run_time_fields(config))
    return (algo, type(config).__name__, tuple((f.name, getattr(config, f.name)) for f in fields(config)
                                              if f.name not in skip))


def run_time_values(config: Any, seeds: int) -> dict[str, np.ndarray]:
    """The run-time fields of ``config`` as the program's inputs: one float32 per seed."""
    return {name: np.full((seeds,), getattr(config, name), np.float32) for name in run_time_fields(config)}


def with_values(config: Any, values: dict[str, Any]) -> Any:
    """A copy of ``config`` whose run-time fields are ``values`` (JAX scalars inside a program).
    Not validated again: each value was validated as the field of the Config it came from."""
    out = copy.copy(config)
    for name, value in values.items():
        object.__setattr__(out, name, value)
    return out
