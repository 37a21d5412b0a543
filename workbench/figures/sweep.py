"""The metric plots of a sweep (or of any runs compared): each run's metric against the real swept value,
the mean ± standard deviation over seeds as a line, poor models' runs as open diamonds, diverged runs as
crosses on the top edge of the axis.

Input: a :class:`~workbench.runs.sweep.SweepTable` (``collect(multirun)`` or
``comparison_table(runs)``), read through ``long_format``: the same numbers as ``sweep.csv``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from workbench.figures.style import DOUBLE, colors, new_figure, save, styled
from workbench.runs.quality import EVALUATED
from workbench.runs.sweep import SEED_KEYS

METRIC_NAMES = {"rrse": "free-run RRSE", "nrmse": "free-run NRMSE", "one_step_rrse": "one-step RRSE"}


def _value(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def x_values(table: Any) -> tuple[str, dict[str, float], list[str] | None]:
    """(the swept key on the x axis, job -> x, tick labels or None): the first swept key that is not the
    seed at its real values, or (not numeric) the index of its sorted distinct values, labelled."""
    keys = [k for k in table.swept if k not in SEED_KEYS]
    if not keys:
        return "job", {r.job: float(i) for i, r in enumerate(table.rows)}, [r.job for r in table.rows]
    key = keys[0]
    raw = {r.job: r.overrides.get(key) for r in table.rows}
    nums = {j: _value(v) for j, v in raw.items()}
    if all(v is not None for v in nums.values()):
        return key, {j: float(v) for j, v in nums.items()}, None
    distinct = sorted({str(v) for v in raw.values()})
    return key, {j: float(distinct.index(str(v))) for j, v in raw.items()}, distinct


def _spans_decades(v: Sequence[float], decades: float) -> bool:
    v = [x for x in v if x > 0]
    return len(v) > 1 and math.log10(max(v) / min(v)) >= decades and min(v) > 0


#: the marker of a poor model's run (status ``poor``: :mod:`workbench.runs.quality`), open so that the
#: filled dots of the ``ok`` runs stay apart; a diverged run (no finite value) is a cross at the top edge
POOR_MARKER, DIVERGED_MARKER = "D", "x"


def _finite(r: dict[str, Any], metric: str) -> bool:
    return not r.get("diverged") and _value(r.get(metric)) is not None


def _draw_pipeline(
    a: Any, mine: Sequence[dict[str, Any]], xs: dict[str, float], color: str, p: str, metric: str
) -> None:
    """One pipeline's runs on one panel: ``ok`` runs as dots, poor ones as open diamonds, the mean ± std of
    both per x as a line (as ``sweep.csv`` counts them), diverged runs as crosses on the top edge."""
    pts = [(xs[r["job"]], float(r[metric]), r["status"] == "poor") for r in mine if _finite(r, metric)]
    ok = [(x, v) for x, v, poor in pts if not poor]
    poor = [(x, v) for x, v, bad in pts if bad]
    if ok:
        a.plot(*zip(*ok), "o", ms=2.5, color=color, alpha=0.45, mec="none")
    if poor:
        a.plot(*zip(*poor), POOR_MARKER, ms=3.5, color=color, mfc="none", mew=0.8, label=f"{p}: poor model")
    if pts:
        x = np.array([q[0] for q in pts])
        v = np.array([q[1] for q in pts])
        ux = np.unique(x)
        mean = np.array([v[x == u].mean() for u in ux])
        std = np.array([v[x == u].std(ddof=1) if (x == u).sum() > 1 else 0.0 for u in ux])
        a.errorbar(ux, mean, yerr=std, color=color, lw=1.0, capsize=2, label=p)
    div = sorted({xs[r["job"]] for r in mine if r.get("diverged")})
    if div:
        a.plot(
            div,
            [1.0] * len(div),
            DIVERGED_MARKER,
            color=color,
            ms=5,
            transform=a.get_xaxis_transform(),
            clip_on=False,
            label=f"{p}: diverged (no finite {METRIC_NAMES.get(metric, metric)}; × on the top edge)",
        )


@styled
def metric_figure(table: Any, metric: str = "rrse") -> Figure:
    """One panel per validation set: ``metric`` of each run (points) and its mean ± std per swept value
    (line, error bars) per pipeline, against the swept value; a log axis where the values span decades.

    Every evaluated run is drawn: a poor model (status ``poor``) as an open diamond, a diverged free run
    (no finite value) as a cross on the panel's top edge, each with its legend entry; failed runs have no
    value and are counted in the title."""
    key, xs, ticks = x_values(table)
    sets = list(table.sets) or [""]
    ncols = min(4, len(sets))
    nrows = math.ceil(len(sets) / ncols)
    fig, ax = new_figure(DOUBLE, 2.1 * nrows + 0.3, nrows, ncols, sharex=True)
    col = colors(list(table.pipelines))
    recs = [r for r in table.long_format([metric]) if r["status"] in EVALUATED]  # poor models are results too
    all_x = sorted(set(xs.values()))
    logx = ticks is None and all(x > 0 for x in all_x) and _spans_decades(all_x, 2.0)
    logy = _spans_decades([float(r[metric]) for r in recs if _finite(r, metric)], 1.5)
    for i, s in enumerate(sets):
        a = ax[i // ncols, i % ncols]
        for p in table.pipelines:
            _draw_pipeline(a, [r for r in recs if r["pipeline"] == p and r["set"] == s], xs, col[p], p, metric)
        a.set_title(s or "(no validation set)")
        if logx:
            a.set_xscale("log")
        if logy:
            a.set_yscale("log")
        if ticks is not None:
            a.set_xticks(range(len(ticks)), ticks, rotation=20, ha="right")
        if i // ncols == nrows - 1:
            a.set_xlabel(key)
        if i % ncols == 0:
            a.set_ylabel(METRIC_NAMES.get(metric, metric))
    for j in range(len(sets), nrows * ncols):
        ax[j // ncols, j % ncols].set_visible(False)
    handles: dict[str, Any] = {}
    for a in ax.flat:  # one key for every panel: the poor and diverged markers of a pipeline may be in any of them
        for h, lab in zip(*a.get_legend_handles_labels()):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="outside lower center", ncols=min(3, len(handles)))
    fig.suptitle(f"{METRIC_NAMES.get(metric, metric)} against {key} ({drawn_runs(table, recs, metric)})", fontsize=8)
    return fig


def drawn_runs(table: Any, recs: Sequence[dict[str, Any]], metric: str) -> str:
    """The title's count: the runs the figure draws (a value or a diverged marker of ``metric``), out of
    the table's runs when some are not drawn (failed, missing, without the metric), and their seeds."""
    jobs = {r["job"] for r in recs if r.get("diverged") or _value(r.get(metric)) is not None}
    seeds = {r.overrides.get("seed") for r in table.rows if r.job in jobs}
    of = f" of {len(table.rows)}" if len(jobs) < len(table.rows) else ""
    return f"{len(jobs)}{of} runs drawn; mean ± std over {len(seeds)} seed(s)"


def write_sweep_figures(
    table: Any, out: Path, metrics: Sequence[str] = ("rrse", "one_step_rrse"), formats: tuple[str, ...] = ("pdf", "png")
) -> list[Path]:
    """``sweep_<metric>`` for each metric into ``out``; returns the files."""
    files: list[Path] = []
    for m in metrics:
        files += save(metric_figure(table, m), out, f"sweep_{m}", formats)
    return files
