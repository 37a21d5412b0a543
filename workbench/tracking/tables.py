"""Markdown tables of the recordings: free-run errors in physical units beside RRSE (per run), and the
runs of a sweep with their swept values and ids."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from workbench.runs.baselines import NO_BETTER, set_ratio_text
from workbench.tracking import channels as C


def physical_rmse(report: Any, pipeline: str, set_name: str) -> float | None:
    """Free-run RMSE of ``pipeline`` on ``set_name`` in the output's unit: the summary's ``rmse_physical``
    when present, else the scaled RMSE (metrics on the max-abs scaled record) times the output's scale.
    None when the run has no such set; inf when it diverged."""
    entry = (((report.summary or {}).get("pipelines") or {}).get(pipeline) or {}).get("validation") or {}
    v = entry.get(set_name) or {}
    if v.get("rmse_physical") is not None:
        return float(v["rmse_physical"])
    run = report.runs.get(pipeline)
    sr = run.sets.get(set_name) if run is not None else None
    if sr is None or "rmse" not in sr.metrics:
        return None
    ds = report.data.validation[set_name]
    return float(sr.metrics["rmse"]) * C.scale(report.data, ds.output_name)


def _num(v: float | None, spec: str) -> str:
    if v is None:
        return "—"
    return "∞" if math.isinf(v) else format(v, spec)


def errors_markdown(report: Any) -> str:
    """Per validation set and pipeline: free-run RRSE, its ratio to the best linear baseline (the summary's
    ``ratio_to_linear``), free-run RMSE in the output's unit, one-step RRSE and where a free run diverged."""
    if report.data is None:
        return ""
    lines = [
        "## Free-run errors",
        "",
        "RRSE = ‖y − ŷ‖ / ‖y − ȳ‖ (dimensionless, 0 is perfect); × linear: the RRSE over the best linear baseline's "
        f"on that set (arx or oe; ≥ 1 for a model that is not one: {NO_BETTER}); RMSE in the output's physical unit.",
        "",
        "| set | pipeline | RRSE | × linear | RMSE | one-step RRSE | free run |",
        "|---|---|---|---|---|---|---|",
    ]
    entries = (report.summary or {}).get("pipelines") or {}
    for s, ds in report.data.validation.items():
        u = C.unit(ds, ds.output_name)
        for p, run in report.runs.items():
            sr = run.sets.get(s)
            if sr is None:
                lines.append(f"| {s} | {p} | — | — | — | — | {run.status} |")
                continue
            entry = entries.get(p) or {}
            ratio = set_ratio_text((entry.get("validation") or {}).get(s))
            if s in (entry.get("no_better_than_linear") or []):
                ratio += f" ({NO_BETTER})"
            sim = sr.simulation
            rmse = physical_rmse(report, p, s)
            free = f"diverged at sample {sim.diverged_at}" if sim.diverged else "bounded"
            rrse = None if sim.diverged else sr.metrics.get("rrse")
            lines.append(
                f"| {s} | {p} | {_num(rrse, '.4f')} | {ratio} | "
                f"{'—' if sim.diverged else _num(rmse, '.4g') + (f' {u}' if u and rmse is not None else '')} | "
                f"{_num(sr.metrics.get('one_step_rrse'), '.4f')} | {free} |"
            )
    return "\n".join(lines) + "\n"


def runs_markdown(rows: Sequence[Any], labels: dict[str, str]) -> str:
    """The runs of a sweep: job, the label the views use (swept values), status and run id."""
    lines = ["## Runs", "", "| job | swept values (label in the views) | status | run id |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r.job} | {labels.get(r.run_id, '—')} | {r.status} | `{r.run_id}` |")
    return "\n".join(lines) + "\n"
