"""Aggregate a multirun directory: ``python experiments/aggregate.py multirun/DATE/TIME [--no-recording]``.

Writes sweep.csv (mean ± std per pipeline per swept value), sweep_runs.csv (every job), sweep.md and
sweep.rrd into the directory; failed jobs appear as failures (``workbench.app.main``).
"""

import sys

from workbench.app.main import aggregate_main

if __name__ == "__main__":
    sys.exit(aggregate_main())
