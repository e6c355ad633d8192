"""How the deep drivers compile: ``jit`` with the run's XLA options, and small program caches.

Both drivers (``deep_driver``, the jitted one, and ``host``, the Gymnasium loop), the evaluator
and ``DeepRun`` import this module, and it imports none of them. :data:`COMPILER_OPTIONS` passes
XLA options to every deep program (the fast tests set ``{"xla_backend_optimization_level": 0}``:
tiny runs are dominated by compile time); it is one dict, also reachable as
``qlearn.train.deep.COMPILER_OPTIONS``.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

import jax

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
