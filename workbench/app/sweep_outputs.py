"""Writing a multirun's aggregate: ``sweep.csv``, ``sweep_runs.csv``, ``sweep.md`` and ``sweep.rrd``; the jobs
a sweep should have, as Hydra's sweeper expands its overrides (``range()``, ``choice()``, lists, globs)."""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from workbench.core.files import MAX_TEXT_BYTES, UnsafePathError, check_output_path, read_input_text
from workbench.core.io import atomic_write
from workbench.runs.sweep import (
    DEFAULT_METRICS,
    JOBS_FILE,
    SweepTable,
    aggregate,
    collect,
    override_dict,
    read_expected_jobs,
    to_csv,
    to_markdown,
)
from workbench.tracking import write_sweep_recording

#: the sweeper whose expansion :func:`planned_jobs` reproduces (Hydra's default, also under every launcher)
BASIC_SWEEPER = "hydra._internal.core_plugins.basic_sweeper.BasicSweeper"


def planned_jobs(task: Sequence[str], params: Mapping[str, Any] | None = None, loader: Any = None) -> list[list[str]]:
    """Every job's overrides, in job order, as Hydra's basic sweeper expands the command line's ``task``
    overrides and the config's ``hydra.sweeper.params`` (its own parser and cartesian product; ``loader``,
    Hydra's config loader, is needed for ``glob()`` over a config group only)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    args = [f"{k}={v}" for k, v in (params or {}).items()] + [str(o) for o in task]
    overrides = OverridesParser.create(config_loader=loader).parse_overrides(args)
    return [list(job) for batch in BasicSweeper.split_arguments(overrides, None) for job in batch]


def record_planned_jobs(root: Path, config: Any, loader: Any = None) -> list[list[str]] | None:
    """Write :data:`~workbench.runs.sweep.JOBS_FILE` for the sweep ``config`` (Hydra's composed
    multirun config) starts in ``root``; None (nothing written) for another sweeper than the basic one."""
    hydra_cfg = config.hydra
    if str(hydra_cfg.sweeper.get("_target_")) != BASIC_SWEEPER:
        return None
    params = dict(hydra_cfg.sweeper.get("params") or {})
    jobs = planned_jobs(list(hydra_cfg.overrides.task), params, loader)
    atomic_write(root / JOBS_FILE, json.dumps(jobs))
    return jobs


def _planned_from_multirun_yaml(root: Path) -> list[dict[str, str]] | None:
    """The jobs of a sweep that recorded none (an earlier version's): Hydra's expansion of the overrides
    in its ``multirun.yaml``; None when there is none or it cannot be expanded (another sweeper, a glob)."""
    path = root / "multirun.yaml"
    try:
        hydra_cfg = (yaml.safe_load(read_input_text(path, MAX_TEXT_BYTES, "multirun.yaml")) or {}).get("hydra") or {}
        sweeper = hydra_cfg.get("sweeper") or {}
        if sweeper.get("_target_", BASIC_SWEEPER) != BASIC_SWEEPER:
            return None
        task = (hydra_cfg.get("overrides") or {}).get("task") or []
        return [override_dict(job) for job in planned_jobs(task, sweeper.get("params"))]
    except Exception:  # no file, not YAML, an override Hydra cannot expand here: the jobs found are counted
        return None


def sweep_table(root: str | Path) -> SweepTable:
    """:func:`~workbench.runs.sweep.collect` of ``root`` with the jobs the sweep should have: its own
    record, else Hydra's expansion of its ``multirun.yaml``."""
    root = Path(root)
    planned = read_expected_jobs(root) if root.is_dir() else None
    if planned is None and root.is_dir():
        planned = _planned_from_multirun_yaml(root)
    return collect(root, planned)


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
    table = sweep_table(root)
    rows = aggregate(table, metrics)
    atomic_write(files["sweep.csv"], to_csv(rows))
    atomic_write(files["sweep_runs.csv"], to_csv(table.long_format(metrics)))
    atomic_write(files["sweep.md"], to_markdown(table, rows))
    if recording:
        files["sweep.rrd"] = write_sweep_recording(table, root / "sweep.rrd")
    return files
