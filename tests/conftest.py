"""The whole session shares one JAX backend, so its layout is chosen here, before any test
starts it: one CPU device per core (what a process whose first run is a many-seed tabular run
gets), so the seed-sharding paths run in-process. Layouts chosen per run are tested in fresh
processes (tests/deep/test_backend.py)."""

import qlearn.backend

qlearn.backend.prepare_for_tabular()
