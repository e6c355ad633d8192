"""Algorithms by name.

Each algorithm registers a frozen ``Config`` dataclass (its hyperparameters, each field with a
``metadata={"help": ...}`` sentence and a default, validated in ``__post_init__``), a one-line
description and its kind: ``"tabular"`` (trained by ``qlearn.train.tabular``) or ``"deep"``
(trained by ``qlearn.train.deep``). The CLI generates its flags from these Configs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from qlearn.errors import unknown_name


@dataclass(frozen=True)
class AlgoEntry:
    name: str
    config_cls: type
    description: str
    kind: str  # "tabular" or "deep"


_ALGOS: dict[str, AlgoEntry] = {}


def register_algo(name: str, config_cls: type, description: str, kind: str) -> None:
    _ALGOS[name] = AlgoEntry(name, config_cls, description, kind)


def _load_builtins() -> None:
    import qlearn.agents.tabular  # noqa: F401

    try:
        import qlearn.agents.deep  # noqa: F401
    except ImportError:  # the deep package may be absent in a partial checkout
        pass


def list_algos() -> list[AlgoEntry]:
    _load_builtins()
    return sorted(_ALGOS.values(), key=lambda e: (e.kind != "tabular", e.name))


def get_algo(name: Any) -> AlgoEntry:
    _load_builtins()
    entry = _ALGOS.get(name) if isinstance(name, str) else None
    if entry is None:
        raise unknown_name("algorithm", name, _ALGOS)
    return entry
