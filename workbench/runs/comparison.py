"""Any runs side by side (``runs compare``), as the sweep aggregation sees a multirun.

:func:`comparison_table` turns run directories from anywhere (different days, sweeps, single runs) into a
:class:`~workbench.runs.sweep.SweepTable` whose "swept" keys are the keys that tell the runs apart
(:func:`~workbench.runs.runquery.varying_keys`: what their command lines set, not the keys that only
follow those, such as ``catalog.rbf.seed: ${seed}``), so that ``aggregate``, ``to_markdown`` and the sweep recording (``tracking.sweep``) compare them
exactly as they compare the jobs of one sweep. Runs whose configs do not tell them apart (the same config
on two commits, say) get their index ``ref`` as an extra column so that each stays a row of its own.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

from workbench.runs.records import read_summary, run_record
from workbench.runs.runquery import run_value, text_of, varying_keys
from workbench.runs.sweep import SweepRow, SweepTable

RUN_KEY = "run"


def _row(i: int, run: Mapping[str, Any], overrides: dict[str, str]) -> SweepRow:
    path = Path(run["path"])
    try:
        summary = read_summary(path)
    except ValueError as exc:
        return SweepRow(str(i), path, overrides, "missing", str(exc), None)
    status = "ok" if summary.get("status") == "ok" else "failed"
    error = summary.get("error") or (", ".join(summary.get("failed_pipelines") or []) or None)
    return SweepRow(str(i), path, overrides, status, error, summary)


def comparison_table(runs: Sequence[Mapping[str, Any]]) -> SweepTable:
    """The runs (index rows: ``path``, ``config``, ``ref``, ``choices``, ``overrides``, ``derived``) as a
    SweepTable, in the order given; each row's overrides are its values of the keys that tell the runs apart
    (:func:`~workbench.runs.runquery.varying_keys`; command-line spelling: ``data.output_noise=0.05``)."""
    if len(runs) < 2:
        raise ValueError(f"compare needs at least two runs, got {len(runs)}")
    keys = varying_keys(runs)
    overrides = [{k: text_of(run_value(r, k)) for k in keys} for r in runs]
    if len({tuple(o.items()) for o in overrides}) < len(runs):  # some runs are not told apart by config
        keys = [*keys, RUN_KEY]
        for o, r in zip(overrides, runs):
            o[RUN_KEY] = r["ref"]
    rows = tuple(_row(i, r, o) for i, (r, o) in enumerate(zip(runs, overrides)))
    pipes: list[str] = []
    sets: list[str] = []
    for r in rows:
        for p, entry in ((r.summary or {}).get("pipelines") or {}).items():
            pipes += [p] if p not in pipes else []
            sets += [s for s in (entry or {}).get("validation") or {} if s not in sets]
    messages = tuple(f"run {r.job}: {r.error}" for r in rows if r.status == "missing")
    root = Path(_common_root([r.path for r in rows]))
    return SweepTable(root, rows, tuple(sorted(keys)), tuple(pipes), tuple(sets), messages)


def record_rows(directories: Sequence[str | Path]) -> list[dict[str, Any]]:
    """Run directories as the rows :func:`comparison_table` takes, read from their files (no index needed)."""
    return [vars(run_record(d)) for d in directories]


def _common_root(paths: Sequence[Path]) -> str:
    parts = [p.resolve().parts for p in paths]
    common = []
    for level in zip(*parts):
        if len(set(level)) > 1:
            break
        common.append(level[0])
    return str(Path(*common)) if common else "/"


def runs_markdown(runs: Sequence[Mapping[str, Any]], table: SweepTable) -> str:
    """Which run is which in a comparison: position, ref, time, commit, its differing values, directory."""
    lines = [
        "## Runs compared",
        "",
        "| # | ref | time | commit | values | directory |",
        "|---|---|---|---|---|---|",
    ]
    for r, row in zip(runs, table.rows):
        commit = (r.get("git_commit") or "—")[:10] + ("+dirty" if r.get("dirty") else "")
        vals = ", ".join(f"{k}={v}" for k, v in row.overrides.items()) or "—"
        lines.append(f"| {row.job} | `{r['ref']}` | {r.get('time')} | `{commit}` | {vals} | {r['path']} |")
    return "\n".join(lines) + "\n"
