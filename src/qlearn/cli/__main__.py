"""``python -m qlearn.cli`` is the ``qlearn`` command (as is ``python -m qlearn``)."""

import sys

from qlearn.cli import main

sys.exit(main())
