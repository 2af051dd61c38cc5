"""``python -m kkgym``: the ``kkgym`` command (:mod:`kkgym.cli`)."""

import sys

from kkgym.cli import main

sys.exit(main())
