"""Writing a run's outputs: ``models/``, ``recording.rrd``, ``summary.md`` and ``summary.json``.

Every file is written atomically (``workbench.core.io.atomic_write``); the recording is written through
``workbench.tracking``, which only receives the report.
"""
from __future__ import annotations

import json
import logging
import os
import tempfile
import time
from pathlib import Path
from typing import Mapping

from workbench.core.io import atomic_write, json_safe
from workbench.experiment import PipelineRun, Report
from workbench.tracking import TrackingOptions, write_recording

log = logging.getLogger("workbench.experiment")


def write_models(runs: Mapping[str, PipelineRun], out: Path) -> dict[str, str]:
    """``models/<pipeline>.json`` for every fitted model (plus the RBF's ``.pt`` state)."""
    files = {}
    for name, r in runs.items():
        if r.fitted is None:
            continue
        path = out / "models" / f"{name}.json"
        doc = r.fitted.to_dict()
        save = getattr(r.fitted, "save", None)
        if callable(save):  # models with tensors (RBF) write their own state next to the JSON
            with tempfile.TemporaryDirectory(dir=out) as tmp:
                written = save(Path(tmp) / name)
                for w in written:
                    w = Path(w)
                    dest = out / "models" / w.name
                    dest.parent.mkdir(parents=True, exist_ok=True)
                    os.replace(w, dest)
                    files[f"models/{w.name}"] = str(dest)
            continue
        atomic_write(path, json.dumps(doc, indent=2, default=json_safe))
        files[f"models/{name}.json"] = str(path)
    return files


def write_outputs(report: Report, out: Path, tracking: TrackingOptions) -> Report:
    """Write everything of ``report`` into ``out``; a recording failure is recorded in the summary."""
    out.mkdir(parents=True, exist_ok=True)
    report.output_dir = out
    summary = report.summary
    report.files.update(write_models(report.runs, out))
    summary["recording_seconds"] = None
    if tracking.enabled and report.data is not None:
        t0 = time.perf_counter()
        try:
            path = write_recording(report, out / tracking.recording, tracking)
            report.files["recording"] = str(path)
        except Exception as exc:  # noqa: BLE001 - a logging failure must not lose the results
            summary["recording_error"] = f"{type(exc).__name__}: {exc}"
            log.error("recording failed: %s", summary["recording_error"])
        summary["recording_seconds"] = time.perf_counter() - t0
    atomic_write(out / "summary.md", report.summary_markdown)
    atomic_write(out / "summary.json", json.dumps(summary, indent=2, sort_keys=False))
    report.files["summary.json"] = str(out / "summary.json")
    report.files["summary.md"] = str(out / "summary.md")
    return report
