"""``python -m qlearn`` is the ``qlearn`` command."""

import sys

from qlearn.cli import main

sys.exit(main())
