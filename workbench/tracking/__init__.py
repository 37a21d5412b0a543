"""rerun recordings of runs and sweeps (the only package that imports rerun).

- :func:`write_recording` — ``recording.rrd`` of one run (``workbench.runs.Report``).
- :func:`write_sweep_recording` — ``sweep.rrd`` comparing the runs of a multirun
  (``workbench.app.sweep_outputs``).
- :func:`write_paper_recording` — the bounding structures of ``experiments/bounding_structure.py``.

Entity paths: :mod:`workbench.tracking.paths`; blueprints:
:mod:`workbench.tracking.blueprint`.
"""

from __future__ import annotations

from workbench.tracking.options import APPLICATION_ID, TrackingOptions
from workbench.tracking.paper import write_paper_recording
from workbench.tracking.recording import RecordingWriteError, write_recording
from workbench.tracking.sweep import write_sweep_recording

__all__ = [
    "APPLICATION_ID",
    "RecordingWriteError",
    "TrackingOptions",
    "write_paper_recording",
    "write_recording",
    "write_sweep_recording",
]
