"""``python -m vehnav.cli ...``: the ``vehnav`` command (benchmarks/run_all.py runs the bench so)."""

import sys

from vehnav.cli import main

sys.exit(main())
