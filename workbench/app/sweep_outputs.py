"""Writing a multirun's aggregate: ``sweep.csv``, ``sweep_runs.csv``, ``sweep.md`` and ``sweep.rrd``."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from workbench.core.files import UnsafePathError, check_output_path
from workbench.core.io import atomic_write
from workbench.experiment.sweep import DEFAULT_METRICS, aggregate, collect, to_csv, to_markdown
from workbench.tracking import write_sweep_recording


def write_sweep_outputs(
    root: str | Path, *, recording: bool = True, metrics: Sequence[str] = DEFAULT_METRICS
) -> dict[str, Path]:
    """Aggregate the multirun ``root`` and write its tables (and recording) into it; atomic writes."""
    root = Path(root)
    files = {"sweep.csv": root / "sweep.csv", "sweep.md": root / "sweep.md", "sweep_runs.csv": root / "sweep_runs.csv"}
    for p in [*files.values(), root / "sweep.rrd"]:  # before reading any job: no link, no FIFO, no directory
        try:
            check_output_path(p, f"sweep's {p.name}")
        except UnsafePathError as exc:
            why = str(exc).split(": ", 1)[-1]
            raise UnsafePathError(
                f"{p} is not a file ({why}); the sweep's {p.name} is written there: move it away"
            ) from None
    table = collect(root)
    rows = aggregate(table, metrics)
    atomic_write(files["sweep.csv"], to_csv(rows))
    atomic_write(files["sweep_runs.csv"], to_csv(table.long_format(metrics)))
    atomic_write(files["sweep.md"], to_markdown(table, rows))
    if recording:
        files["sweep.rrd"] = write_sweep_recording(table, root / "sweep.rrd")
    return files
