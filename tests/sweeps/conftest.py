import pytest


@pytest.fixture
def fast_deep_compiles():
    """Tiny deep programs: their cost is compilation, so compile them without XLA's backend
    optimisations (as tests/deep/conftest.py)."""
    from qlearn.train.deep import trainer as deep

    saved = dict(deep.COMPILER_OPTIONS)
    deep.COMPILER_OPTIONS["xla_backend_optimization_level"] = 0
    yield
    deep.COMPILER_OPTIONS.clear()
    deep.COMPILER_OPTIONS.update(saved)
