"""Aggregate a Hydra multirun directory into a comparison table.

A multirun writes one job directory per parameter combination
(``multirun/DATE/TIME/N/``) holding ``.hydra/overrides.yaml`` and, when the job
finished, ``summary.json``. :func:`collect` reads them all; a job without a
readable summary is a *failure* row (never a missing one). :func:`aggregate`
groups rows by the swept parameters other than the seed and reports, per
pipeline, mean ± std of each metric and the counts of diverged and failed runs, and beside them the share
of runs whose residuals pass each Billings–Voon correlation test (:func:`residual_pass_counts`).
"""

from __future__ import annotations

import csv
import io
import logging
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.core.files import MAX_TEXT_BYTES, read_input_text
from workbench.core.io import read_json
from workbench.runs.baselines import NO_BETTER, set_ratio_text
from workbench.runs.quality import EVALUATED
from workbench.runs.records import check_summary_document, override_dict

log = logging.getLogger("workbench.sweep")

SUMMARY = "summary.json"
#: ``ratio_to_linear``: the free-run RRSE over the best linear baseline's of the same run and set
#: (:mod:`workbench.runs.baselines`)
DEFAULT_METRICS = ("rrse", "nrmse", "one_step_rrse", "ratio_to_linear")
SEED_KEYS = ("seed",)


@dataclass(frozen=True)
class SweepRow:
    """One job of a multirun: its overrides and (when it finished) its summary."""

    job: str
    path: Path
    overrides: dict[str, str]
    status: str  # "ok" | "failed" | "missing"
    error: str | None
    summary: dict[str, Any] | None

    @property
    def run_id(self) -> str:
        """The run id of the job's summary, ``job<N>`` where the job has none (failed or missing)."""
        return (self.summary or {}).get("run_id") or f"job{self.job}"


@dataclass(frozen=True)
class SweepTable:
    """All jobs of a multirun directory, in job order."""

    root: Path
    rows: tuple[SweepRow, ...]
    swept: tuple[str, ...]  # override keys that take more than one value
    pipelines: tuple[str, ...]
    sets: tuple[str, ...]
    messages: tuple[str, ...] = field(default=())

    def long_format(self, metrics: Sequence[str] = DEFAULT_METRICS) -> list[dict[str, Any]]:
        """One record per (job, pipeline, validation set) with the swept values and metrics."""
        out = []
        for row in self.rows:
            base = {"job": row.job, "run_id": row.run_id, **{k: row.overrides.get(k) for k in self.swept}}
            pipes = (row.summary or {}).get("pipelines") or {}
            for p in self.pipelines:
                entry = pipes.get(p)
                status = row.status if entry is None else entry.get("status", "failed")
                error = row.error if entry is None else entry.get("error")
                for s in self.sets or ("",):  # no set evaluated by any job: one record per job and pipeline
                    v = ((entry or {}).get("validation") or {}).get(s) or {}
                    rec = {
                        **base,
                        "pipeline": p,
                        "set": s,
                        "status": status,
                        "error": error,
                        "diverged": v.get("diverged"),
                        "n_parameters": (entry or {}).get("n_parameters"),
                        "linear_baseline": v.get("linear_baseline"),
                        "no_better_than_linear": _no_better(entry, s, v),
                    }
                    for m in metrics:
                        rec[m] = v.get(m)
                    out.append(rec)
        return out


def _no_better(entry: Mapping[str, Any] | None, set_name: str, v: Mapping[str, Any]) -> bool | None:
    """Whether a model that is not a linear baseline was no better than it on ``set_name`` (None: a baseline, or
    no ratio)."""
    if not entry or entry.get("linear_baseline") is not False or not v.get("linear_label"):
        return None
    return set_name in (entry.get("no_better_than_linear") or [])


def _read_overrides(job: Path) -> dict[str, str]:
    path = job / ".hydra" / "overrides.yaml"
    if not path.exists():
        return {}
    try:
        text = read_input_text(path, MAX_TEXT_BYTES, "Hydra overrides record")
    except (OSError, ValueError) as exc:
        log.warning("%s: not read (%s)", path, exc)
        return {}
    return override_dict(ln.strip()[2:] for ln in text.splitlines() if ln.strip().startswith("- "))


#: a file the sweep writes into its directory before its jobs run: a random id each job records in its
#: summary (``sweep_id``), so that a job directory copied in from another sweep is not folded in
SWEEP_ID = ".wb-sweep-id"


#: a file the sweep writes into its directory before its jobs run: every job's overrides, in job order, as
#: Hydra's sweeper expands the sweep (``workbench.app.callbacks``): the jobs a sweep should have
JOBS_FILE = ".wb-sweep-jobs.json"
#: the most jobs a sweep's record may list (a larger record is refused, not read)
MAX_RECORDED_JOBS = 1_000_000


def read_expected_jobs(root: str | Path) -> list[dict[str, str]] | None:
    """Every job's overrides of the sweep in ``root`` (:data:`JOBS_FILE`), None where no sweep recorded
    them (a sweep of an earlier version, a directory made by hand) or the record is not a list of lists of
    strings."""
    path = Path(root) / JOBS_FILE
    try:
        if not path.is_file():
            return None
        jobs = read_json(path, 64 * MAX_RECORDED_JOBS)  # a regular file of bounded size, unique keys
    except (OSError, ValueError):
        return None
    if not isinstance(jobs, list) or not all(isinstance(j, list) and all(isinstance(o, str) for o in j) for j in jobs):
        return None
    return [override_dict(j) for j in jobs]


def read_sweep_id(root: str | Path) -> str | None:
    """The id of the sweep in ``root`` (None for a sweep written before ids, or no sweep)."""
    try:
        return read_input_text(Path(root) / SWEEP_ID, MAX_TEXT_BYTES, "sweep id").strip() or None
    except (OSError, ValueError):
        return None


def _job_dirs(root: Path) -> list[Path]:
    jobs = [p for p in root.iterdir() if p.is_dir() and p.name.isdigit()]
    return sorted(jobs, key=lambda p: int(p.name))


def collect(root: str | Path, expected: Sequence[Mapping[str, str]] | None = None) -> SweepTable:
    """Read every job directory under a multirun ``root``; unreadable summaries become failures.

    ``expected``: every job's overrides in job order (default: the sweep's own record,
    :func:`read_expected_jobs`); a job of it without a directory is a ``missing`` row with its overrides.
    Without either, only the job directories found are counted."""
    root = Path(root)
    if not root.is_dir():
        raise ValueError(f"multirun directory {str(root)!r} does not exist")
    jobs = _job_dirs(root)
    planned = list(expected) if expected is not None else read_expected_jobs(root)
    expected = None if planned is None else len(planned)
    sweep_id = read_sweep_id(root)
    if not jobs and not expected:
        raise ValueError(f"{str(root)!r} holds no job directories (0/, 1/, ...): is it a multirun directory?")
    rows, messages = [], []
    for job in jobs:
        ov = _read_overrides(job)
        path = job / SUMMARY
        if not path.exists():
            rows.append(SweepRow(job.name, job, ov, "missing", "no summary.json (job crashed or still running)", None))
            continue
        try:
            summary = read_json(path)  # a FIFO or a link to /dev/zero is refused, not read
            if not isinstance(summary, dict):
                raise ValueError(f"not a workbench summary (a JSON {type(summary).__name__}, not an object)")
            check_summary_document(summary, "summary.json")
        except (ValueError, OSError) as exc:
            rows.append(SweepRow(job.name, job, ov, "failed", f"unreadable summary.json: {exc}", None))
            continue
        if sweep_id is not None and summary.get("sweep_id") != sweep_id:
            why = (
                f"belongs to another sweep (sweep id {summary.get('sweep_id')!r}, this sweep's {sweep_id!r}): left out"
            )
            rows.append(SweepRow(job.name, job, ov, "failed", why, None))
            messages.append(f"job directory {job.name}/ {why}")
            continue
        status = "ok" if summary.get("status") == "ok" else "failed"
        err = summary.get("error") or (", ".join(summary.get("failed_pipelines") or []) or None)
        rows.append(SweepRow(job.name, job, ov, status, err, summary))
    if expected is not None and expected > len(jobs):
        messages.append(f"{expected - len(jobs)} job(s) of the sweep have no directory (launcher died?)")
        for n in range(expected):
            if not (root / str(n)).exists():
                ov = dict(planned[n])
                rows.append(SweepRow(str(n), root / str(n), ov, "missing", "job directory missing", None))
    keys: dict[str, set] = {}
    for r in rows:
        for k, v in r.overrides.items():
            keys.setdefault(k, set()).add(v)
    swept = tuple(sorted(k for k, v in keys.items() if len(v) > 1 or k in SEED_KEYS))
    pipes: list[str] = []
    sets: list[str] = []
    for r in rows:
        # a job that failed before its pipelines ran still names them in its recorded config
        configured = ((r.summary or {}).get("config") or {}).get("pipelines") or []
        for p in [*((r.summary or {}).get("pipelines") or {}), *(c for c in configured if isinstance(c, str))]:
            if p not in pipes:
                pipes.append(p)
        for p, entry in ((r.summary or {}).get("pipelines") or {}).items():
            for s in entry.get("validation") or {}:
                if s not in sets:
                    sets.append(s)
    rows.sort(key=lambda r: int(r.job) if r.job.isdigit() else 1 << 30)
    return SweepTable(root, tuple(rows), swept, tuple(pipes), tuple(sets), tuple(messages))


def _mean_std(values: Iterable[Any]) -> tuple[float | None, float | None, int]:
    v = np.array([x for x in values if isinstance(x, (int, float)) and x is not None and math.isfinite(x)], dtype=float)
    if v.size == 0:
        return None, None, 0
    return float(v.mean()), float(v.std(ddof=1)) if v.size > 1 else 0.0, int(v.size)


def median_worst(values: Iterable[Any], n_diverged: int) -> tuple[float | None, float | None]:
    """Median and worst (largest) of an error metric over the realizations, a diverged run counted as ``inf``.

    Parameters
    ----------
    values : iterable
        The metric of each bounded run (None or non-finite values are skipped).
    n_diverged : int
        Runs whose free run diverged: each counts as ``inf`` (so the worst is ``inf`` when any diverged, and
        the median is ``inf`` when half or more did).

    Returns
    -------
    (median, worst) : tuple of float or None
        None, None when there is no run at all.
    """
    v = [float(x) for x in values if isinstance(x, (int, float)) and x is not None and math.isfinite(x)]
    v += [math.inf] * n_diverged
    if not v:
        return None, None
    return float(np.median(v)), max(v)


def aggregate(table: SweepTable, metrics: Sequence[str] = DEFAULT_METRICS) -> list[dict[str, Any]]:
    """Mean ± std over seeds per (swept values except seed, pipeline, set), beside the median and the worst
    (:func:`median_worst`: a diverged run counts as ``inf``); failure and divergence counts."""
    group_keys = [k for k in table.swept if k not in SEED_KEYS]
    passes = residual_pass_counts(table)
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for rec in table.long_format(metrics):
        key = tuple(rec.get(k) for k in group_keys) + (rec["pipeline"], rec["set"])
        groups.setdefault(key, []).append(rec)
    out = []
    for key, recs in groups.items():
        ok = [r for r in recs if r["status"] in EVALUATED]  # poor models are results too
        row: dict[str, Any] = dict(zip(group_keys, key[:-2]))
        row.update(
            {
                "pipeline": key[-2],
                "set": key[-1],
                "runs": len(recs),
                "failed": len(recs) - len(ok),
                "poor": sum(1 for r in ok if r["status"] == "poor"),
                "diverged": sum(1 for r in ok if r.get("diverged")),
                "no_better_than_linear": sum(1 for r in ok if r.get("no_better_than_linear")),
                "compared_with_linear": sum(1 for r in ok if r.get("no_better_than_linear") is not None),
            }
        )
        for m in metrics:
            mean, std, n = _mean_std(r.get(m) for r in ok if not r.get("diverged"))
            row[f"{m}_mean"], row[f"{m}_std"], row[f"{m}_n"] = mean, std, n
            diverged = sum(1 for r in ok if r.get("diverged")) if m != "one_step_rrse" else 0
            row[f"{m}_median"], row[f"{m}_worst"] = median_worst(
                (r.get(m) for r in ok if not r.get("diverged")), diverged
            )
        params = _mean_std(r.get("n_parameters") for r in ok)
        row["n_parameters_mean"] = params[0]
        for predictor, fs in passes.get(key[:-1], {}).items():
            for f, (n_pass, n) in fs.items():
                row[f"residuals_{predictor}_{f}_pass_share"] = n_pass / n if n else None
        out.append(row)
    return out


#: the correlation functions in the order the field lists them (workbench.analysis.residuals.FUNCTIONS)
RESIDUAL_FUNCTIONS = ("xi_xi", "u_xi", "xi_xiu", "u2_xi", "u2_xi2")
RESIDUAL_SHORT = {"xi_xi": "ξξ", "u_xi": "uξ", "xi_xiu": "ξ(ξu)", "u2_xi": "(u²)'ξ", "u2_xi2": "(u²)'ξ²", "all": "all"}


def residual_pass_counts(table: SweepTable) -> dict[tuple, dict[str, dict[str, tuple[int, int]]]]:
    """Per (swept values except seed, pipeline): per one-step predictor, per correlation function and
    "all", (runs passing, runs where it applies) over the finished runs (docs/design.md, "Model validation")."""
    group_keys = [k for k in table.swept if k not in SEED_KEYS]
    out: dict[tuple, dict[str, dict[str, list[int]]]] = {}
    for row in table.rows:
        pipes = (row.summary or {}).get("pipelines") or {}
        for p, entry in pipes.items():
            key = tuple(row.overrides.get(k) for k in group_keys) + (p,)
            for a in entry.get("residual_tests") or []:
                counts = out.setdefault(key, {}).setdefault(a["predictor"], {})
                verdicts = {**(a.get("functions") or {}), "all": a.get("passed")}
                for f, v in verdicts.items():
                    c = counts.setdefault(f, [0, 0])
                    if v is not None:
                        c[0] += bool(v)
                        c[1] += 1
    return {k: {pr: {f: (c[0], c[1]) for f, c in fs.items()} for pr, fs in v.items()} for k, v in out.items()}


def _residual_cell(counts: Mapping[str, Mapping[str, tuple[int, int]]] | None) -> str:
    """E.g. ``NARX: ξξ 4/5 · uξ 5/5 · … · all 3/5`` (runs passing of runs tested), predictors joined by " / "."""
    if not counts:
        return "—"
    parts = []
    for predictor, fs in counts.items():
        cells = [
            f"{RESIDUAL_SHORT[f]} {fs[f][0]}/{fs[f][1]}" for f in (*RESIDUAL_FUNCTIONS, "all") if fs.get(f, (0, 0))[1]
        ]
        parts.append(f"{predictor}: " + " · ".join(cells))
    return " / ".join(parts)


def to_csv(rows: Sequence[Mapping[str, Any]]) -> str:
    """CSV text of ``rows`` (a header line, then one line per row; "" without rows): the columns are every
    key of any row, in first-seen order; a missing or None value is an empty cell."""
    if not rows:
        return ""
    cols = list(dict.fromkeys(k for r in rows for k in r))  # rows may differ (a network has other predictors)
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    return buf.getvalue()


def _pm(mean: float | None, std: float | None) -> str:
    return "—" if mean is None else f"{mean:.4f} ± {std:.4f}"


def to_markdown(
    table: SweepTable, rows: Sequence[Mapping[str, Any]], metric: str = "rrse", title: str | None = None
) -> str:
    """Per swept setting and pipeline: free-run ``metric`` mean ± std per set, divergences, failures
    (``title``: the heading, ``# Sweep <root>`` by default)."""
    group_keys = [k for k in table.swept if k not in SEED_KEYS]
    lines = [
        title or f"# Sweep {table.root}",
        "",
        f"{len(table.rows)} jobs; swept: {', '.join(table.swept) or 'nothing'}; "
        f"{sum(r.status != 'ok' for r in table.rows)} job(s) failed or missing.",
        "",
    ]
    lines += [f"> {m}" for m in table.messages]
    head = group_keys + ["pipeline"] + [f"{metric} {s}" for s in table.sets]
    head += ["params", "diverged", "poor", "failed", "correlation tests passed (runs)"]
    passes = residual_pass_counts(table)
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    index = {}
    for r in rows:
        index[tuple(r.get(k) for k in group_keys) + (r["pipeline"],)] = index.get(
            tuple(r.get(k) for k in group_keys) + (r["pipeline"],), []
        ) + [r]
    for key, recs in index.items():
        by_set = {r["set"]: r for r in recs}
        cells = [str(v) for v in key[:-1]] + [key[-1]]
        cells += [
            _pm(by_set[s].get(f"{metric}_mean"), by_set[s].get(f"{metric}_std")) if s in by_set else "—"
            for s in table.sets
        ]
        first = recs[0]
        npar = first.get("n_parameters_mean")
        cells += [
            "—" if npar is None else f"{npar:.1f}",
            f"{sum(r['diverged'] for r in recs)}/{sum(r['runs'] - r['failed'] for r in recs)}",
            f"{first['poor']}/{first['runs'] - first['failed']}",
            f"{first['failed']}/{first['runs']}",
            _residual_cell(passes.get(key)),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    lines += _median_worst_table(table, index, metric)
    lines += _linear_table(table, rows, index)
    bad = [r for r in table.rows if r.status != "ok"]
    if bad:
        lines += ["", "Failed or missing jobs:"]
        lines += [
            f"- job {r.job} ({', '.join(f'{k}={v}' for k, v in r.overrides.items())}): {r.status}: {r.error}"
            for r in bad
        ]
    return "\n".join(lines) + "\n"


def _table_start(caption: str, head: Sequence[str]) -> list[str]:
    """A secondary table of ``sweep.md``: a blank line, its caption, and the markdown head of columns ``head``."""
    return ["", caption, "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]


def _median_worst_table(table: SweepTable, index: Mapping[tuple, list[Mapping[str, Any]]], metric: str) -> list[str]:
    """Per swept setting and pipeline: ``metric`` as median / worst over the realizations per set (a diverged
    run counts as infinite: "∞")."""
    group_keys = [k for k in table.swept if k not in SEED_KEYS]
    head = group_keys + ["pipeline"] + [f"{metric} {s} median / worst" for s in table.sets]
    caption = f"Free-run {metric}, median / worst over the runs of each setting (a diverged run counts as ∞):"
    lines = _table_start(caption, head)
    for key, recs in index.items():
        by_set = {r["set"]: r for r in recs}
        cells = [str(v) for v in key[:-1]] + [key[-1]]
        cells += [_median_worst_cell(by_set.get(s), metric) for s in table.sets]
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _median_worst_cell(r: Mapping[str, Any] | None, metric: str) -> str:
    if r is None or r.get(f"{metric}_median") is None:
        return "—"
    return " / ".join("∞" if math.isinf(x) else f"{x:.4f}" for x in (r[f"{metric}_median"], r[f"{metric}_worst"]))


def _linear_table(
    table: SweepTable, rows: Sequence[Mapping[str, Any]], index: Mapping[tuple, list[Mapping[str, Any]]]
) -> list[str]:
    """Per swept setting and pipeline: the free-run RRSE over the best linear baseline's of the same run (mean ± std
    per set, bounded runs) and the runs in which a model that is not a baseline was no better than it."""
    if not any(r.get("ratio_to_linear_n") for r in rows):
        return []
    group_keys = [k for k in table.swept if k not in SEED_KEYS]
    head = group_keys + ["pipeline"] + [f"× linear {s}" for s in table.sets] + [f"{NO_BETTER} (runs)"]
    caption = (
        "Free-run RRSE as a ratio to the best linear baseline of the same run (the smaller of arx and oe; below 1 "
        "beats it), mean ± std over the bounded runs:"
    )
    lines = _table_start(caption, head)
    for key, recs in index.items():
        by_set = {r["set"]: r for r in recs}
        cells = [str(v) for v in key[:-1]] + [key[-1]]
        cells += [_ratio_cell(by_set.get(s)) for s in table.sets]
        worse, n = sum(r["no_better_than_linear"] for r in recs), sum(r["compared_with_linear"] for r in recs)
        cells.append(f"{worse}/{n} set-runs" if n else "— (baseline)")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


def _ratio_cell(r: Mapping[str, Any] | None) -> str:
    if r is None or r.get("ratio_to_linear_mean") is None:
        return "—"
    return f"{r['ratio_to_linear_mean']:.2f} ± {r['ratio_to_linear_std']:.2f}"


def job_line(summary: Mapping[str, Any]) -> str:
    """One line for a finished job of a sweep: its status and, per pipeline, the RRSE (free run) on the first
    validation set with its ratio to the best linear baseline, e.g. ``ok; random: classical rrse 0.0513 (0.14× OE), rbf
    failed``."""
    status = str(summary.get("status", "failed"))
    pipes = summary.get("pipelines") or {}
    parts, first = [], None
    for name, entry in pipes.items():
        entry = entry or {}
        if entry.get("status") != "ok":
            parts.append(f"{name} {entry.get('status', 'failed')}")
            continue
        val = entry.get("validation") or {}
        first = first or next(iter(val), None)
        rrse = (val.get(first) or {}).get("rrse") if first else None
        diverged = (val.get(first) or {}).get("diverged") if first else None
        shown = "diverged" if diverged else (f"rrse {rrse:.3g}" if isinstance(rrse, (int, float)) else "no rrse")
        ratio = set_ratio_text(val.get(first)) if first and not diverged else "—"
        shown += f" ({ratio})" if ratio != "—" else ""
        parts.append(f"{name} {shown}")
    head = status + (f" ({summary['error']})" if summary.get("error") else "")
    if not parts:
        return head
    return head + (f"; {first}: " if first else "; ") + ", ".join(parts)
