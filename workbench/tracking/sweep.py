"""The sweep comparison recording: ``write_sweep_recording(table, path) -> Path``.

(Longer than most modules: it reads the jobs' own recordings back and lays out metrics, loops and errors
of every run; the shared pieces live in ``style``, ``frame``, ``ranges`` and ``tables``.)

One recording in which the runs of a multirun are compared:

- ``/metrics/<metric>/<set>/<pipeline>/{runs,mean}``: each job's metric (from its
  ``summary.json``, via ``table.long_format()``) against the swept parameter, one
  point per job, and the mean over seeds per setting as a line;
- ``/runs/<run id>/loops/<set>/<plane>/<pipeline>`` (and ``measured``; the set's
  first loop plane, F–x for the damper) and ``/runs/<run id>/pipelines/<pipeline>/<set>/error``:
  every run's loops and errors, read back from the job's own ``recording.rrd`` with
  :class:`rerun.chunk.RrdReader` and re-logged with a colour per run, labelled by
  its swept values (the run id is in the entity path and the summary's run table),
  so they overlay in one view. A diverged run's error stops at its divergence sample
  (``diverged_at`` of the job's summary) and is marked there; each view's y range
  comes from the bounded runs.

Reading the job recordings back (rather than re-simulating from ``models/*.json``)
costs no model code, needs nothing but the files the jobs wrote, and shows exactly
what each run's own recording shows. A job without a recording (failed, tracking
off) contributes its metrics row only; the summary document lists it.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
from rerun.chunk import RrdReader

from workbench.runs.quality import EVALUATED
from workbench.runs.sweep import SEED_KEYS, aggregate, to_markdown
from workbench.tracking import blueprint as bp
from workbench.tracking import paths as P
from workbench.tracking import ranges as R
from workbench.tracking.frame import frame_layout, log_legend
from workbench.tracking.options import APPLICATION_ID
from workbench.tracking.recording import save_atomically
from workbench.tracking.style import CLUSTER_PALETTE, MEASURED_COLOR, _rgba, log_marker, pipeline_colors, viewer_safe
from workbench.tracking.tables import runs_markdown

SWEEP_METRICS = ("rrse", "one_step_rrse")
RECORDING = "recording.rrd"


# -- reading a job's recording back ------------------------------------------------


def _last(rb: Any, column: str) -> Any:
    """The last non-null value of a record-batch column (static chunks may hold several components)."""
    return next(v for v in reversed(rb.column(column).to_pylist()) if v is not None)


class JobRecording:
    """The loops and errors of one job's ``recording.rrd`` (static strips, sample-indexed errors), the
    loop planes per set in the order the job logged them, and the output's unit label per set."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.strips: dict[str, list[np.ndarray]] = {}
        self.series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.transforms: dict[str, list[float]] = {}
        self.frame_chunks: list[Any] = []
        self.planes: dict[str, list[str]] = {}
        self.output_names: dict[str, str] = {}
        store = RrdReader(self.path).store()
        order: dict[tuple[str, str], int] = {}
        for chunk in store.stream().filter(content=["/loops/**", "/pipelines/**"]):
            ent = chunk.entity_path
            rb = chunk.to_record_batch()
            names = rb.schema.names
            parts = ent.strip("/").split("/")
            if "LineStrips2D:strips" in names and len(parts) == 4 and parts[-1] not in (P.AXES, P.LEGEND):
                strips = rb.column("LineStrips2D:strips").to_pylist()[-1]
                if strips:  # a model's loop cut at the frame's box is several strips
                    self.strips[ent] = [np.asarray(st, dtype=np.float32) for st in strips]
            elif "Scalars:scalars" in names and ent.endswith("/error") and P.SAMPLE in names:
                k = np.asarray(rb.column(P.SAMPLE).to_numpy(), dtype=np.int64)
                v = np.array([x[0] if x else np.nan for x in rb.column("Scalars:scalars").to_pylist()], dtype=float)
                prev = self.series.get(ent)
                if prev is not None:
                    k, v = np.concatenate([prev[0], k]), np.concatenate([prev[1], v])
                self.series[ent] = (k, v)
            elif "Transform3D:scale" in names:
                self.transforms[ent] = list(_last(rb, "Transform3D:scale")[0])
                if parts[0] == "loops" and len(parts) == 3:
                    self.planes.setdefault(parts[1], []).append(parts[2])
            if P.LOOP_INDEX in names and parts[0] == "loops" and len(parts) == 3:
                order[(parts[1], parts[2])] = int(_last(rb, P.LOOP_INDEX)[0])
            if len(parts) >= 4 and parts[0] == "loops" and parts[3] == P.AXES:
                self.frame_chunks.append(chunk)
        for chunk in store.stream().filter(content="/data/**", is_static=True):
            rb = chunk.to_record_batch()
            if chunk.entity_path.endswith("/output") and "SeriesLines:names" in rb.schema.names:
                self.output_names[chunk.entity_path.strip("/").split("/")[1]] = rb.column(
                    "SeriesLines:names"
                ).to_pylist()[-1][0]
        for ent, (k, v) in list(self.series.items()):
            o = np.argsort(k, kind="stable")
            self.series[ent] = (k[o], v[o])
        for s, planes in self.planes.items():  # the data's loop-pair order (chunks come in any order)
            planes.sort(key=lambda pl: (order.get((s, pl), 1 << 30), pl))

    def loop(self, set_name: str, plane: str, who: str) -> list[np.ndarray] | None:
        """The strips of one loop (None: not in the job's recording)."""
        return self.strips.get(P.loop(set_name, plane, who))

    def error(self, pipeline: str, set_name: str) -> tuple[np.ndarray, np.ndarray] | None:
        """The (sample indices, error) series of one pipeline's simulation error on ``set_name`` (None: not
        in the job's recording).
        """
        return self.series.get(P.error(pipeline, set_name))

    def unit(self, set_name: str) -> str:
        """``" [N]"`` from the measured output's legend name ``"measured F [N]"`` ("" when unknown)."""
        name = self.output_names.get(rr.escape_entity_path_part(set_name), self.output_names.get(set_name, ""))
        i = name.rfind(" [")
        return name[i:] if i >= 0 and name.endswith("]") else ""


# -- the swept parameter as a timeline ---------------------------------------------


def _as_float(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def x_axis(table: Any) -> tuple[str, str, dict[str, int]]:
    """(timeline name, label, job -> integer position) for the first swept key that is not the seed.

    A positive parameter spanning two decades or more is placed at round(100·log10(value)) (the label
    says ``log10(key) ×100``); other integer values are used as they are; decimals are multiplied by
    the smallest power of ten that makes them integers and spreads them over at least 10 steps; anything
    else becomes the index of the sorted distinct values. Without a swept key: the job number. The
    viewer's timelines hold integers only (it draws them as ``#0…#200``), so where the values are scaled the
    timeline's name (the metrics tab's title) states the factor, ``data.output_noise ×1000``, and the label,
    which every metric view's title carries, an example: ``#200=0.2`` (short: four views share a row).
    """

    keys = [k for k in table.swept if k not in SEED_KEYS]
    if not keys:
        return P.JOB, "job", {r.job: int(r.job) if r.job.isdigit() else i for i, r in enumerate(table.rows)}
    key = keys[0]
    raw = {r.job: r.overrides.get(key) for r in table.rows}
    nums = {j: _as_float(v) for j, v in raw.items()}
    if all(v is not None for v in nums.values()):
        example = max(nums.values(), key=abs)
        if R.spans_decades(nums.values()):
            name = f"log10({key}) ×100"
            return (
                name,
                f"#{round(100 * math.log10(example))}={example:g}",
                {j: int(round(100 * math.log10(v))) for j, v in nums.items()},
            )
        for d in range(0, 7):
            f = 10**d
            ints = [round(v * f) for v in nums.values()]
            exact = all(abs(v * f - round(v * f)) < 1e-9 for v in nums.values())
            if exact and (
                max(ints) - min(ints) >= 10 or d == 6 or (d == 0 and all(float(v).is_integer() for v in nums.values()))
            ):
                name = key if d == 0 else f"{key} ×{f}"
                text = name if d == 0 else f"#{round(example * f)}={example:g}"
                return name, text, {j: int(round(v * f)) for j, v in nums.items()}
    distinct = sorted({str(v) for v in raw.values()})
    name = f"{key} (index)"
    return (
        name,
        f"{key} ({', '.join(f'{i}: {v}' for i, v in enumerate(distinct))})",
        {j: distinct.index(str(v)) for j, v in raw.items()},
    )


def run_label(row: Any, swept: Sequence[str]) -> str:
    """What tells a run apart: its swept values (``output_noise=0.05, seed=1``); ``job N`` when nothing
    is swept. The run id is not in it (it is in the entity path and the summary's run table)."""
    vals = ", ".join(f"{k.split('.')[-1]}={row.overrides.get(k)}" for k in swept if k in row.overrides)
    return vals or f"job {row.job}"


def _diverged_at(row: Any, pipeline: str, set_name: str) -> int | None:
    v = ((((row.summary or {}).get("pipelines") or {}).get(pipeline) or {}).get("validation") or {}).get(set_name) or {}
    return int(v["diverged_at"]) if v.get("diverged") and v.get("diverged_at") is not None else None


# -- logging -----------------------------------------------------------------------


def metric_values(table: Any, metrics: Sequence[str], xs: Mapping[str, int]) -> dict[tuple[str, str, str], dict]:
    """Per (metric, set, pipeline): ``points`` [(x, job, value)] of the bounded runs and ``diverged``
    [(x, job)]."""
    out: dict[tuple[str, str, str], dict] = {}
    for r in table.long_format(metrics):
        if r["status"] not in EVALUATED:  # poor models are results: plotted like the others
            continue
        for m in metrics:
            d = out.setdefault((m, r["set"], r["pipeline"]), {"points": [], "diverged": []})
            job = int(r["job"]) if str(r["job"]).isdigit() else 0
            if r.get("diverged"):
                d["diverged"].append((xs[r["job"]], job))
            elif r.get(m) is not None and math.isfinite(float(r[m])):
                d["points"].append((xs[r["job"]], job, float(r[m])))
    for d in out.values():
        d["points"].sort()
        d["diverged"].sort()
    return out


def metric_scales(values: Mapping[tuple[str, str, str], dict], metrics: Sequence[str]) -> dict[str, bool]:
    """Per metric: log10 display when its bounded values span 1.5 decades or more (over every set)."""
    return {
        m: R.spans_decades([p[2] for (mm, _, _), d in values.items() if mm == m for p in d["points"]], 1.5)
        for m in metrics
    }


def log_metrics(
    rec: rr.RecordingStream,
    table: Any,
    metrics: Sequence[str],
    timeline: str,
    xs: Mapping[str, int],
    colors: Mapping[str, Sequence[int]],
    values: Mapping[tuple[str, str, str], dict],
    logs: Mapping[str, bool],
    ranges: Mapping[str, tuple[float, float]],
) -> dict[str, int]:
    """Each job's metric against the swept parameter (points), the mean over seeds (a line, only where a
    setting has several runs), diverged runs as crosses at the top of the axis. Returns the number of
    legend entries per ``"<metric>/<set>"``."""
    rows: dict[str, int] = {}
    for m in metrics:
        tf = (lambda v: np.log10(v)) if logs[m] else (lambda v: v)
        for s in table.sets:
            n = 0
            for p in table.pipelines:
                d = values.get((m, s, p))
                if d is None:
                    continue
                if d["points"]:
                    n += _log_metric_runs(rec, timeline, (m, s, p), d["points"], colors[p], tf)
                if d["diverged"]:
                    top = ranges[f"{m}/{s}"][1]
                    n += _log_metric_diverged(
                        rec, timeline, P.metric(m, s, p, P.DIVERGED), d["diverged"], colors[p], p, top
                    )
            rows[f"{m}/{s}"] = n
    return rows


def _log_metric_runs(
    rec: rr.RecordingStream, timeline: str, key: tuple[str, str, str], pts: Sequence[tuple], c: Sequence[int], tf: Any
) -> int:
    """Each run's value of ``key`` = (metric, set, pipeline) as a point (``pts``: (x, job, value)) and the mean
    per x as a line; returns the legend entries logged (2)."""
    p = key[2]
    path, mean_path = P.metric(*key, "runs"), P.metric(*key, "mean")
    several = len({t[0] for t in pts}) < len(pts)
    x = np.array([t[0] for t in pts], dtype=np.int64)
    rec.log(
        path,
        rr.SeriesPoints(colors=[_rgba(c)], names=[f"{p}: each run" if several else p], marker_sizes=[4.0]),
        static=True,
    )
    # also on `sample` (the x value), so the view shows without switching timelines
    rec.send_columns(
        path,
        indexes=[
            rr.TimeColumn(timeline, sequence=x),
            rr.TimeColumn(P.SAMPLE, sequence=x),
            rr.TimeColumn(P.JOB, sequence=np.array([t[1] for t in pts], np.int64)),
        ],
        columns=rr.Scalars.columns(scalars=tf(np.array([t[2] for t in pts]))),
    )
    ux = np.unique(x)
    mean = np.array([np.mean([t[2] for t in pts if t[0] == u]) for u in ux])
    rec.log(
        mean_path,
        rr.SeriesLines(
            colors=[_rgba(c)], names=[f"{p}: mean over seeds"] if several else [p], widths=[2.0 if several else 1.2]
        ),
        static=True,
    )
    rec.send_columns(
        mean_path,
        indexes=[rr.TimeColumn(timeline, sequence=ux), rr.TimeColumn(P.SAMPLE, sequence=ux)],
        columns=rr.Scalars.columns(scalars=tf(mean)),
    )
    return 2


def _log_metric_diverged(
    rec: rr.RecordingStream, timeline: str, path: str, diverged: Sequence[tuple], c: Sequence[int], p: str, top: float
) -> int:
    """Diverged runs as crosses at the top ``top`` of the axis; returns the legend entries logged (1)."""
    dx = np.array(sorted({t[0] for t in diverged}), dtype=np.int64)
    rec.log(
        path,
        rr.SeriesPoints(
            colors=[_rgba(c)],
            names=[f"{p}: diverged ({len(diverged)} run{'s' if len(diverged) > 1 else ''})"],
            markers=["cross"],
            marker_sizes=[9.0],
        ),
        static=True,
    )
    rec.send_columns(
        path,
        indexes=[rr.TimeColumn(timeline, sequence=dx), rr.TimeColumn(P.SAMPLE, sequence=dx)],
        columns=rr.Scalars.columns(scalars=np.full(dx.size, top)),
    )
    return 1


def metric_ranges(
    table: Any, metrics: Sequence[str], values: Mapping[tuple[str, str, str], dict], logs: Mapping[str, bool]
) -> dict[str, tuple[float, float]]:
    """Fixed y range per ``"<metric>/<set>"`` from the bounded runs (log10 where ``logs`` says)."""
    out = {}
    for m in metrics:
        for s in table.sets:
            v = np.array([t[2] for p in table.pipelines for t in (values.get((m, s, p)) or {"points": []})["points"]])
            if logs[m]:
                v = np.log10(v[v > 0])
            lo, hi = R.data_range([v], pad=0.08, fallback=(0.0, 1.0))
            if not logs[m] and v.size and 0.0 <= float(v.min()) < 0.5 * float(v.max()):
                lo = 0.0  # a non-negative error that varies a lot: from 0
            out[f"{m}/{s}"] = (lo, hi)
    return out


def error_ranges(table: Any, jobs: Mapping[str, JobRecording]) -> dict[str, tuple[float, float]]:
    """Fixed y range per ``"error/<set>/<pipeline>"`` from the bounded runs' errors (all runs'
    values before their divergence when none stayed bounded)."""
    out = {}
    for s in table.sets:
        for p in table.pipelines:
            bounded, before = [], []
            for row in table.rows:
                jr = jobs.get(row.job)
                e = jr.error(p, s) if jr is not None else None
                if e is None:
                    continue
                k = _diverged_at(row, p, s)
                (before if k is not None else bounded).append(R.until_divergence(e[1], k))
            if not bounded and before:  # every run diverged: the middle 90 % of what they did before
                v = np.concatenate(before)
                v = v[np.isfinite(v)]
                bounded = [np.percentile(v, [5, 95])] if v.size else []
            out[f"error/{s}/{p}"] = R.data_range(bounded)
    return out


def log_runs(
    rec: rr.RecordingStream,
    table: Any,
    jobs: Mapping[str, JobRecording],
    labels: Mapping[str, str],
    run_colors: Mapping[str, Sequence[int]],
    planes: Mapping[str, str],
    ranges: Mapping[str, tuple[float, float]],
) -> tuple[dict[str, tuple[str, ...]], dict[Any, Any]]:
    """Every run's loops (in the set's first plane) and free-run errors, each diverged run's error up to
    its divergence sample with a cross there. Returns (``"<set>/<pipeline>"`` -> diverged run ids,
    (set, pipeline) -> frame of the loop view)."""
    frame_done: set[str] = set()
    diverged: dict[str, list[str]] = {}
    for row in table.rows:
        jr = jobs.get(row.job)
        if jr is None:
            continue
        rid, c = row.run_id, run_colors[row.run_id]
        for s in table.sets:
            plane = planes.get(s)
            root_src = P.loop_plane(s, plane) if plane else None
            if plane and s not in frame_done and root_src in jr.transforms:
                # the first run's display frame (scale, axes) for every run's loops of this set
                rec.log(root_src, rr.Transform3D(scale=jr.transforms[root_src]), static=True)
                rr.send_chunks(
                    [ch for ch in jr.frame_chunks if ch.entity_path.startswith(root_src + "/")], recording=rec
                )
                frame_done.add(s)
            if plane and root_src in jr.transforms:
                _log_run_loops(rec, table, jr, rid, c, s, plane)
            for p in table.pipelines:
                if _log_run_error(rec, row, jr, labels[rid], c, s, p, ranges):
                    diverged.setdefault(f"{s}/{p}", []).append(rid)
    frames = _log_loop_legends(rec, table, jobs, labels, run_colors, planes, frame_done)
    return {k: tuple(v) for k, v in diverged.items()}, frames


def _log_run_loops(
    rec: rr.RecordingStream, table: Any, jr: JobRecording, rid: str, color: Sequence[int], s: str, plane: str
) -> None:
    """Run ``rid``'s loops of set ``s`` (measured and every pipeline) in the set's first ``plane``."""
    root_src = P.loop_plane(s, plane)
    rec.log(f"{P.run_root(rid)}{root_src}", rr.Transform3D(scale=jr.transforms[root_src]), static=True)
    for who in (P.MEASURED, *table.pipelines):
        strips = jr.loop(s, plane, who)
        if not strips:
            continue
        rec.log(
            P.run_loop(rid, s, plane, who),
            rr.LineStrips2D(
                strips,
                colors=[_rgba(MEASURED_COLOR if who == P.MEASURED else color)] * len(strips),
                radii=[0.006 / abs(jr.transforms[root_src][1])] * len(strips),
                draw_order=1.0 if who == P.MEASURED else 2.0,
            ),
            static=True,
        )


def _log_run_error(
    rec: rr.RecordingStream,
    row: Any,
    jr: JobRecording,
    label: str,
    color: Sequence[int],
    s: str,
    p: str,
    ranges: Mapping[str, tuple[float, float]],
) -> bool:
    """One run's free-run error of pipeline ``p`` on set ``s``, up to its divergence sample with a cross there;
    True when the run diverged."""
    e = jr.error(p, s)
    if e is None:
        return False
    k_div = _diverged_at(row, p, s)
    keep = e[0] < k_div if k_div is not None else np.ones(e[0].size, bool)
    k, v = e[0][keep], e[1][keep]
    path = P.run_error(row.run_id, s, p)
    rec.log(
        path,
        rr.SeriesLines(
            colors=[_rgba(color)],
            names=[f"{label} · {p}"],
            widths=[1.2],
            aggregation_policy=rr.components.AggregationPolicy.MinMax,
        ),
        static=True,
    )
    if k.size:
        rec.send_columns(path, indexes=[rr.TimeColumn(P.SAMPLE, sequence=k)], columns=rr.Scalars.columns(scalars=v))
    if k_div is None:
        return False
    lo, hi = ranges[f"error/{s}/{p}"]
    log_marker(
        rec,
        P.diverged(path),
        k_div,
        R.marker_value(R.last_finite(v), lo, hi),
        f"{label} · {p}: diverged at {k_div}",
        color,
    )
    return True


def _log_loop_legends(
    rec: rr.RecordingStream,
    table: Any,
    jobs: Mapping[str, JobRecording],
    labels: Mapping[str, str],
    run_colors: Mapping[str, Sequence[int]],
    planes: Mapping[str, str],
    frame_sets: Iterable[str],
) -> dict[Any, Any]:
    """Per set and pipeline a legend of the runs in the loop frame (display coordinates through the frame's
    transform); returns (set, pipeline) -> frame layout."""
    frames = {}
    for s in sorted(frame_sets):
        root = P.loop_plane(s, planes[s])
        sc = next(jobs[r.job].transforms[root] for r in table.rows if r.job in jobs and root in jobs[r.job].transforms)
        sx, sy = 1.0 / sc[0], -1.0 / sc[1]
        for p in table.pipelines:
            items = loop_legend(table, jobs, labels, run_colors, s, p)
            fr = frame_layout([n for n, _ in items])
            log_legend(rec, P.loop_legend(s, planes[s], p), fr, sx, sy, items)
            frames[(s, p)] = fr
    return frames


def loop_legend(
    table: Any,
    jobs: Mapping[str, JobRecording],
    labels: Mapping[str, str],
    run_colors: Mapping[str, Sequence[int]],
    set_name: str,
    pipeline: str,
) -> list[tuple[str, Sequence[int]]]:
    """The loop view's key for one pipeline: the measured loop, then each run by its swept values (a run
    whose free run diverged on the set has no loop, and says so)."""
    items: list[tuple[str, Sequence[int]]] = [("measured (first run)", MEASURED_COLOR)]
    for r in table.rows:
        if r.job in jobs:
            note = " (diverged: no loop)" if _diverged_at(r, pipeline, set_name) is not None else ""
            items.append((labels[r.run_id] + note, run_colors[r.run_id]))
    return items


def _summary_markdown(table: Any, missing: Iterable[str], labels: Mapping[str, str], title: str | None = None) -> str:
    md = to_markdown(table, aggregate(table), title=title)
    missing = list(missing)
    if missing:
        md += "\nJobs without a readable recording (metrics only): " + ", ".join(missing) + "\n"
    return md + "\n" + runs_markdown(table.rows, dict(labels))


METRIC_NAMES = {
    "rrse": "free-run RRSE",
    "one_step_rrse": "one-step RRSE",
    "nrmse": "free-run NRMSE",
    "rmse": "free-run RMSE (normalised)",
}


def write_sweep_recording(
    table: Any,
    path: str | Path,
    metrics: Sequence[str] = SWEEP_METRICS,
    active_tab: int | str = 0,
    title: str | None = None,
) -> Path:
    """Write the comparison recording of a collected multirun (``workbench.runs.sweep.collect``) or of
    any runs (``workbench.runs.comparison.comparison_table``) at ``path`` (``active_tab``: the tab the
    viewer opens on, index or name; ``title``: the summary document's heading)."""
    timeline, x_label, xs = x_axis(table)
    colors = pipeline_colors(table.pipelines)
    jobs, missing = _job_recordings(table)
    ids = [r.run_id for r in table.rows]
    run_colors = {rid: CLUSTER_PALETTE[i % len(CLUSTER_PALETTE)] for i, rid in enumerate(dict.fromkeys(ids))}
    labels = {r.run_id: run_label(r, table.swept) for r in table.rows}
    planes, units = _planes_and_units(table, jobs)
    values = metric_values(table, metrics, xs)
    logs = metric_scales(values, metrics)
    ranges = metric_ranges(table, metrics, values, logs)
    ranges.update(error_ranges(table, jobs))
    x_all = list(xs.values())
    pad = max(1, int(round(0.06 * (max(x_all) - min(x_all))))) if x_all else 1
    labels_m = {m: f"log10 {METRIC_NAMES.get(m, m)}" if logs[m] else METRIC_NAMES.get(m, m) for m in metrics}
    labels_m.update({f"error/{s}": u for s, u in units.items()})
    rec_id = "sweep-" + hashlib.sha256("\n".join(ids).encode()).hexdigest()[:16]
    layout = bp.SweepLayout(
        runs=tuple(r.run_id for r in table.rows if r.job in jobs),
        pipelines=tuple(table.pipelines),
        sets=tuple(table.sets),
        metrics=tuple(metrics),
        x_timeline=timeline,
        x_label=x_label,
        planes=planes,
        ranges=ranges,
        x_range=(min(x_all) - pad, max(x_all) + pad) if x_all else None,
        metric_labels=labels_m,
        **_view_rows(table, jobs, metrics, values, labels, run_colors, planes),
    )

    def fill(rec: rr.RecordingStream) -> None:
        log_metrics(rec, table, metrics, timeline, xs, colors, values, logs, ranges)
        log_runs(rec, table, jobs, labels, run_colors, planes, ranges)
        rec.log(
            P.SUMMARY,
            rr.TextDocument(
                viewer_safe(_summary_markdown(table, missing, labels, title)), media_type=rr.MediaType.MARKDOWN
            ),
            static=True,
        )

    return save_atomically(Path(path), APPLICATION_ID, rec_id, bp.sweep_blueprint(layout, active_tab), fill)


def _job_recordings(table: Any) -> tuple[dict[str, JobRecording], list[str]]:
    """Each job's recording, read once; the jobs without one (or with an unreadable one) and why."""
    jobs: dict[str, JobRecording] = {}
    missing = []
    for row in table.rows:
        f = Path(row.path) / RECORDING
        if row.summary is None or not f.exists():
            missing.append(f"job {row.job}")
            continue
        try:
            jobs[row.job] = JobRecording(f)
        except Exception as exc:  # one unreadable recording costs that run's curves only
            missing.append(f"job {row.job} ({type(exc).__name__}: {exc})")
    return jobs, missing


def _planes_and_units(table: Any, jobs: Mapping[str, JobRecording]) -> tuple[dict[str, str], dict[str, str]]:
    """Per set the first loop plane any job recorded, and the output's unit."""
    planes: dict[str, str] = {}
    units: dict[str, str] = {}
    for jr in jobs.values():
        for s in table.sets:
            got = jr.planes.get(rr.escape_entity_path_part(s)) or jr.planes.get(s)
            if got and s not in planes:
                planes[s] = got[0]
            if s not in units and jr.unit(s):
                units[s] = jr.unit(s)
    return planes, units


def _view_rows(
    table: Any,
    jobs: Mapping[str, JobRecording],
    metrics: Sequence[str],
    values: Mapping[tuple[str, str, str], dict],
    labels: Mapping[str, str],
    run_colors: Mapping[str, Sequence[int]],
    planes: Mapping[str, str],
) -> dict[str, Any]:
    """What the blueprint needs before logging: legend rows and diverged runs per view, loop-frame bounds,
    the records' ends (:func:`record_ends`)."""
    metric_rows = {
        f"{m}/{s}": sum(
            (2 if (values.get((m, s, p)) or {}).get("points") else 0)
            + (1 if (values.get((m, s, p)) or {}).get("diverged") else 0)
            for p in table.pipelines
        )
        for m in metrics
        for s in table.sets
    }
    diverged = {
        f"{s}/{p}": tuple(
            r.run_id
            for r in table.rows
            if r.job in jobs and _diverged_at(r, p, s) is not None and jobs[r.job].error(p, s) is not None
        )
        for s in table.sets
        for p in table.pipelines
    }
    error_rows = {
        f"{s}/{p}": sum(1 for r in table.rows if r.job in jobs and jobs[r.job].error(p, s) is not None)
        + len(diverged[f"{s}/{p}"])
        for s in table.sets
        for p in table.pipelines
    }
    loop_bounds = {
        f"{s}/{p}": bp.bounds_of(frame_layout([n for n, _ in loop_legend(table, jobs, labels, run_colors, s, p)]))
        for s in planes
        for p in table.pipelines
    }
    return {
        "metric_rows": metric_rows,
        "error_rows": error_rows,
        "loop_bounds": loop_bounds,
        "diverged": diverged,
        "record_ends": record_ends(table, jobs),
    }


def record_ends(table: Any, jobs: Mapping[str, JobRecording]) -> dict[str, int]:
    """Per set the last sample index any job's error series reaches (the record's end: a bounded free run
    covers the whole record), the fixed x range's end of the sets' error views; sets without one left out."""
    ends: dict[str, int] = {}
    for s in table.sets:
        for r in table.rows:
            for p in table.pipelines:
                e = jobs[r.job].error(p, s) if r.job in jobs else None
                if e is not None and e[0].size:
                    ends[s] = max(ends.get(s, 0), int(e[0][-1]))
    return ends
