# ``cli``, the CLI run in-process, is in tests/conftest.py; compiled programs are shared through
# the persistent cache it sets.
