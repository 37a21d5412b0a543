"""Reading a run's outputs back as a set: ``load_run(directory)`` (docs/design.md, "Outputs").

The application writes the set (``workbench.app.outputs``); reading it needs no Hydra, so it lives here and
``workbench.load_run`` is the library's entry point.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.core.io import read_json
from workbench.pipelines.base import Fitted
from workbench.pipelines.io import load_model
from workbench.runs.records import check_summary_document

#: the file names of a run's output set
SUMMARY_FILE, MODELS_DIR = "summary.json", "models"


@dataclass
class RunOutputs:
    """A run's outputs read back as a set: its summary and its fitted models by pipeline name."""

    path: Path
    summary: dict[str, Any]
    models: dict[str, Fitted] = field(default_factory=dict)


def _check_recorded_checksum(f: Path, doc: dict[str, Any], summary: Mapping[str, Any], spath: Path) -> None:
    """The model file's checksum must be the one the summary recorded for its pipeline."""
    recorded = summary.get("model_checksums")
    if not isinstance(recorded, dict):
        raise ValueError(
            f"{spath}: records no model checksums (written by an older version): cannot check {f}; "
            "re-create the run by re-running it"
        )
    if doc.get("checksum") != recorded.get(f.stem):
        raise ValueError(
            f"{f}: checksum {str(doc.get('checksum'))[:12]}... differs from the one {spath} records "
            f"({str(recorded.get(f.stem))[:12]}...): not the model this run wrote; re-create it by re-running the run"
        )


def load_run(directory: str | os.PathLike[str]) -> RunOutputs:
    """Read ``summary.json`` and every ``models/*.json`` of a run directory and check them as a set:
    each model records the summary's run id and data fingerprint and names its own pipeline; every
    pipeline that fitted has its model and no model belongs to a pipeline the summary lacks. ValueError
    naming the file otherwise. Model files of format version 1 are migrated with the summary's scales."""
    root = Path(directory)
    spath = root / SUMMARY_FILE
    summary = read_json(spath)
    check_summary_document(summary, str(spath))
    run_id = summary.get("run_id")
    fingerprint = (summary.get("data") or {}).get("fingerprint")
    inputs = (summary.get("data") or {}).get("inputs")
    pipelines = summary.get("pipelines") or {}
    out = RunOutputs(root, summary)
    mdir = root / MODELS_DIR
    files = sorted(mdir.iterdir()) if mdir.is_dir() else []
    for f in files:
        if f.suffix != ".json" or not f.is_file():
            raise ValueError(f"{f}: unexpected file in {mdir} (a model set holds <pipeline>.json files only)")
        doc = read_json(f)
        meta = doc.get("run") if isinstance(doc, dict) else None
        if not isinstance(meta, dict):
            raise ValueError(f"{f}: records no run id (written by another version, or not part of this run)")
        if f.stem not in pipelines:
            raise ValueError(f"{f}: stale model: pipeline {f.stem!r} is not in {spath} ({sorted(pipelines)})")
        for key, want in (("run_id", run_id), ("data_fingerprint", fingerprint), ("pipeline", f.stem)):
            if meta.get(key) != want:
                raise ValueError(
                    f"{f}: {key} {meta.get(key)!r} does not match {spath} ({want!r}): the model belongs to another run"
                )
        model = load_model(f, scales=summary.get("data"))
        if inputs is not None and list(model.input_names) != list(inputs):
            raise ValueError(f"{f}: model inputs {list(model.input_names)} differ from the run's data inputs {inputs}")
        _check_recorded_checksum(f, doc, summary, spath)
        out.models[f.stem] = model
    missing = [n for n, p in pipelines.items() if p.get("n_parameters") is not None and n not in out.models]
    if missing:
        raise ValueError(f"{mdir}: no model file for fitted pipeline(s) {missing} listed in {spath}")
    return out
