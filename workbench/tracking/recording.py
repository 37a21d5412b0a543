"""The per-run recording: ``write_recording(report, path, options) -> Path``.

(Longer than most modules: one ``log_*`` function per entity subtree of a run plus the layout the blueprint
needs; selection views, documents and colours are in ``selection``, ``documents`` and ``style``.)

One explicit :class:`rerun.RecordingStream` (application id fixed, recording id
= ``report.run_id``, so the same configuration and seed give the same
recording), encoded in memory (``rr.binary_stream``, every flush with a
bounded wait of ``FLUSH_TIMEOUT_S``) with the default blueprint, then written
with ``core.io.atomic_write`` (temporary file, fsync, rename). rerun's own file
sink is not used: on a full disk it could publish a truncated file or wait on a
lock; here a failed write raises ``OSError`` at once (``RecordingWriteError``,
which carries the encoded bytes so the caller can save them elsewhere).
Nothing connects to a viewer or the network. One ``log_*`` function per entity
subtree (:mod:`workbench.tracking.paths`); whole series go in with
``send_columns``; styles (colour per pipeline, legend names) are static.

Units: time series are in physical units (the scaled record times its scale,
e.g. F in N); the x–y loops and the bounding structure are in the normalised
units the models see (max-abs scaling, so both axes span about [-1, 1] and a
2-D view shows them undistorted). The axis labels say what 1 means.

What is plotted comes from the data (:mod:`workbench.tracking.channels`): a loop view
per loop pair, a time-series view per input and recorded channel, units from
``Dataset.units``. A diverged free run is logged up to its divergence sample and
marked there; every time-series view has a fixed y range from the bounded runs
(:mod:`workbench.tracking.ranges`), so one diverged run never squashes the others.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr

from workbench.analysis.hysteresis import last_cycle
from workbench.core.files import check_output_path, has_prefix
from workbench.core.io import atomic_write
from workbench.runs.results import Report
from workbench.tracking import blueprint as bp
from workbench.tracking import channels as C
from workbench.tracking import paths as P
from workbench.tracking import ranges as R
from workbench.tracking.compensation import compensation_tabs, log_compensation
from workbench.tracking.documents import log_documents
from workbench.tracking.frame import AXES_COLOR, DATA_EDGE, frame_layout, log_plane_frame, plane_transform
from workbench.tracking.options import APPLICATION_ID, TrackingOptions
from workbench.tracking.selection import log_selection, log_sem, log_training
from workbench.tracking.style import (
    BRANCH_COLORS,
    LOOP_RADIUS,
    MEASURED_COLOR,
    PALETTE,
    UNSTABLE_ALPHA,
    _dim,
    _indexes,
    _rgba,
    _series,
    _style,
    log_marker,
    pipeline_colors,
)
from workbench.tracking.validation import (
    band_color,
    has_band,
    k_step_range,
    log_equilibrium_band,
    log_k_step,
    log_residual_tests,
    residual_views,
)


def _scale(report: Any, name: str) -> float:
    return C.scale(report.data, name)


def _unit(ds: Any, name: str) -> str:
    u = C.unit(ds, name)
    return f" [{u}]" if u else ""


#: fewer samples than this in the last cycle (a broadband record: the last "cycle" of a multisine is a few
#: samples) and the loop views show the last ``LOOP_WINDOW`` samples instead
MIN_CYCLE = 100
LOOP_WINDOW = 600


def _loop_slice(ds: Any, channel: str | None = "x") -> slice:
    """The last full cycle of ``channel`` (the first loop pair's x: what ``loop_area`` measures for the
    damper); the last ``LOOP_WINDOW`` samples when that cycle is shorter than ``MIN_CYCLE`` samples or there is
    none (the loop of a broadband record)."""
    n = len(ds)
    x = ds.channels.get(channel) if channel else None
    window = slice(max(0, n - LOOP_WINDOW), n)
    if x is None:
        return window
    try:
        cyc = last_cycle(x)
    except ValueError:
        return window
    return cyc if (cyc.stop - cyc.start) >= MIN_CYCLE else window


def loop_title(ds: Any, channel: str | None) -> str:
    """How the loop views of ``ds`` are cut: "last cycle" or "last N samples" (see :func:`_loop_slice`)."""
    cyc = _loop_slice(ds, channel)
    n = len(ds)
    full = channel is not None and cyc != slice(max(0, n - LOOP_WINDOW), n)
    return "last cycle" if full else f"last {cyc.stop - cyc.start} samples"


def _display_scale(v: np.ndarray) -> float:
    return C.finite_extent(v)


def _axis_label(name: str, ds: Any) -> str:
    """``"F [N]"``: the tick values beside the axis are physical (the logged curves stay normalised)."""
    return C.with_unit(ds, name)


def _strip(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    # rerun's 2-D space has y pointing down: the view flips it back with a transform on /loops/<set>/<plane>
    return np.column_stack([x, y]).astype(np.float32)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Half-open [start, stop) runs of True in ``mask`` with at least two samples."""
    m = np.concatenate([[False], np.asarray(mask, bool), [False]])
    d = np.diff(m.astype(np.int8))
    starts, stops = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    return [(int(a), int(b)) for a, b in zip(starts, stops) if b - a >= 2]


def box_strips(x: np.ndarray, y: np.ndarray, x_edge: float, y_edge: float) -> list[np.ndarray]:
    """Line strips (k, 2) of the curve (x, y) inside the frame's box |x| <= x_edge, |y| <= y_edge (a model's
    loop that leaves the measured loop's range is cut there rather than drawn over the tick values)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    inside = np.isfinite(x) & np.isfinite(y) & (np.abs(x) <= x_edge) & (np.abs(y) <= y_edge)
    return [_strip(x[a:b], y[a:b]) for a, b in _runs(inside)]


def branch_strips(
    g: np.ndarray, y: np.ndarray, stable: np.ndarray, want_stable: bool, clip: float = 3.0
) -> list[np.ndarray]:
    """Line strips (k, 2) of one branch: each equilibrium column split where it stops being finite or
    (un)stable; points beyond ``clip`` (normalised units) are left out."""
    out = []
    y = np.asarray(y, float)
    stable = np.asarray(stable, bool)
    for r in range(y.shape[1]):
        col = y[:, r]
        ok = np.isfinite(col) & (np.abs(np.nan_to_num(col, nan=np.inf)) <= clip)
        ok &= stable[:, r] if want_stable else ~stable[:, r]
        for a, b in _runs(ok):
            out.append(_strip(g[a:b], col[a:b]))
    return out


# -- what the views show (computed before logging: the blueprint needs it) ------------


def shown(report: Any, set_name: str) -> tuple[list[str], list[str]]:
    """(pipelines with a bounded free run on ``set_name``, pipelines whose free run diverged there)."""
    ok, div = [], []
    for p, r in report.runs.items():
        sr = r.sets.get(set_name)
        if sr is not None:
            (div if sr.simulation.diverged else ok).append(p)
    return ok, div


def diverged_name(pipe: str, sr: Any) -> str:
    """The divergence marker's label: ``"<pipe>: diverged at sample k"`` (``sr``: the pipeline's set result)."""
    return f"{pipe}: diverged at sample {sr.simulation.diverged_at}"


def measured_label(ds: Any) -> str:
    """The measured output's legend entry: ``"measured F [N]"``."""
    return f"measured {ds.output_name}{_unit(ds, ds.output_name)}"


def series_labels(pipe: str, sr: Any) -> dict[str, str]:
    """Legend entries of one pipeline's series on one set (``sr``: its set result): ``free_run``, ``error``,
    ``unrefined`` (the free run before refinement), ``diverged`` (the divergence marker)."""
    note = f" (until sample {sr.simulation.diverged_at})" if sr.simulation.diverged else ""
    return {
        "free_run": f"{pipe} free run{note}",
        "error": f"{pipe} error{note}",
        "unrefined": f"{pipe} before refinement",
        "diverged": diverged_name(pipe, sr),
    }


def legend_chars(report: Any, set_name: str) -> int:
    """Characters of the longest legend entry of ``set_name``'s output and error views (the measured output,
    every pipeline's free run, error, overlay and divergence marker that the views show)."""
    ds = report.data.validation[set_name]
    ok, div = shown(report, set_name)
    longest = len(measured_label(ds))
    for p in (*ok, *div):
        sr = report.runs[p].sets[set_name]
        labels = series_labels(p, sr)
        keys = ["free_run", "error"] + (["unrefined"] if sr.unrefined is not None else [])
        keys += ["diverged"] if p in div else []
        longest = max([longest, *(len(labels[k]) for k in keys)])
    return longest


def series_ranges(report: Any) -> dict[str, tuple[float, float]]:
    """Fixed y ranges of the time-series views (physical units): ``"<set>/output"`` the measured output's
    range with a margin (:data:`OUTPUT_PAD` of its span each side; a model that leaves it, bounded or
    diverged, is cut at the edge of the view, the data stays readable); ``"<set>/error"`` from the
    errors of the *bounded* free runs."""
    out: dict[str, tuple[float, float]] = {}
    for s, ds in report.data.validation.items():
        k = _scale(report, ds.output_name)
        ok, _ = shown(report, s)
        out[f"{s}/output"] = R.data_range([ds.output * k], pad=OUTPUT_PAD)
        errs = [(ds.output - np.asarray(report.runs[p].sets[s].simulation.y)) * k for p in ok]
        if not errs:  # nothing bounded: the spread of the measured output around its mean
            errs = [(ds.output - ds.output.mean()) * k]
        out[f"{s}/error"] = R.data_range(errs)
    return out


def selection_ranges(report: Any) -> dict[str, tuple[float, float]]:
    """Ranges of the selection and training views (finite values): ``"selection/<pipeline>"`` the
    information-criterion curve, ``"clusters/<pipeline>"`` the cluster-coefficient histories,
    ``"training/<pipeline>"`` the loss curves."""
    out = {}
    for p, r in report.runs.items():
        if r.fitted is None:
            continue
        sel = r.fitted.steps.selection
        if sel is not None:
            out[f"selection/{p}"] = R.data_range([np.asarray(sel.criteria[sel.criterion], dtype=float)])
        ev = r.fitted.steps.evolution
        if ev is not None:
            out[f"clusters/{p}"] = R.data_range([np.asarray(ev.history, dtype=float)])
        hist = r.fitted.loss_history_
        if hist and "epoch" in hist:
            out[f"training/{p}"] = R.data_range(
                [np.asarray(hist[w], dtype=float) for w in ("train", "heldout") if w in hist]
            )
    return out


#: the margin of the output view's y range: this share of the measured output's span above and below it
OUTPUT_PAD = 0.08


def plane_legend(
    report: Any, set_name: str, x: str, y: str, colors: Mapping[str, Sequence[int]]
) -> list[tuple[str, Sequence[int]]]:
    """Legend of a loop plane: measured, then each pipeline with a curve in it (only planes whose y is the
    output show the pipelines), then the diverged ones (no curve; named with the divergence sample)."""
    legend: list[tuple[str, Sequence[int]]] = [("measured", MEASURED_COLOR)]
    ds = report.data.validation[set_name]
    if y != ds.output_name:
        return legend
    ok, div = shown(report, set_name)
    legend += [(p, colors[p]) for p in ok]
    legend += [(f"{diverged_name(p, report.runs[p].sets[set_name])} (no loop)", AXES_COLOR) for p in div]
    # the time series beside the loops show each refined model's free run before refinement, dimmed
    legend += [(f"{p} before refinement (dim)", _dim(colors[p])) for p in ok if report.runs[p].sets[set_name].unrefined]
    return legend


def equilibria_legend(
    pipe: str, eq: Any, colors: Mapping[str, Sequence[int]], band: bool = False
) -> list[tuple[str, Sequence[int]]]:
    """Legend of a bounding-structure view; ``band``: the model's ȳ ± 1.96 s.e. lines are drawn too."""
    legend = [(f"measured loop ({eq.path_set})", MEASURED_COLOR), (f"{pipe} loop", colors[pipe])]
    legend += [(f"H {b} (thick: stable)", BRANCH_COLORS.get(b, AXES_COLOR)) for b in eq.grid.branches]
    return legend + ([("pale: ȳ ± 1.96 s.e.", band_color(BRANCH_COLORS["loading"]))] if band else [])


# -- one function per subtree --------------------------------------------------------


def log_styles(rec: rr.RecordingStream, report: Any, colors: Mapping[str, Sequence[int]]) -> None:
    """Legend names and colours of every series, static, once. Names lead with the pipeline."""
    for set_name, ds in report.data.validation.items():
        for k, name in enumerate(ds.input_names):
            _style(rec, P.data_input(set_name, name), f"{name}{_unit(ds, name)}", PALETTE[(k + 4) % len(PALETTE)])
        for k, name in enumerate(ds.aux):
            _style(rec, P.data_aux(set_name, name), f"{name}{_unit(ds, name)}", PALETTE[(k + 1) % len(PALETTE)])
        _style(rec, P.data_output(set_name), measured_label(ds), MEASURED_COLOR, 2.0)
        for pipe, run in report.runs.items():
            sr = run.sets.get(set_name)
            if sr is None:
                continue
            labels = series_labels(pipe, sr)
            _style(rec, P.simulated(pipe, set_name), labels["free_run"], colors[pipe])
            if sr.unrefined is not None:
                _style(rec, P.unrefined(pipe, set_name), labels["unrefined"], _dim(colors[pipe]), 1.0)
            _style(rec, P.error(pipe, set_name), labels["error"], colors[pipe])


def log_data(rec: rr.RecordingStream, report: Any) -> None:
    """Log every validation record's inputs, auxiliary channels and output as scalar series against sample
    and time, in physical units (the run's channel scales).
    """
    for set_name, ds in report.data.validation.items():
        idx = _indexes(ds)
        for name in ds.input_names:
            _series(rec, P.data_input(set_name, name), idx, ds.inputs[name] * _scale(report, name))
        for name, v in ds.aux.items():
            _series(rec, P.data_aux(set_name, name), idx, v * _scale(report, name))
        _series(rec, P.data_output(set_name), idx, ds.output * _scale(report, ds.output_name))


def log_pipelines(
    rec: rr.RecordingStream, report: Any, colors: Mapping[str, Sequence[int]], ranges: Mapping[str, tuple[float, float]]
) -> None:
    """Free run and error of every pipeline; a diverged run only up to its divergence sample, with a
    cross at that sample (clipped into the view's range) named ``"<pipe>: diverged at sample k"``."""
    for pipe, run in report.runs.items():
        for set_name, sr in run.sets.items():
            ds = report.data.validation[set_name]
            s = _scale(report, ds.output_name)
            sim = sr.simulation
            y = R.until_divergence(np.asarray(sim.y, dtype=np.float64), sim.diverged_at if sim.diverged else None)
            n = y.size
            idx = _indexes(ds, n)
            sim_v, err_v = y * s, (ds.output[:n] - y) * s
            if n:
                _series(rec, P.simulated(pipe, set_name), idx, sim_v)
                _series(rec, P.error(pipe, set_name), idx, err_v)
            if sr.unrefined is not None:  # the before/after overlay of a refined model
                u = R.until_divergence(
                    np.asarray(sr.unrefined.y, dtype=np.float64),
                    sr.unrefined.diverged_at if sr.unrefined.diverged else None,
                )
                if u.size:
                    _series(rec, P.unrefined(pipe, set_name), _indexes(ds, u.size), u * s)
            if sim.diverged:
                name = diverged_name(pipe, sr)
                for path, v, key in (
                    (P.simulated(pipe, set_name), sim_v, "output"),
                    (P.error(pipe, set_name), err_v, "error"),
                ):
                    lo, hi = ranges[f"{set_name}/{key}"]
                    log_marker(
                        rec,
                        P.diverged(path),
                        n,
                        R.marker_value(R.last_finite(v), lo, hi),
                        name,
                        colors[pipe],
                        float(ds.t[n] - ds.t[0]) if n < len(ds) else None,
                    )


def log_loops(rec: rr.RecordingStream, report: Any, colors: Mapping[str, Sequence[int]]) -> None:
    """Static x–y loops over the last full cycle, per loop pair of the data: measured and (where the
    plane's y is the output) every bounded pipeline's free run."""
    pairs = C.loop_pairs(report.data)
    cyc_ch = C.cycle_channel(report.data)
    for set_name, ds in report.data.validation.items():
        cyc = _loop_slice(ds, cyc_ch)
        chans = ds.channels
        for i, (x, y) in enumerate(pairs):
            if x not in chans or y not in chans:
                continue
            xs, ys = chans[x], chans[y]
            sx, sy = _display_scale(xs[cyc]), _display_scale(ys[cyc])
            plane = C.plane_name(x, y)
            root = P.loop_plane(set_name, plane)
            rec.log(root, plane_transform(sx, sy), static=True)
            rec.log(root, rr.AnyValues(**{P.LOOP_INDEX: i}), static=True)  # the sweep shows the first pair
            log_plane_frame(
                rec,
                root,
                sx,
                sy,
                _axis_label(x, ds),
                _axis_label(y, ds),
                plane_legend(report, set_name, x, y, colors),
                units=(_scale(report, x), _scale(report, y)),
            )
            rec.log(
                P.loop(set_name, plane, P.MEASURED),
                rr.LineStrips2D(
                    [_strip(xs[cyc], ys[cyc])],
                    colors=[_rgba(MEASURED_COLOR)],
                    radii=[LOOP_RADIUS * 1.6 * sy],
                    draw_order=1.0,
                ),
                static=True,
            )
            if y != ds.output_name:
                continue
            for pipe in shown(report, set_name)[0]:
                yhat = np.asarray(report.runs[pipe].sets[set_name].simulation.y)
                strips = box_strips(xs[cyc], yhat[cyc], DATA_EDGE * sx, DATA_EDGE * sy)
                rec.log(
                    P.loop(set_name, plane, pipe),
                    rr.LineStrips2D(
                        strips,
                        colors=[_rgba(colors[pipe])] * len(strips),
                        radii=[LOOP_RADIUS * sy] * len(strips),
                        draw_order=2.0,
                    ),
                    static=True,
                )


def log_equilibria(rec: rr.RecordingStream, report: Any, colors: Mapping[str, Sequence[int]]) -> None:
    """H per pipeline in the (grid input)–output plane: each branch in its colour (loading red, unloading
    violet), stable parts thick, unstable parts thin and faded; displayed at the scale of the loop set's
    loop in the same plane so the loops of ``/loops/<loop set>/<plane>`` overlay it."""
    cyc_ch = C.cycle_channel(report.data)
    for pipe, run in report.runs.items():
        eq = run.equilibria
        if eq is None:
            continue
        grid = eq.grid
        col = grid.input_names.index(eq.grid_input)
        ds = report.data.validation.get(eq.path_set)
        root = P.equilibria_root(pipe)
        sx = sy = 1.0
        if ds is not None:
            cyc = _loop_slice(ds, cyc_ch)
            xs = ds.channels.get(eq.grid_input)
            sx = _display_scale(xs[cyc]) if xs is not None else 1.0
            sy = _display_scale(ds.output[cyc])
        rec.log(root, plane_transform(sx, sy), static=True)
        if ds is not None:
            log_plane_frame(
                rec,
                root,
                sx,
                sy,
                _axis_label(eq.grid_input, ds),
                _axis_label(ds.output_name, ds),
                equilibria_legend(pipe, eq, colors, band=has_band(run)),
                units=(_scale(report, eq.grid_input), _scale(report, ds.output_name)),
            )
        bands = run.uncertainty.equilibria_se if run.uncertainty is not None else {}
        for bname, br in grid.branches.items():
            g = np.asarray(br.points[:, col], float)
            log_equilibrium_band(rec, pipe, br, g, bands.get(bname), sy, DATA_EDGE * sy)
            base = BRANCH_COLORS.get(bname, AXES_COLOR)
            for part in P.BRANCH_PARTS:
                strips = branch_strips(g, br.y, br.stable, part == "stable", clip=DATA_EDGE * sy)  # in the box
                if not strips:
                    continue
                stable = part == "stable"
                c = _rgba(base, 255 if stable else UNSTABLE_ALPHA)
                rec.log(
                    P.equilibria(pipe, bname, part),
                    rr.LineStrips2D(
                        strips,
                        colors=[c] * len(strips),
                        radii=[(0.012 if stable else 0.004) * sy] * len(strips),
                        draw_order=0.5 if stable else 0.2,
                    ),
                    static=True,
                )


def _plane_views(report: Report, colors: Mapping[str, Sequence[int]]) -> dict[str, tuple[bp.PlaneView, ...]]:
    """Per set, the loop views in loop-pair order (plane, title, whose curves, frame bounds)."""
    out: dict[str, tuple[bp.PlaneView, ...]] = {}
    pairs = C.loop_pairs(report.data)
    for s, ds in report.data.validation.items():
        ok, _ = shown(report, s)
        views = []
        for x, y in pairs:
            if x not in ds.channels or y not in ds.channels:
                continue
            legend = plane_legend(report, s, x, y, colors)
            views.append(
                bp.PlaneView(
                    plane=C.plane_name(x, y),
                    title=f"{y}–{x} loop ({loop_title(ds, C.cycle_channel(report.data))})",
                    curves=tuple(ok) if y == ds.output_name else (),
                    bounds=bp.bounds_of(frame_layout([n for n, _ in legend])),
                )
            )
        out[s] = tuple(views)
    return out


def _set_views(report: Report, colors: Mapping[str, Sequence[int]]) -> dict[str, Any]:
    """The layout's fields that come from the data's validation sets and the bounding structures (empty
    without data): per set its channels' views, diverged pipelines, output label, length, longest legend
    entry, loop planes and ranges; per pipeline with equilibria their plane and frame bounds."""
    data = report.data
    if data is None:
        return {"ranges": selection_ranges(report)}
    val = data.validation
    eq = {n: r.equilibria for n, r in report.runs.items() if r.equilibria is not None}
    return {
        "channels": {
            s: tuple((P.data_input(s, k), C.with_unit(ds, k)) for k in ds.inputs)
            + tuple((P.data_aux(s, k), C.with_unit(ds, k) + " (recorded)") for k in ds.aux)
            for s, ds in val.items()
        },
        "diverged": {s: tuple(shown(report, s)[1]) for s in val},
        "output_label": {s: C.with_unit(ds, ds.output_name) for s, ds in val.items()},
        "lengths": {s: len(ds) for s, ds in val.items()},
        "legend_chars": {s: legend_chars(report, s) for s in val},
        "planes": _plane_views(report, colors),
        "ranges": {**series_ranges(report), **selection_ranges(report)},
        "equilibria_planes": {n: C.plane_name(e.grid_input, data.identification.output_name) for n, e in eq.items()},
        "equilibria_bounds": {
            n: bp.bounds_of(
                frame_layout([t for t, _ in equilibria_legend(n, e, colors, band=has_band(report.runs[n]))])
            )
            for n, e in eq.items()
        },
    }


def _layout(report: Report, options: TrackingOptions) -> bp.RunLayout:
    """What the recording's blueprint shows (:class:`workbench.tracking.blueprint.RunLayout`), from the report
    and the options' switches."""
    runs = report.runs
    sets = list(report.data.validation) if report.data is not None else []
    fitted = {n: r.fitted for n, r in runs.items() if r.fitted is not None}
    selection = [n for n, f in fitted.items() if f.steps.selection is not None]
    clusters = [n for n, f in fitted.items() if f.steps.evolution is not None]
    training = [n for n, f in fitted.items() if f.loss_history_]
    sem = [n for n, f in fitted.items() if f.steps.sem is not None]
    return bp.RunLayout(
        pipelines=tuple(runs),
        sets=tuple(sets),
        ok={n: tuple(r.sets) for n, r in runs.items()},
        unrefined={
            s: tuple(n for n, r in runs.items() if s in r.sets and r.sets[s].unrefined is not None) for s in sets
        },
        loop_set=next((r.equilibria.path_set for r in runs.values() if r.equilibria is not None), None),
        equilibria=tuple(n for n, r in runs.items() if r.equilibria is not None) if options.log_equilibria else (),
        selection=tuple(selection) if options.log_selection else (),
        clusters=tuple(clusters) if options.log_selection else (),
        training=tuple(training) if options.log_training else (),
        sem=tuple(sem) if options.log_selection else (),
        loops=options.log_loops,
        data=options.log_data,
        n_clusters={n: len(fitted[n].steps.evolution.clusters) for n in clusters},
        residual_views=residual_views(report),
        k_step_sets=tuple(s for s in sets if any(s in r.sets and r.sets[s].k_step_rrse for r in runs.values())),
        k_step_ranges={s: rng for s in sets if (rng := k_step_range(report, s)) is not None},
        **_set_views(report, pipeline_colors(runs)),
    )


def record(
    rec: rr.RecordingStream,
    report: Report,
    options: TrackingOptions,
    ranges: Mapping[str, tuple[float, float]] | None = None,
) -> None:
    """Log everything of ``report`` into ``rec`` (already connected to its sink): the small static subtrees
    first (tests, loops, bounding structures, selection, documents), the long time series last, so a viewer
    (and a headless screenshot) shows every 2-D view and document while the series stream in."""
    colors = pipeline_colors(report.runs)
    log_residual_tests(rec, report)
    if report.data is not None:
        log_styles(rec, report, colors)
        if options.log_loops:
            log_loops(rec, report, colors)
        if options.log_equilibria:
            log_equilibria(rec, report, colors)
    for pipe, run in report.runs.items():
        if run.fitted is None:
            continue
        if options.log_selection:
            log_selection(rec, pipe, run.fitted, colors[pipe])
            log_sem(rec, pipe, run.fitted, colors[pipe])
        if options.log_training:
            log_training(rec, pipe, run.fitted, colors[pipe])
    log_documents(rec, report)
    if report.data is not None:
        log_k_step(rec, report, colors)
        if getattr(report, "compensation", None) is not None:
            log_compensation(rec, report.compensation, colors)
        if options.log_data:
            log_data(rec, report)
        log_pipelines(rec, report, colors, series_ranges(report) if ranges is None else ranges)


#: the longest wait (seconds) for rerun to encode what was logged; a stuck encoder is an error, not a hang
FLUSH_TIMEOUT_S = 120.0


class RecordingWriteError(OSError):
    """The recording was encoded but could not be written (``.data``: its bytes, ``.path``: the target)."""

    def __init__(self, exc: OSError, path: Path, data: bytes) -> None:
        super().__init__(exc.errno, f"cannot write the recording {path}: {exc.strerror or exc}")
        self.path, self.data = path, data


def encode(application_id: str, recording_id: str, blueprint: Any, fill) -> bytes:
    """The ``.rrd`` bytes of a recording: a stream into memory, the blueprint, ``fill(stream)``, flushed
    with bounded waits (RuntimeError naming the timeout otherwise).

    The blueprint is sent as the *active* one (and the default, which "reset blueprint" returns to): in a
    stream the recording's own store comes before the blueprint's, and a viewer that has already built its
    heuristic layout for the recording keeps it over a merely default blueprint (``FileSink``'s
    ``default_blueprint`` writes the blueprint first; a binary stream cannot).
    """
    rec = rr.RecordingStream(application_id, recording_id=recording_id, send_properties=True)
    stream = rr.binary_stream(rec)
    try:
        if blueprint is not None:
            rec.send_blueprint(blueprint, make_active=True, make_default=True)
        fill(rec)
        rec.flush(timeout_sec=FLUSH_TIMEOUT_S)
        data = stream.read(flush=True, flush_timeout_sec=FLUSH_TIMEOUT_S) or b""
    finally:
        with contextlib.suppress(Exception):
            rec.disconnect()  # writes the footer into the stream
    return data + (stream.read(flush=False) or b"")


#: the first bytes of a rerun recording file (``.rrd``: "RRF" and the format's version digit)
RRD_MAGIC = (b"RRF",)


def check_recording_path(path: Path) -> None:
    """Before encoding: :class:`~workbench.core.files.UnsafePathError` naming ``path`` when it is a link,
    not a regular file, or an existing file that is not a rerun recording (a user's notes, the run index):
    such a file is never replaced."""
    check_output_path(path, "rerun recording (.rrd)", ours=lambda p: has_prefix(p, RRD_MAGIC))


def save_atomically(path: Path, application_id: str, recording_id: str, blueprint: Any, fill) -> Path:
    """:func:`encode`, then ``atomic_write`` to ``path``; a failed write -> :class:`RecordingWriteError`
    (no temporary file left, no partial ``path``)."""
    path = Path(path)
    check_recording_path(path)
    data = encode(application_id, recording_id, blueprint, fill)
    try:
        atomic_write(path, data)
    except OSError as exc:
        raise RecordingWriteError(exc, path, data) from exc
    return path


def write_recording(
    report: Report,
    path: str | os.PathLike[str],
    options: TrackingOptions | None = None,
    active_tab: int | str | None = None,
) -> Path:
    """Write ``report`` as a rerun recording at ``path`` (atomically) and return the path.
    ``active_tab`` (index or tab name; default ``options.active_tab``, then the loop set's tab) picks the
    tab the viewer opens on; a name that is not a tab of this recording is a ValueError listing them."""
    opts = options or TrackingOptions()
    layout = _layout(report, opts)
    blueprint = bp.run_blueprint(
        layout,
        active_tab=opts.active_tab if active_tab is None else active_tab,
        extra_tabs=compensation_tabs(getattr(report, "compensation", None)),
    )
    return save_atomically(
        Path(path),
        opts.application_id or APPLICATION_ID,
        str(report.run_id),
        blueprint,
        lambda rec: record(rec, report, opts, layout.ranges or None),
    )
