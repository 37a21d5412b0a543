"""The sweep comparison recording: ``write_sweep_recording(table, path) -> Path``.

One recording in which the runs of a multirun are compared:

- ``/metrics/<metric>/<set>/<pipeline>/{runs,mean}``: each job's metric (from its
  ``summary.json``, via ``table.long_format()``) against the swept parameter, one
  point per job, and the mean over seeds per setting as a line;
- ``/runs/<run id>/loops/<set>/F-x/<pipeline>`` (and ``measured``) and
  ``/runs/<run id>/pipelines/<pipeline>/<set>/error``: every run's loops and
  errors, read back from the job's own ``recording.rrd`` with
  :class:`rerun.chunk.RrdReader` and re-logged with a colour per run and the run
  id (plus its swept values) in the legend, so they overlay in one view.

Reading the job recordings back (rather than re-simulating from ``models/*.json``)
costs no model code, needs nothing but the files the jobs wrote, and shows exactly
what each run's own recording shows. A job without a recording (failed, tracking
off) contributes its metrics row only; the summary document lists it.
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np
import rerun as rr
from rerun.chunk import RrdReader

from workbench.experiment.sweep import SEED_KEYS, aggregate, to_markdown
from workbench.tracking import blueprint as bp
from workbench.tracking import paths as P
from workbench.tracking.options import APPLICATION_ID
from workbench.tracking.recording import (CLUSTER_PALETTE, MEASURED_COLOR, _rgba,
                                          pipeline_colors, save_atomically)

SWEEP_METRICS = ("rrse", "one_step_rrse")
RECORDING = "recording.rrd"


# -- reading a job's recording back ------------------------------------------------

class JobRecording:
    """The loops and errors of one job's ``recording.rrd`` (static strips, sample-indexed errors)."""

    def __init__(self, path: Path):
        self.path = Path(path)
        self.strips: dict[str, np.ndarray] = {}
        self.series: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        self.transforms: dict[str, list[float]] = {}
        self.frame_chunks: list[Any] = []
        store = RrdReader(self.path).store()
        for chunk in store.stream().filter(content=["/loops/**", "/pipelines/**"]):
            ent = chunk.entity_path
            rb = chunk.to_record_batch()
            names = rb.schema.names
            if "LineStrips2D:strips" in names and ent.count("/") == 4 and not ent.endswith(f"/{P.AXES}"):
                strips = rb.column("LineStrips2D:strips").to_pylist()[-1]
                if strips:
                    self.strips[ent] = np.asarray(strips[0], dtype=np.float32)
            elif "Scalars:scalars" in names and ent.endswith("/error") and P.SAMPLE in names:
                k = np.asarray(rb.column(P.SAMPLE).to_numpy(), dtype=np.int64)
                v = np.array([x[0] if x else np.nan for x in rb.column("Scalars:scalars").to_pylist()], dtype=float)
                prev = self.series.get(ent)
                if prev is not None:
                    k, v = np.concatenate([prev[0], k]), np.concatenate([prev[1], v])
                self.series[ent] = (k, v)
            elif "Transform3D:scale" in names:
                self.transforms[ent] = list(rb.column("Transform3D:scale").to_pylist()[-1][0])
            if f"/{P.AXES}" in ent:
                self.frame_chunks.append(chunk)
        for ent, (k, v) in list(self.series.items()):
            order = np.argsort(k, kind="stable")
            self.series[ent] = (k[order], v[order])

    def loop(self, set_name: str, plane: str, who: str) -> np.ndarray | None:
        return self.strips.get(P.loop(set_name, plane, who))

    def error(self, pipeline: str, set_name: str) -> tuple[np.ndarray, np.ndarray] | None:
        return self.series.get(P.error(pipeline, set_name))


# -- the swept parameter as a timeline ---------------------------------------------

def _as_float(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def x_axis(table: Any) -> tuple[str, str, dict[str, int]]:
    """(timeline name, label, job -> integer position) for the first swept key that is not the seed.

    Integer values are used as they are; decimals are multiplied by the smallest power of ten that makes
    them integers (the timeline name says so, e.g. ``data.output_noise ×100``); anything else becomes the
    index of the sorted distinct values. Without a swept key: the job number.
    """

    keys = [k for k in table.swept if k not in SEED_KEYS]
    if not keys:
        return P.JOB, "job", {r.job: int(r.job) if r.job.isdigit() else i for i, r in enumerate(table.rows)}
    key = keys[0]
    raw = {r.job: r.overrides.get(key) for r in table.rows}
    nums = {j: _as_float(v) for j, v in raw.items()}
    if all(v is not None for v in nums.values()):
        for d in range(0, 7):
            f = 10 ** d
            ints = [round(v * f) for v in nums.values()]
            if all(abs(v * f - round(v * f)) < 1e-9 for v in nums.values()) and (max(ints) - min(ints) >= 10 or d == 6
                                                                                  or all(float(v).is_integer() for v in nums.values()) and d == 0):
                name = key if d == 0 else f"{key} ×{f}"
                return name, name, {j: int(round(v * f)) for j, v in nums.items()}
    distinct = sorted({str(v) for v in raw.values()})
    name = f"{key} (index)"
    return name, f"{key} ({', '.join(f'{i}: {v}' for i, v in enumerate(distinct))})", \
        {j: distinct.index(str(v)) for j, v in raw.items()}


def run_label(row: Any, swept: Sequence[str]) -> str:
    vals = ", ".join(f"{k.split('.')[-1]}={row.overrides.get(k)}" for k in swept if k in row.overrides)
    return f"{row.run_id} ({vals})" if vals else row.run_id


# -- logging -----------------------------------------------------------------------

def log_metrics(rec: rr.RecordingStream, table: Any, metrics: Sequence[str], timeline: str,
                xs: Mapping[str, int], colors: Mapping[str, Sequence[int]]) -> None:
    recs = [r for r in table.long_format(metrics) if r["status"] == "ok" and not r.get("diverged")]
    for m in metrics:
        for s in table.sets:
            for p in table.pipelines:
                pts = sorted((xs[r["job"]], int(r["job"]) if str(r["job"]).isdigit() else 0, float(r[m]))
                             for r in recs if r["pipeline"] == p and r["set"] == s and r.get(m) is not None)
                if not pts:
                    continue
                c = colors[p]
                path = P.metric(m, s, p, "runs")
                rec.log(path, rr.SeriesPoints(colors=[_rgba(c)], names=[f"{p} (each run)"], marker_sizes=[4.0]),
                        static=True)
                x = np.array([t[0] for t in pts], dtype=np.int64)
                # also on `sample` (the x value), so the view shows without switching timelines
                rec.send_columns(path, indexes=[rr.TimeColumn(timeline, sequence=x), rr.TimeColumn(P.SAMPLE, sequence=x),
                                                rr.TimeColumn(P.JOB, sequence=np.array([t[1] for t in pts], np.int64))],
                                 columns=rr.Scalars.columns(scalars=np.array([t[2] for t in pts])))
                ux = np.unique(x)
                mean = np.array([np.mean([t[2] for t in pts if t[0] == u]) for u in ux])
                path = P.metric(m, s, p, "mean")
                rec.log(path, rr.SeriesLines(colors=[_rgba(c)], names=[f"{p} mean over seeds"], widths=[2.0]),
                        static=True)
                rec.send_columns(path, indexes=[rr.TimeColumn(timeline, sequence=ux), rr.TimeColumn(P.SAMPLE, sequence=ux)],
                                 columns=rr.Scalars.columns(scalars=mean))


def log_runs(rec: rr.RecordingStream, table: Any, jobs: Mapping[str, JobRecording], labels: Mapping[str, str],
             run_colors: Mapping[str, Sequence[int]]) -> None:
    frame_done: set[str] = set()
    for row in table.rows:
        jr = jobs.get(row.job)
        if jr is None:
            continue
        rid, c = row.run_id, run_colors[row.run_id]
        for s in table.sets:
            plane = "F-x"
            root_src = P.loop_plane(s, plane)
            if s not in frame_done and root_src in jr.transforms:
                # the first run's display frame (scale, axes) for every run's loops of this set
                rec.log(root_src, rr.Transform3D(scale=jr.transforms[root_src]), static=True)
                rr.send_chunks([ch for ch in jr.frame_chunks if ch.entity_path.startswith(root_src + "/")],
                               recording=rec)
                frame_done.add(s)
            if root_src in jr.transforms:
                rec.log(f"{P.run_root(rid)}{root_src}", rr.Transform3D(scale=jr.transforms[root_src]), static=True)
            for who in (P.MEASURED, *table.pipelines):
                strip = jr.loop(s, plane, who)
                if strip is None:
                    continue
                color = MEASURED_COLOR if who == P.MEASURED else c
                rec.log(P.run_loop(rid, s, plane, who),
                        rr.LineStrips2D([strip], colors=[_rgba(color)], radii=[0.006 / abs(jr.transforms.get(root_src, [1, 1])[1])],
                                        draw_order=1.0 if who == P.MEASURED else 2.0), static=True)
            for p in table.pipelines:
                e = jr.error(p, s)
                if e is None:
                    continue
                path = P.run_error(rid, s, p)
                rec.log(path, rr.SeriesLines(colors=[_rgba(c)], names=[labels[rid]], widths=[1.2]), static=True)
                rec.send_columns(path, indexes=[rr.TimeColumn(P.SAMPLE, sequence=e[0])],
                                 columns=rr.Scalars.columns(scalars=e[1]))
    # a legend of the runs in every loop frame (display coordinates through the frame's transform)
    for s in frame_done:
        root = P.loop_plane(s, "F-x")
        sc = next(jobs[r.job].transforms[root] for r in table.rows if r.job in jobs and root in jobs[r.job].transforms)
        sx, sy = 1.0 / sc[0], -1.0 / sc[1]
        items = [(labels[r.run_id], run_colors[r.run_id]) for r in table.rows if r.job in jobs]
        items = [("measured (first run)", MEASURED_COLOR)] + items
        pos = [[-0.75 * sx, (1.22 - 0.085 * i) * sy] for i in range(len(items))]
        rec.log(f"{root}/{P.LEGEND}", rr.Points2D(pos, radii=[0.018 * sy] * len(items),
                                                  colors=[_rgba(col) for _, col in items],
                                                  labels=[n for n, _ in items], show_labels=True, draw_order=20.0),
                static=True)


def _summary_markdown(table: Any, missing: Iterable[str]) -> str:

    md = to_markdown(table, aggregate(table))
    missing = list(missing)
    if missing:
        md += "\nJobs without a readable recording (metrics only): " + ", ".join(missing) + "\n"
    return md


def write_sweep_recording(table: Any, path: str | Path, metrics: Sequence[str] = SWEEP_METRICS) -> Path:
    """Write the comparison recording of a collected multirun (``workbench.experiment.sweep.collect``) at ``path``."""
    timeline, x_label, xs = x_axis(table)
    colors = pipeline_colors(table.pipelines)
    jobs: dict[str, JobRecording] = {}
    missing = []
    for row in table.rows:
        f = Path(row.path) / RECORDING
        if row.summary is None or not f.exists():
            missing.append(f"job {row.job}")
            continue
        try:
            jobs[row.job] = JobRecording(f)
        except Exception as exc:  # noqa: BLE001 - one unreadable recording costs that run's curves only
            missing.append(f"job {row.job} ({type(exc).__name__}: {exc})")
    ids = [r.run_id for r in table.rows]
    run_colors = {rid: CLUSTER_PALETTE[i % len(CLUSTER_PALETTE)] for i, rid in enumerate(dict.fromkeys(ids))}
    labels = {r.run_id: run_label(r, table.swept) for r in table.rows}
    layout = bp.SweepLayout(runs=tuple(r.run_id for r in table.rows if r.job in jobs), pipelines=tuple(table.pipelines),
                            sets=tuple(table.sets), metrics=tuple(metrics), x_timeline=timeline, x_label=x_label)
    rec_id = "sweep-" + hashlib.sha256("\n".join(ids).encode()).hexdigest()[:16]

    def fill(rec: rr.RecordingStream) -> None:
        log_metrics(rec, table, metrics, timeline, xs, colors)
        log_runs(rec, table, jobs, labels, run_colors)
        rec.log(P.SUMMARY, rr.TextDocument(_summary_markdown(table, missing), media_type=rr.MediaType.MARKDOWN),
                static=True)

    return save_atomically(Path(path), APPLICATION_ID, rec_id, bp.sweep_blueprint(layout), fill)
