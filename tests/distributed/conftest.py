"""Distributed tests compile tiny programs: at XLA level 0, as the deep tests (the trainer
passes its options on to its Ray actors); the slow learning test keeps the defaults."""

import pytest

from qlearn.train.deep import trainer as deep


@pytest.fixture(autouse=True)
def _fast_compiles(request, monkeypatch):
    if request.node.get_closest_marker("slow") is None:
        monkeypatch.setitem(deep.COMPILER_OPTIONS, "xla_backend_optimization_level", 0)
