"""Aggregate a multirun directory: ``python experiments/aggregate.py multirun/DATE/TIME [--no-recording]``.

Writes sweep.csv (mean ± std per pipeline per swept value), sweep_runs.csv (every job), sweep.md and
sweep.rrd into the directory; failed jobs appear as failures (``workbench.app.main``).
"""

if __name__ == "__main__":
    # imported here: a worker process of ``pipeline_jobs`` (spawn) runs this file as its main module under another
    # name and needs none of the application; a Ctrl-C during the imports is one line and exit 130, a Python
    # without the workbench one line saying what to run (experiments/_launch.py)
    from _launch import launch

    launch("workbench.app.main", "aggregate_main")
