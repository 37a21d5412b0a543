"""Default blueprints, built by pure functions from a small layout description.

``run_blueprint(RunLayout)``: a tab per validation set (the measured loop and
every pipeline's loop overlaid in the F–x and F–v planes, the simulated output
and the errors over time, the inputs), a tab with each pipeline's bounding
structure and the loop inside it, a tab with the selection / cluster / training
views, and a tab with the summary and model documents.

``sweep_blueprint(SweepLayout)``: metrics against the swept parameter per
pipeline, and per validation set every run's loops and errors overlaid.

View and container ids are derived from their place in the tree (not random),
so the same inputs give the same blueprint, byte for byte.
"""
from __future__ import annotations

import uuid
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import rerun.blueprint as rrb

from workbench.tracking import paths as P

_NS = uuid.UUID("6b1f7e2c-3a51-4c1e-9a0e-6a1c2f0b9d11")
LOOP_BOUNDS = rrb.VisualBounds2D(x_range=[-1.2, 1.2], y_range=[-1.15, 1.42])


@dataclass(frozen=True)
class RunLayout:
    """What a run recording holds, as far as its blueprint cares."""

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


@dataclass(frozen=True)
class SweepLayout:
    runs: tuple[str, ...]
    pipelines: tuple[str, ...]
    sets: tuple[str, ...]
    metrics: tuple[str, ...]
    x_timeline: str
    x_label: str


def _fix_ids(node: Any, where: str = "root") -> Any:
    """Deterministic ids from the position in the tree (``uuid5``)."""
    node.id = uuid.uuid5(_NS, where)
    if isinstance(node, rrb.Container):
        for i, child in enumerate(node.contents or ()):
            _fix_ids(child, f"{where}/{i}")
    return node


def _panels(timeline: str) -> tuple[Any, ...]:
    return (rrb.BlueprintPanel(state="collapsed"), rrb.SelectionPanel(state="collapsed"),
            rrb.TimePanel(state="collapsed", timeline=timeline))


def loop_view(set_name: str, plane: str, pipelines: Sequence[str], name: str | None = None) -> rrb.Spatial2DView:
    who = [P.MEASURED, *pipelines]
    contents = [P.loop(set_name, plane, w) for w in who]
    contents += [f"{P.loop(set_name, plane, P.AXES)}/**", P.loop(set_name, plane, P.LEGEND)]
    return rrb.Spatial2DView(origin="/", contents=contents,
                             name=name or f"{set_name}: {plane.replace('-', '–')} loop (last cycle)",
                             visual_bounds=LOOP_BOUNDS, background=(24, 24, 28))


def _time_series(name: str, contents: Sequence[str], **kw: Any) -> rrb.TimeSeriesView:
    kw.setdefault("plot_legend", rrb.PlotLegend(corner="RightTop"))
    return rrb.TimeSeriesView(origin="/", contents=list(contents), name=name, **kw)


def set_tab(layout: RunLayout, set_name: str) -> rrb.Container:
    pipes = [p for p in layout.pipelines if set_name in layout.ok.get(p, ())]
    right = [
        _time_series(f"{set_name}: F measured vs free run [N]",
                     ([P.data_output(set_name)] if layout.data else []) + [P.simulated(p, set_name) for p in pipes]),
        _time_series(f"{set_name}: free-run error (measured − simulated) [N]", [P.error(p, set_name) for p in pipes]),
    ]
    if layout.data:
        right.append(_time_series(f"{set_name}: inputs", [f"{P.data_set(set_name)}/input/**"]))
    cols: list[Any] = []
    if layout.loops:
        cols.append(rrb.Vertical(loop_view(set_name, "F-x", pipes), loop_view(set_name, "F-v", pipes)))
    cols.append(rrb.Vertical(*right, row_shares=[3, 2, 2][:len(right)]))
    return rrb.Horizontal(*cols, column_shares=[2, 3][:len(cols)] if len(cols) == 2 else None, name=set_name)


def equilibria_tab(layout: RunLayout) -> rrb.Container:
    s = layout.loop_set
    views = []
    for p in layout.equilibria:
        contents = [f"{P.equilibria_root(p)}/**"]  # branches, axes and legend
        if s is not None and layout.loops:
            contents += [P.loop(s, "F-v", P.MEASURED)] + ([P.loop(s, "F-v", p)] if s in layout.ok.get(p, ()) else [])
        views.append(rrb.Spatial2DView(origin="/", contents=contents, visual_bounds=LOOP_BOUNDS,
                                       background=(24, 24, 28),
                                       name=f"{p}: bounding structure H (v–F, thick = stable) + {s} loop"))
    return rrb.Grid(*views, grid_columns=min(3, max(1, len(views))), name="bounding structures")


def selection_tab(layout: RunLayout) -> rrb.Container:
    cols: list[Any] = []
    for p in layout.selection:
        cols.append(rrb.Vertical(
            rrb.BarChartView(origin=P.selection_err_log10(p), name=f"{p}: log10 ERR per selected term (selection order)",
                             plot_legend=rrb.PlotLegend(visible=False)),
            _time_series(f"{p}: information criterion vs number of terms", [P.selection_criterion(p), P.selection_chosen(p)]),
            name=p))
        if p in layout.clusters:
            cols.append(_time_series(f"{p}: cluster coefficients Σ over the nested models (grey = spurious)",
                                     [f"{P.cluster_coefficients(p)}/**"]))
    for p in layout.training:
        cols.append(_time_series(f"{p}: training loss per epoch (MSE, normalised)", [f"{P.training_loss(p)}/**"]))
    return rrb.Horizontal(*cols, name="selection & training")


def documents_tab(layout: RunLayout) -> rrb.Container:
    models = [rrb.TextDocumentView(origin=P.model(p), name=f"model: {p}") for p in layout.pipelines]
    return rrb.Horizontal(rrb.TextDocumentView(origin=P.SUMMARY, name="summary"),
                          rrb.Tabs(*models, name="models") if models else rrb.Vertical(),
                          column_shares=[1, 1], name="summary & models")


def run_blueprint(layout: RunLayout, active_tab: int | None = None) -> rrb.Blueprint:
    """The default blueprint of a run recording (pure: same layout, same blueprint)."""
    tabs: list[Any] = [set_tab(layout, s) for s in layout.sets]
    if layout.equilibria:
        tabs.append(equilibria_tab(layout))
    if layout.selection or layout.training:
        tabs.append(selection_tab(layout))
    tabs.append(documents_tab(layout))
    active = layout.sets.index(layout.loop_set) if layout.loop_set in layout.sets else 0
    active = active if active_tab is None else active_tab
    root = _fix_ids(rrb.Tabs(*tabs, active_tab=active))
    return rrb.Blueprint(root, *_panels(P.SAMPLE), auto_layout=False, auto_views=False)


# -- sweep -------------------------------------------------------------------------

def sweep_blueprint(layout: SweepLayout, active_tab: int = 0) -> rrb.Blueprint:
    """Metrics vs the swept parameter (a column per metric, a view per set), then per set the runs overlaid."""
    metric_cols = []
    for m in layout.metrics:
        views = [_time_series(f"{m} on {s} vs {layout.x_label}", [f"/metrics/{P._p(m)}/{P._p(s)}/**"],
                              plot_legend=rrb.PlotLegend(corner="LeftTop")) for s in layout.sets]
        metric_cols.append(rrb.Vertical(*views, name=m))
    tabs: list[Any] = [rrb.Horizontal(*metric_cols, name="metrics vs " + layout.x_label)]
    for s in layout.sets:
        cols = []
        for p in layout.pipelines:
            loops = [P.run_loop(r, s, "F-x", p) for r in layout.runs]
            loops += [P.run_loop(r, s, "F-x", P.MEASURED) for r in layout.runs[:1]]
            loops += [f"{P.loop(s, 'F-x', P.AXES)}/**", P.loop(s, "F-x", P.LEGEND)]
            cols.append(rrb.Vertical(
                rrb.Spatial2DView(origin="/", contents=loops, visual_bounds=LOOP_BOUNDS, background=(24, 24, 28),
                                  name=f"{p} on {s}: F–x loops of every run"),
                _time_series(f"{p} on {s}: free-run error [N] of every run",
                             [P.run_error(r, s, p) for r in layout.runs]), name=p))
        tabs.append(rrb.Horizontal(*cols, name=f"runs on {s}"))
    tabs.append(rrb.TextDocumentView(origin=P.SUMMARY, name="sweep summary"))
    root = _fix_ids(rrb.Tabs(*tabs, active_tab=active_tab))
    return rrb.Blueprint(root, *_panels(P.SAMPLE), auto_layout=False, auto_views=False)
