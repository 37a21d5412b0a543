"""Default blueprints, built by pure functions from a small layout description.

(About 400 lines: one pure function per tab of the run and sweep recordings, and the layout records they read.)

``run_blueprint(RunLayout)``: a tab per validation set (a loop view per loop
pair of the data — the measured loop and every bounded pipeline's loop overlaid —,
the measured and simulated output and the errors over time with fixed y ranges
from the bounded runs, a view per input/recorded channel), a tab with each
pipeline's bounding structure and the loop inside it, a tab with the selection /
cluster / training views, and a tab with the summary and model documents.

``sweep_blueprint(SweepLayout)``: metrics against the swept parameter (a row per
metric, a view per set), and per validation set every run's loops and errors
overlaid, a column per pipeline.

Legends: the time-series legend sits in the top-right corner above the data (the
fixed range leaves it room, :func:`workbench.tracking.ranges.with_legend_room`);
the 2-D views' legends are logged right of the data (:mod:`workbench.tracking.frame`).

View and container ids are derived from their place in the tree (not random),
so the same inputs give the same blueprint, byte for byte.
"""

from __future__ import annotations

import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import rerun.blueprint as rrb

from workbench.tracking import paths as P
from workbench.tracking import ranges as R
from workbench.tracking.frame import BACKGROUND, frame_layout
from workbench.tracking.validation import validation_tab

_NS = uuid.UUID("6b1f7e2c-3a51-4c1e-9a0e-6a1c2f0b9d11")
Bounds = tuple[float, float, float, float]  # x0, x1, y0, y1 (display, y down)

# nominal geometry (logical px) of the README's 1600×900 screenshots: what a legend's share of a plot is
# estimated from (a bigger window leaves the legend more room, never less)
CONTENT_PX = 810.0  # window minus the top bar, the tab bar and the collapsed time panel
VIEW_CHROME_PX = 46.0  # a view's title bar and its x-axis labels
RUN_ROWS = (4, 3, 2)  # output, error, channels in a set tab's right column, at least (legends of ~10 and ~8 entries)
#: the share of a time-series plot's height the viewer gives its legend at most (measured: ~0.78); a longer legend
#: is cut off, so a view with more entries gets the height they need (:func:`right_column_px`)
LEGEND_FIT = 0.75
#: the least height of the channels' row beside a tall output view (logical px)
MIN_CHANNEL_PX = 120.0
WINDOW_PX = 1600.0  # the screenshots' window width
Y_AXIS_PX = 60.0  # a time-series view's y-axis labels and frame
#: the longest view title that the 1600×900 screens show whole in a view a third of the window wide; what
#: does not fit (the plane, "thick = stable", the loop's set) is said by the legend and the series names
TITLE_MAX = 40
#: a run recording's tabs besides one per validation set (each present when the run has its content) and
#: the compensation experiment's ``"compensation: <demand>"`` tabs
BOUNDING_TAB, VALIDATION_TAB, SELECTION_TAB, DOCUMENTS_TAB = (
    "bounding structures",
    "model validation",
    "selection & training",
    "summary & models",
)
RUN_TABS = (BOUNDING_TAB, VALIDATION_TAB, SELECTION_TAB, DOCUMENTS_TAB)
COMPENSATION_TAB_PREFIX = "compensation: "


def known_tab(name: str, sets: Sequence[str]) -> bool:
    """Whether a run with validation sets ``sets`` can have a tab called ``name`` (before it is computed:
    which tabs it has depends on its results, :func:`run_blueprint` checks the name against them)."""
    return name in sets or name in RUN_TABS or name.startswith(COMPENSATION_TAB_PREFIX)


def bounds_of(frame: Any) -> Bounds:
    """A :class:`workbench.tracking.frame.Frame`'s view bounds as a plain tuple."""
    return tuple(frame.extent())  # type: ignore[return-value]


def _vb(bounds: Bounds | None) -> rrb.VisualBounds2D:
    if bounds is None:
        return frame_layout(["x" * 14]).bounds()
    return rrb.VisualBounds2D(x_range=[bounds[0], bounds[1]], y_range=[bounds[2], bounds[3]])


@dataclass(frozen=True)
class PlaneView:
    """One loop view of a set: the plane's entity name, the title, whose curves it overlays, bounds."""

    plane: str
    title: str
    curves: tuple[str, ...] = ()
    bounds: Bounds | None = None


@dataclass(frozen=True)
class RunLayout:
    """What a run recording holds, as far as its blueprint cares (plain data: same layout, same blueprint).

    ``planes``: per set the loop views (default: the damper's F–x and F–v with every pipeline);
    ``ranges``: fixed y ranges of ``"<set>/output"`` and ``"<set>/error"`` (from the bounded runs);
    ``diverged``: per set the pipelines whose free run diverged (their markers join the views);
    ``channels``: per set (entity, title) of every input/recorded channel view;
    ``output_label``: per set ``"F [N]"``; ``equilibria_planes``/``equilibria_bounds`` per pipeline.
    """

    pipelines: tuple[str, ...]
    sets: tuple[str, ...]
    ok: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # pipeline -> sets it was simulated on
    loop_set: str | None = None
    equilibria: tuple[str, ...] = ()
    selection: tuple[str, ...] = ()
    clusters: tuple[str, ...] = ()
    training: tuple[str, ...] = ()
    loops: bool = True
    data: bool = True
    planes: Mapping[str, tuple[PlaneView, ...]] = field(default_factory=dict)
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    diverged: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    channels: Mapping[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)
    output_label: Mapping[str, str] = field(default_factory=dict)
    equilibria_planes: Mapping[str, str] = field(default_factory=dict)
    equilibria_bounds: Mapping[str, Bounds] = field(default_factory=dict)
    n_clusters: Mapping[str, int] = field(default_factory=dict)
    unrefined: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # set -> refined pipelines (overlay)
    lengths: Mapping[str, int] = field(default_factory=dict)  # set -> samples (the x range of its time series)
    legend_chars: Mapping[str, int] = field(default_factory=dict)  # set -> longest legend entry of its series
    sem: tuple[str, ...] = ()  # pipelines with a simulation-error selection history
    residual_views: Mapping[str, tuple[tuple[str, str], ...]] = field(default_factory=dict)  # "<pipe>: <pred>"
    k_step_sets: tuple[str, ...] = ()  # sets with an RRSE-against-k curve
    k_step_ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)


@dataclass(frozen=True)
class SweepLayout:
    """What a sweep recording holds: run ids, pipelines, sets, metrics; the x timeline and its label;
    per set the loop plane shown; fixed ranges (``"<metric>/<set>"``, ``"error/<set>/<pipeline>"``);
    the number of legend entries of each error view; the loop views' bounds per ``"<set>/<pipeline>"``; per
    set the last sample of its records (the error views' x range)."""

    runs: tuple[str, ...]
    pipelines: tuple[str, ...]
    sets: tuple[str, ...]
    metrics: tuple[str, ...]
    x_timeline: str
    x_label: str
    planes: Mapping[str, str] = field(default_factory=dict)
    ranges: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    x_range: tuple[int, int] | None = None
    metric_labels: Mapping[str, str] = field(default_factory=dict)
    metric_rows: Mapping[str, int] = field(default_factory=dict)
    error_rows: Mapping[str, int] = field(default_factory=dict)
    record_ends: Mapping[str, int] = field(default_factory=dict)  # set -> last sample (its error views' x range)
    loop_bounds: Mapping[str, Bounds] = field(default_factory=dict)
    diverged: Mapping[str, tuple[str, ...]] = field(default_factory=dict)  # "<set>/<pipeline>" -> run ids


def _fix_ids(node: Any, where: str = "root") -> Any:
    """Deterministic ids from the position in the tree (``uuid5``)."""
    node.id = uuid.uuid5(_NS, where)
    if isinstance(node, rrb.Container):
        for i, child in enumerate(node.contents or ()):
            _fix_ids(child, f"{where}/{i}")
    return node


def _panels(timeline: str) -> tuple[Any, ...]:
    return (
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="collapsed", timeline=timeline),
    )


def plot_px(share: float, total: float) -> float:
    """Nominal plot height of a view taking ``share`` of ``total`` rows of the content area."""
    return max(60.0, CONTENT_PX * share / total - VIEW_CHROME_PX)


def legend_view_px(rows: int) -> float:
    """The height (logical px) of a time-series view whose legend of ``rows`` entries fits its plot."""
    return (rows * R.LEGEND_ROW_PX + R.LEGEND_PAD_PX) / LEGEND_FIT + VIEW_CHROME_PX


def right_column_px(out_rows: int, err_rows: int, n_views: int) -> list[float]:
    """Heights (logical px, used as row shares) of a set tab's right column: the output view, the error view and,
    when ``n_views`` is 3, the channels' row — :data:`RUN_ROWS` of the content height, the first two raised to fit
    legends of ``out_rows`` and ``err_rows`` entries (:func:`legend_view_px`), the channels keeping what is left
    (at least :data:`MIN_CHANNEL_PX`)."""
    base = RUN_ROWS[:n_views]
    px = [CONTENT_PX * b / sum(base) for b in base]
    px[0], px[1] = max(px[0], legend_view_px(out_rows)), max(px[1], legend_view_px(err_rows))
    if n_views == 3:
        px[2] = max(MIN_CHANNEL_PX, CONTENT_PX - px[0] - px[1])
    return px


def loop_view(
    set_name: str, plane: str, pipelines: Sequence[str], name: str | None = None, bounds: Bounds | None = None
) -> rrb.Spatial2DView:
    """The 2-D view of one loop plane: the measured loop, each of ``pipelines``' loops, the axes and the
    legend, within ``bounds`` (display units; None: rerun's own fit).
    """
    who = [P.MEASURED, *pipelines]
    contents = [P.loop(set_name, plane, w) for w in who]
    contents += [f"{P.loop(set_name, plane, P.AXES)}/**", P.loop(set_name, plane, P.LEGEND)]
    return rrb.Spatial2DView(
        origin="/",
        contents=contents,
        name=name or f"{plane.replace('-', '–')} loop (last cycle)",
        visual_bounds=_vb(bounds),
        background=BACKGROUND,
    )


def time_series(
    name: str,
    contents: Sequence[str],
    y_range: tuple[float, float] | None = None,
    px: float | None = None,
    legend: bool = True,
    x_range: tuple[int, int] | None = None,
    rows: int | None = None,
) -> rrb.TimeSeriesView:
    """A time-series view with its legend in the top-right corner. With ``y_range`` the y axis is fixed
    to it, extended at the top so that a legend of ``rows`` entries (default: one per content entry) in
    a plot ``px`` high sits above the data (:func:`workbench.tracking.ranges.with_legend_room`);
    ``x_range`` fixes the x axis (sequence values)."""
    kw: dict[str, Any] = {"plot_legend": rrb.PlotLegend(corner="RightTop", visible=legend)}
    if y_range is not None:
        lo, hi = y_range
        if legend and px is not None:
            lo, hi = R.with_legend_room(lo, hi, len(contents) if rows is None else rows, px)
        kw["axis_y"] = rrb.ScalarAxis(range=(float(lo), float(hi)), zoom_lock=False)
    if x_range is not None:
        kw["axis_x"] = rrb.TimeAxis(
            view_range=rrb.TimeRange(
                start=rrb.TimeRangeBoundary.absolute(seq=x_range[0]), end=rrb.TimeRangeBoundary.absolute(seq=x_range[1])
            )
        )
    return rrb.TimeSeriesView(origin="/", contents=list(contents), name=name, **kw)


def _planes_of(layout: RunLayout, set_name: str, pipes: Sequence[str]) -> tuple[PlaneView, ...]:
    if set_name in layout.planes:
        return tuple(
            PlaneView(v.plane, v.title, tuple(p for p in v.curves if p in pipes), v.bounds)
            for v in layout.planes[set_name]
        )
    return tuple(PlaneView(pl, f"{pl.replace('-', '–')} loop (last cycle)", tuple(pipes)) for pl in P.PLANES)


def set_tab(layout: RunLayout, set_name: str) -> rrb.Container:
    """One validation set: its loop views (left; their legends key every curve's colour), the measured
    output and the free runs, the free-run errors and the channels (right). The tab's name is the set, so
    the views' titles leave it out. The output and error views keep their legends in the top-right corner,
    the x axis extended past the record's end so that they sit beside the data, not on it
    (:func:`workbench.tracking.ranges.with_legend_room_right`)."""
    pipes = [p for p in layout.pipelines if set_name in layout.ok.get(p, ())]
    div = [p for p in layout.diverged.get(set_name, ()) if p in pipes]
    out_label = layout.output_label.get(set_name, "output")
    out_contents = ([P.data_output(set_name)] if layout.data else []) + [P.simulated(p, set_name) for p in pipes]
    out_contents += [P.diverged(P.simulated(p, set_name)) for p in div]
    out_contents += [P.unrefined(p, set_name) for p in layout.unrefined.get(set_name, ()) if p in pipes]
    err_contents = [P.error(p, set_name) for p in pipes] + [P.diverged(P.error(p, set_name)) for p in div]
    planes = _planes_of(layout, set_name, pipes) if layout.loops else ()
    n = layout.lengths.get(set_name)
    width = WINDOW_PX * (0.6 if planes else 1.0) - Y_AXIS_PX  # the right column: 3 of 5 shares beside loops
    # the whole record, not the window around the time cursor, and room at its right for the legend
    xr = (0, R.with_legend_room_right(n - 1, layout.legend_chars.get(set_name, 0), width)) if n else None
    record = (0, n - 1) if n else None  # the channels' views: no legend, the record alone
    right: list[Any] = [
        time_series(
            f"{out_label}: measured and free run", out_contents, layout.ranges.get(f"{set_name}/output"), x_range=xr
        ),
        time_series(f"{out_label}: free-run error", err_contents, layout.ranges.get(f"{set_name}/error"), x_range=xr),
    ]
    if layout.data:
        chans = layout.channels.get(set_name)
        if chans:
            right.append(
                rrb.Horizontal(*[time_series(title, [ent], legend=False, x_range=record) for ent, title in chans])
            )
        else:
            right.append(time_series("inputs", [f"{P.data_set(set_name)}/input/**"], x_range=xr))
    cols: list[Any] = []
    if layout.loops:
        views = [loop_view(set_name, v.plane, v.curves, v.title, v.bounds) for v in planes]
        if views:
            cols.append(rrb.Vertical(*views))
    cols.append(rrb.Vertical(*right, row_shares=right_column_px(len(out_contents), len(err_contents), len(right))))
    return rrb.Horizontal(*cols, column_shares=[2, 3][: len(cols)] if len(cols) == 2 else None, name=set_name)


def equilibria_tab(layout: RunLayout) -> rrb.Container:
    """Per pipeline its bounding structure H with the measured loop of the loop set and the model's own
    loop in the same plane (scales, ticks and the legend logged under the pipeline's equilibria root)."""
    s = layout.loop_set
    views = []
    for p in layout.equilibria:
        plane = layout.equilibria_planes.get(p, "F-v")
        contents = [f"{P.equilibria_root(p)}/**"]  # branches, axes and legend
        if s is not None and layout.loops:
            contents += [P.loop(s, plane, P.MEASURED)] + ([P.loop(s, plane, p)] if s in layout.ok.get(p, ()) else [])
        views.append(
            rrb.Spatial2DView(
                origin="/",
                contents=contents,
                visual_bounds=_vb(layout.equilibria_bounds.get(p)),
                background=BACKGROUND,
                name=f"{p}: bounding structure H",
            )
        )
    return rrb.Grid(*views, grid_columns=min(3, max(1, len(views))), name=BOUNDING_TAB)


def selection_tab(layout: RunLayout) -> rrb.Container:
    """The structure-selection tab: per selecting pipeline of ``layout`` its log10 ERR per term and its
    criterion curve with the chosen size (and the SEM history or cluster coefficients where recorded).
    """
    cols: list[Any] = []
    for p in layout.selection:
        cols.append(
            rrb.Vertical(
                rrb.BarChartView(
                    origin=P.selection_err_log10(p),
                    name=f"{p}: log10 ERR per term",
                    plot_legend=rrb.PlotLegend(visible=False),
                ),
                time_series(
                    f"{p}: criterion vs terms",
                    [P.selection_criterion(p), P.selection_chosen(p)],
                    layout.ranges.get(f"selection/{p}"),
                    plot_px(1, 2),
                ),
                name=p,
            )
        )
        if p in layout.clusters:
            cols.append(
                time_series(
                    f"{p}: Σ cluster coefficients",
                    [f"{P.cluster_coefficients(p)}/**"],
                    layout.ranges.get(f"clusters/{p}"),
                    plot_px(1, 1),
                    rows=layout.n_clusters.get(p, 1),
                )
            )
    for p in layout.sem:
        cols.append(
            rrb.Vertical(
                time_series(
                    f"{p}: free-run MSE per sem step",
                    [f"{P.sem_history(p)}/**"],
                    None,
                    plot_px(1, 2),
                    rows=4,
                ),
                rrb.TextDocumentView(origin=P.sem_history(p, "table"), name=f"{p}: terms added and pruned"),
                name=p,
            )
        )
    for p in layout.training:
        cols.append(
            time_series(
                f"{p}: training loss (MSE)",
                [f"{P.training_loss(p)}/**"],
                layout.ranges.get(f"training/{p}"),
                plot_px(1, 1),
                rows=2,
            )
        )
    return rrb.Horizontal(*cols, name=SELECTION_TAB)


def documents_tab(layout: RunLayout) -> rrb.Container:
    """The documents tab: the comparison summary beside a tab of each pipeline's model equation."""
    models = [rrb.TextDocumentView(origin=P.model(p), name=f"model: {p}") for p in layout.pipelines]
    return rrb.Horizontal(
        rrb.TextDocumentView(origin=P.SUMMARY, name="summary"),
        rrb.Tabs(*models, name="models") if models else rrb.Vertical(),
        column_shares=[1, 1],
        name=DOCUMENTS_TAB,
    )


def _tab_index(tabs: Sequence[Any], active: int | str | None, default: int) -> int:
    """``active`` as an index into ``tabs`` (a tab name or an index); ValueError naming the choices."""
    if active is None:
        return default
    names = [t.name for t in tabs]
    if isinstance(active, str):
        if active not in names:
            raise ValueError(f"tracking.active_tab={active!r} is not a tab of this recording; tabs: {names}")
        return names.index(active)
    if not 0 <= int(active) < len(tabs):
        raise ValueError(f"tracking.active_tab={active!r} out of range: {len(tabs)} tabs {names}")
    return int(active)


def run_blueprint(
    layout: RunLayout, active_tab: int | str | None = None, extra_tabs: Sequence[Any] = ()
) -> rrb.Blueprint:
    """The default blueprint of a run recording (pure: same layout, same blueprint); ``extra_tabs`` (the
    compensation experiment's) go before the documents."""
    tabs: list[Any] = [set_tab(layout, s) for s in layout.sets]
    if layout.equilibria:
        tabs.append(equilibria_tab(layout))
    validation = validation_tab(layout.residual_views, layout.k_step_sets, layout.k_step_ranges)
    if validation is not None:
        tabs.append(validation)
    if layout.selection or layout.training or layout.sem:
        tabs.append(selection_tab(layout))
    tabs += list(extra_tabs)
    tabs.append(documents_tab(layout))
    default = layout.sets.index(layout.loop_set) if layout.loop_set in layout.sets else 0
    root = _fix_ids(rrb.Tabs(*tabs, active_tab=_tab_index(tabs, active_tab, default)))
    return rrb.Blueprint(root, *_panels(P.SAMPLE), auto_layout=False, auto_views=False)


# -- sweep -------------------------------------------------------------------------

MAX_SWEEP_LEGEND = 8  # more runs than this: the error views hide their legend (the loop view above keys them)


def _metric_title(title: str, layout: SweepLayout) -> str:
    """A metric view's title with the x axis's example (``#200=0.2``) where it fits in :data:`TITLE_MAX`
    (the tab's name states the factor in any case)."""
    if layout.x_label == layout.x_timeline:
        return title
    full = f"{title} ({layout.x_label})"
    return full if len(full) <= TITLE_MAX else title


def sweep_blueprint(layout: SweepLayout, active_tab: int | str = 0) -> rrb.Blueprint:
    """Metrics vs the swept parameter (a row per metric, a view per set), then per set the runs overlaid:
    per pipeline the loops of every run and their free-run errors."""
    rows = []
    for m in layout.metrics:
        views = [
            time_series(
                _metric_title(f"{s}: {layout.metric_labels.get(m, m)}", layout),
                [f"/metrics/{P._p(m)}/{P._p(s)}/**"],
                layout.ranges.get(f"{m}/{s}"),
                plot_px(1, len(layout.metrics)),
                x_range=layout.x_range,
                rows=layout.metric_rows.get(f"{m}/{s}"),
            )
            for s in layout.sets
        ]
        rows.append(rrb.Horizontal(*views, name=m))
    tabs: list[Any] = [rrb.Vertical(*rows, name="metrics vs " + layout.x_timeline)]
    for s in layout.sets:
        plane = layout.planes.get(s, "F-x")
        y, x = plane.split("-", 1) if "-" in plane else (plane, "")
        cols = []
        for p in layout.pipelines:
            loops = [P.run_loop(r, s, plane, p) for r in layout.runs]
            loops += [P.run_loop(r, s, plane, P.MEASURED) for r in layout.runs[:1]]
            loops += [f"{P.loop(s, plane, P.AXES)}/**", P.loop_legend(s, plane, p)]
            n = layout.error_rows.get(f"{s}/{p}", len(layout.runs))
            errs = [P.run_error(r, s, p) for r in layout.runs]
            errs += [P.diverged(P.run_error(r, s, p)) for r in layout.diverged.get(f"{s}/{p}", ())]
            cols.append(
                rrb.Vertical(
                    rrb.Spatial2DView(
                        origin="/",
                        contents=loops,
                        visual_bounds=_vb(layout.loop_bounds.get(f"{s}/{p}")),
                        background=BACKGROUND,
                        name=f"{p}: {y}–{x} loops",
                    ),
                    time_series(
                        f"{p}: free-run error{layout.metric_labels.get('error/' + s, '')}",
                        errs,
                        layout.ranges.get(f"error/{s}/{p}"),
                        plot_px(1, 2),
                        legend=n <= MAX_SWEEP_LEGEND,
                        x_range=(0, layout.record_ends[s]) if s in layout.record_ends else None,
                    ),
                    name=p,
                )
            )
        tabs.append(rrb.Horizontal(*cols, name=f"runs on {s}"))
    tabs.append(rrb.TextDocumentView(origin=P.SUMMARY, name="sweep summary"))
    root = _fix_ids(rrb.Tabs(*tabs, active_tab=_tab_index(tabs, active_tab, 0)))
    return rrb.Blueprint(root, *_panels(P.SAMPLE), auto_layout=False, auto_views=False)
