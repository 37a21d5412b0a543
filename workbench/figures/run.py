"""The figures of one run, in physical units: measured vs free-run output and its error per validation set,
the x–y loops of every pipeline, the bounding structure with the loop, and the RRSE of every pipeline
and set (Martins & Aguirre 2016, figures of section 4).

Inputs are the run's data (``DataBundle``, scaled channels times ``bundle.scaling``) and its pipelines
evaluated on them (``PipelineRun``: ``workbench.runs.replay``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from workbench.analysis.hysteresis import last_cycle
from workbench.data import DataBundle, Dataset
from workbench.figures.style import DOUBLE, MEASURED, SINGLE, branch_color, colors, label, new_figure, save, styled
from workbench.runs.results import PipelineRun


def _scale(bundle: DataBundle, name: str) -> float:
    """Physical value of one scaled unit of ``name`` (1 where the channel is not scaled)."""
    try:
        return float(bundle.scaling.scale(name))
    except (AttributeError, KeyError, ValueError):
        return 1.0


def physical(bundle: DataBundle, ds: Dataset, name: str, y: np.ndarray | None = None) -> np.ndarray:
    """Channel ``name`` of ``ds`` (or ``y`` in place of the output) in its physical unit."""
    v = y if (y is not None and name == ds.output_name) else ds.channels[name]
    return np.asarray(v, dtype=float) * _scale(bundle, name)


def _cycle(bundle: DataBundle, ds: Dataset) -> slice:
    """The last full cycle of the first loop's x channel (the whole record when it has none)."""
    try:
        return last_cycle(ds.channels[bundle.loops[0][0]]) if bundle.loops else slice(None)
    except ValueError:
        return slice(None)


#: the share of the measured output's range added above and below it on the output figure's axes
Y_MARGIN = 0.1


def measured_limits(y: np.ndarray, margin: float = Y_MARGIN) -> tuple[float, float]:
    """The y limits of an output axis: the measured output's finite range, widened by ``margin`` of it on
    each side (a constant record by ``margin`` of its magnitude, or ±1): a model's trace never sets them."""
    v = np.asarray(y, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return -1.0, 1.0
    lo, hi = float(v.min()), float(v.max())
    pad = margin * (hi - lo) or margin * max(abs(lo), abs(hi)) or 1.0
    return lo - pad, hi + pad


def error_limits(y: np.ndarray, errors: list[np.ndarray], margin: float = Y_MARGIN) -> tuple[float, float]:
    """Symmetric limits of the error axis: the largest finite error of the bounded free runs, at most the
    measured output's peak-to-peak range (a worse error is off the axis, as a diverged run's is), widened
    by ``margin``; the measured range where no run is bounded."""
    lo, hi = measured_limits(y, 0.0)
    span = (hi - lo) or 1.0
    finite = [float(np.nanmax(np.abs(e))) for e in errors if np.isfinite(e).any()]
    top = min(max(finite), span) if finite else span
    top = top or span
    return -(1 + margin) * top, (1 + margin) * top


def _diverged_mark(a: Any, t: np.ndarray, yhat: np.ndarray, stop: int, color: str) -> None:
    """A cross where the clipped trace of a diverged free run ends (on the axis edge when its last bounded
    sample is off the axis) and the text ``diverged at sample N``."""
    lo, hi = a.get_ylim()
    tk = float(t[min(max(stop - 1, 0), len(t) - 1)])
    yk = float(np.clip(yhat[stop - 1], lo, hi)) if stop > 0 and np.isfinite(yhat[stop - 1]) else hi
    a.plot(tk, yk, "x", color=color, ms=6, clip_on=False)
    a.annotate(
        f"diverged at sample {stop}",
        (tk, yk),
        xytext=(3, -8 if yk >= (lo + hi) / 2 else 3),
        textcoords="offset points",
        color=color,
        fontsize=6,
        annotation_clip=False,
    )


@styled
def output_figure(bundle: DataBundle, runs: Mapping[str, PipelineRun], set_name: str) -> Figure:
    """Measured and free-run output against time (top) and the free-run error ``y − ŷ`` (bottom).

    The output axis spans the measured output (:func:`measured_limits`), the error axis the bounded runs'
    errors (:func:`error_limits`): a diverged free run, drawn up to its divergence, is clipped at the axes,
    marked where it left them and labelled ``diverged at sample N``."""
    ds = bundle.validation[set_name]
    t = np.asarray(ds.t, dtype=float) - float(ds.t[0])
    y = physical(bundle, ds, ds.output_name)
    fig, ax = new_figure(DOUBLE, 3.3, 2, 1, sharex=True, height_ratios=[2.0, 1.0])
    top, bottom = ax[0, 0], ax[1, 0]
    top.plot(t, y, color=MEASURED, lw=0.9, label="measured")
    top.set_ylim(*measured_limits(y))
    col = colors(list(runs))
    bounded_errors, ends = [], []
    for name, run in runs.items():
        sr = run.sets.get(set_name)
        if sr is None:
            continue
        yhat = physical(bundle, ds, ds.output_name, sr.simulation.y)
        k = sr.simulation.diverged_at if sr.simulation.diverged else None
        stop = len(t) if k is None else min(int(k), len(t))
        if k is None:
            text = f"{name} (RRSE {sr.metrics.get('rrse', float('nan')):.3f})"
            bounded_errors.append(y - yhat)
        else:
            text = f"{name} (diverged at sample {stop}, t = {t[min(stop, len(t) - 1)]:.2f} s)"
            ends.append((yhat, stop, col[name]))
        top.plot(t[:stop], yhat[:stop], color=col[name], lw=0.8, label=text)
        bottom.plot(t[:stop], (y - yhat)[:stop], color=col[name], lw=0.7)
    for yhat, stop, c in ends:
        _diverged_mark(top, t, yhat, stop, c)
    bottom.set_ylim(*error_limits(y, bounded_errors))
    top.set_ylabel(label(ds.output_name, ds.units))
    top.set_title(f"{set_name}: measured and free-run output")
    fig.legend(loc="outside lower center", ncols=min(4, len(runs) + 1))
    bottom.set_ylabel(label("error", {"error": ds.units.get(ds.output_name, "")}))
    bottom.set_xlabel("t [s]")
    bottom.axhline(0.0, color="0.6", lw=0.5)
    return fig


@styled
def loops_figure(bundle: DataBundle, runs: Mapping[str, PipelineRun], set_name: str) -> Figure | None:
    """Every declared loop plane (rows) of every pipeline (columns) over the set's last full cycle,
    measured loop behind the free-run loop; None when the data declare no loop."""
    if not bundle.loops or not runs:
        return None
    ds = bundle.validation[set_name]
    cyc = _cycle(bundle, ds)
    col = colors(list(runs))
    names = list(runs)
    fig, ax = new_figure(DOUBLE, 1.9 * len(bundle.loops) + 0.3, len(bundle.loops), len(names))
    for i, (xn, yn) in enumerate(bundle.loops):
        xm, ym = physical(bundle, ds, xn)[cyc], physical(bundle, ds, yn)[cyc]
        for j, name in enumerate(names):
            a = ax[i, j]
            a.plot(xm, ym, color=MEASURED, lw=0.8, label="measured")
            sr = runs[name].sets.get(set_name)
            if sr is not None and not sr.simulation.diverged:
                xs = physical(bundle, ds, xn, sr.simulation.y)[cyc]
                ys = physical(bundle, ds, yn, sr.simulation.y)[cyc]
                a.plot(xs, ys, color=col[name], lw=0.9, label=name)
            elif sr is not None:
                a.text(0.5, 0.5, "free run diverged", transform=a.transAxes, ha="center", color=col[name])
            a.set_xlabel(label(xn, ds.units))
            if j == 0:
                a.set_ylabel(label(yn, ds.units))
            if i == 0:
                a.set_title(name, color=col[name])
            if i == 0 and j == 0:
                a.legend(loc="upper left")
    fig.suptitle(f"{set_name}: loops over the last cycle (measured in black)", fontsize=8)
    return fig


@styled
def bounding_figure(bundle: DataBundle, run: PipelineRun) -> Figure | None:
    """The bounding structure of ``run`` over its grid input (loading/unloading branches: stable
    solid, unstable dotted) with the measured and simulated loop of its loop set; None without one."""
    eq = run.equilibria
    if eq is None:
        return None
    ds = bundle.validation.get(eq.path_set) or bundle.identification
    gi, out = eq.grid_input, ds.output_name
    sx, sy = _scale(bundle, gi), _scale(bundle, out)
    fig, ax = new_figure(SINGLE, 2.6)
    a = ax[0, 0]
    cyc = _cycle(bundle, ds)
    a.plot(physical(bundle, ds, gi)[cyc], physical(bundle, ds, out)[cyc], color=MEASURED, lw=0.8, label="measured loop")
    sr = run.sets.get(eq.path_set)
    if sr is not None and not sr.simulation.diverged:
        a.plot(
            physical(bundle, ds, gi)[cyc],
            physical(bundle, ds, out, sr.simulation.y)[cyc],
            color=colors([run.name])[run.name],
            lw=0.9,
            label=f"{run.name} free run",
        )
    col = eq.grid.input_names.index(gi)
    for name, br in eq.grid.branches.items():
        x = br.points[:, col] * sx
        c = branch_color(name)
        stable_label, unstable_label = f"{name} (φ = {br.phi:+g}), stable", f"{name}, unstable"
        for r in range(br.y.shape[1]):
            stable = np.where(br.stable[:, r], br.y[:, r], np.nan) * sy
            unstable = np.where(~br.stable[:, r] & np.isfinite(br.y[:, r]), br.y[:, r], np.nan) * sy
            if np.isfinite(stable).any():
                a.plot(x, stable, color=c, lw=1.4, label=stable_label)
                stable_label = None  # one legend entry per branch and kind
            if np.isfinite(unstable).any():
                a.plot(x, unstable, color=c, lw=0.8, ls=":", label=unstable_label)
                unstable_label = None
    fixed = ", ".join(
        f"{k} = {v * _scale(bundle, k):.3g}" + (f" {ds.units.get(k)}" if ds.units.get(k) else "")
        for k, v in eq.fixed.items()
    )
    a.set_title(f"{run.name}: bounding structure over {gi}" + (f" ({fixed})" if fixed else ""))
    a.set_xlabel(label(gi, ds.units))
    a.set_ylabel(label(out, ds.units))
    ym = np.abs(physical(bundle, ds, out)[cyc])
    a.set_ylim(-1.6 * float(ym.max()), 1.6 * float(ym.max()))  # the loop's range: far unstable branches leave the axes
    fig.legend(loc="outside lower center", ncols=2, fontsize=6)
    return fig


@styled
def errors_figure(runs: Mapping[str, PipelineRun], metric: str = "rrse") -> Figure:
    """Free-run ``metric`` of every pipeline (bars) on every validation set (groups); a diverged free run
    is a hatched bar to the top of the axis, labelled."""
    names = list(runs)
    sets = list(dict.fromkeys(s for r in runs.values() for s in r.sets))
    col = colors(names)
    fig, ax = new_figure(SINGLE, 2.2)
    a = ax[0, 0]
    w = 0.8 / max(1, len(names))
    finite = [r.sets[s].metrics.get(metric) for r in runs.values() for s in r.sets if not r.sets[s].simulation.diverged]
    top = 1.1 * max([v for v in finite if v is not None and np.isfinite(v)] or [1.0])
    for j, name in enumerate(names):
        for i, s in enumerate(sets):
            sr = runs[name].sets.get(s)
            if sr is None:
                continue
            x = i - 0.4 + w * (j + 0.5)
            if sr.simulation.diverged:
                a.bar(x, top, w, color="none", edgecolor=col[name], hatch="///", lw=0.6)
                a.text(x, top, "diverged", rotation=90, ha="center", va="top", fontsize=5)
            else:
                a.bar(x, sr.metrics.get(metric, np.nan), w, color=col[name], label=name if i == 0 else None)
    a.set_xticks(range(len(sets)), sets, rotation=20, ha="right")
    a.set_ylim(0, top)
    a.set_ylabel("free-run RRSE" if metric == "rrse" else metric)
    a.set_title("free-run error per validation set")
    fig.legend(loc="outside lower center", ncols=min(4, len(names)))
    return fig


def write_run_figures(
    bundle: DataBundle, runs: Mapping[str, PipelineRun], out: Path, formats: tuple[str, ...] = ("pdf", "png")
) -> list[Path]:
    """Every figure of a run into ``out`` (``output_<set>``, ``loops_<set>``, ``bounding_<pipeline>``,
    ``errors``), each as every format in ``formats``; returns the files."""
    files: list[Path] = []
    for s in bundle.validation:
        files += save(output_figure(bundle, runs, s), out, f"output_{s}", formats)
        fig = loops_figure(bundle, runs, s)
        if fig is not None:
            files += save(fig, out, f"loops_{s}", formats)
    for name, run in runs.items():
        fig = bounding_figure(bundle, run)
        if fig is not None:
            files += save(fig, out, f"bounding_{name}", formats)
    if runs:
        files += save(errors_figure(runs), out, "errors", formats)
    return files
