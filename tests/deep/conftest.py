"""Fast deep tests run tiny programs whose cost is XLA compilation: compile them with the
backend optimisation level 0 (several times faster to compile). Slow learning tests keep the
default options, so their numbers are the ones users get."""

import pytest

from qlearn.train.deep import trainer as deep


@pytest.fixture(autouse=True)
def _fast_compiles(request):
    saved = dict(deep.COMPILER_OPTIONS)
    if request.node.get_closest_marker("slow") is None:
        deep.COMPILER_OPTIONS["xla_backend_optimization_level"] = 0
    yield
    deep.COMPILER_OPTIONS.clear()
    deep.COMPILER_OPTIONS.update(saved)
