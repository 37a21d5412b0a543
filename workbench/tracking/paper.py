"""Recording of ``experiments/bounding_structure.py``: the paper's examples and model (19).

Entities::

    /paper/<example>/H/<branch>            bounding structure H in the x–y plane (LineStrips2D)
    /paper/<example>/loops/omega_<ω>       the free-run loop for x = sin(ωk) (last cycle)
    /paper/model_19/H/<branch>/{stable,unstable}   H of model (19) in the v–F plane at fixed E
    /paper/model_19/family/<value>         loops (x–F, last cycle) with one parameter varied (Fig. 9(b))
    /paper/summary                         the markdown report
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from workbench.analysis.hysteresis import last_cycle
from workbench.tracking import paths as P
from workbench.tracking.blueprint import _fix_ids, _panels, _tab_index
from workbench.tracking.frame import BACKGROUND, frame_layout, log_plane_frame, plane_transform
from workbench.tracking.options import APPLICATION_ID, TrackingOptions
from workbench.tracking.recording import _display_scale, _strip, branch_strips, save_atomically
from workbench.tracking.style import BRANCH_COLORS, CLUSTER_PALETTE, MEASURED_COLOR, UNSTABLE_ALPHA, _rgba, viewer_safe

ROOT = "/paper"


def example_legend(ex: Any) -> list[tuple[str, Sequence[int]]]:
    """Legend entries (label, RGB) of a paper example's view: the bounding structure's branches, then each
    loop by its frequency ω (rad/s).
    """
    colors = [CLUSTER_PALETTE[i % len(CLUSTER_PALETTE)] for i in range(len(ex.loops))]
    return [(f"H {b}", BRANCH_COLORS[b]) for b in ex.structure.branches] + [
        (f"loop ω = {lp.omega:g}", c) for lp, c in zip(ex.loops, colors)
    ]


def model19_legend(r: Any) -> list[tuple[str, Sequence[int]]]:
    """Legend entries (label, RGB) of model (19)'s bounding-structure view: one per branch."""
    return [(f"H {b} (thin: unstable)", BRANCH_COLORS[b]) for b in r.structure.branches]


def family_legend(r: Any) -> list[tuple[str, Sequence[int]]]:
    """Legend entries (label, RGB) of the parameter-family view: the measured loop, then one per value of
    the varied parameter θ[``family_term``].
    """
    colors = [CLUSTER_PALETTE[i % len(CLUSTER_PALETTE)] for i in range(len(r.family_values))]
    return [("measured", MEASURED_COLOR)] + [
        (f"θ[{r.family_term}] = {v:g}", c) for v, c in zip(r.family_values, colors)
    ]


def _bounds(legend: Sequence[tuple[str, Sequence[int]]]) -> rrb.VisualBounds2D:
    return frame_layout([n for n, _ in legend]).bounds()


def _e(*parts: Any) -> str:
    return "/".join([ROOT, *(rr.escape_entity_path_part(str(p)) for p in parts)])


def log_example(rec: rr.RecordingStream, ex: Any) -> None:
    """H and the loops of one example; displayed so that H's extent fills the view."""
    root = _e(ex.name)
    H = ex.structure
    ys = np.concatenate([np.ravel(b.y) for b in H.branches.values()])
    sy = _display_scale(ys[np.isfinite(ys)])
    rec.log(root, plane_transform(1.0, sy), static=True)
    colors = {lp.omega: CLUSTER_PALETTE[i % len(CLUSTER_PALETTE)] for i, lp in enumerate(ex.loops)}
    log_plane_frame(rec, root, 1.0, sy, "x̄", "ȳ", example_legend(ex))
    for name, br in H.branches.items():
        strips = branch_strips(ex.x_grid, br.y, br.stable, True, clip=np.inf)
        rec.log(
            _e(ex.name, "H", name),
            rr.LineStrips2D(
                strips, colors=[_rgba(BRANCH_COLORS[name])] * len(strips), radii=[0.012 * min(1.0, sy)] * len(strips)
            ),
            static=True,
        )
    for lp in ex.loops:
        cyc = last_cycle(lp.u[:, 0])
        rec.log(
            _e(ex.name, "loops", f"omega_{lp.omega:g}"),
            rr.LineStrips2D(
                [_strip(lp.u[cyc, 0], lp.y[cyc])], colors=[_rgba(colors[lp.omega])], radii=[0.006 * min(1.0, sy)]
            ),
            static=True,
        )


def log_model_19(rec: rr.RecordingStream, r: Any, bundle: Any) -> None:
    """H of model (19) over v at fixed E (stable thick, unstable thin) and the Fig. 9(b) loop family."""
    root = _e("model_19", "H")
    sy = 1.2
    rec.log(root, plane_transform(1.0, sy), static=True)
    log_plane_frame(rec, root, 1.0, sy, "v̄ (normalised)", "F̄ (normalised)", model19_legend(r))
    col = r.structure.input_names.index("x2")
    for name, br in r.structure.branches.items():
        g = br.points[:, col]
        for part in P.BRANCH_PARTS:
            strips = branch_strips(g, br.y, br.stable, part == "stable", clip=3.0 * sy)
            if strips:
                c = _rgba(BRANCH_COLORS[name], 255 if part == "stable" else UNSTABLE_ALPHA)
                rec.log(
                    _e("model_19", "H", name, part),
                    rr.LineStrips2D(
                        strips,
                        colors=[c] * len(strips),
                        radii=[(0.012 if part == "stable" else 0.004) * sy] * len(strips),
                    ),
                    static=True,
                )
    if r.family is None or r.family_set not in bundle.validation:
        return
    ds = bundle.validation[r.family_set]
    x = ds.aux["x"]
    cyc = last_cycle(x)
    fam_root = _e("model_19", "family")
    sx, sy2 = _display_scale(x[cyc]), _display_scale(np.concatenate([ds.output[cyc], np.ravel(r.family[:, cyc])]))
    rec.log(fam_root, plane_transform(sx, sy2), static=True)
    colors = [CLUSTER_PALETTE[i % len(CLUSTER_PALETTE)] for i in range(len(r.family_values))]
    log_plane_frame(rec, fam_root, sx, sy2, "x (normalised)", "F (normalised)", family_legend(r))
    rec.log(
        _e("model_19", "family", "measured"),
        rr.LineStrips2D([_strip(x[cyc], ds.output[cyc])], colors=[_rgba(MEASURED_COLOR)], radii=[0.006 * sy2]),
        static=True,
    )
    for v, y, c in zip(r.family_values, r.family, colors):
        rec.log(
            _e("model_19", "family", f"{v:g}"),
            rr.LineStrips2D([_strip(x[cyc], y[cyc])], colors=[_rgba(c)], radii=[0.005 * sy2]),
            static=True,
        )


def paper_blueprint(examples: Sequence[Any], model19: Any = None, active_tab: int | str | None = None) -> rrb.Blueprint:
    """A tab per example, model (19)'s tab and the report; ``active_tab`` (index or name; ValueError listing
    the names otherwise) the one the viewer opens on (default: the first)."""
    tabs = [
        rrb.Spatial2DView(
            origin="/",
            contents=[f"{_e(ex.name)}/**"],
            name=f"{ex.name.replace('_', ' ')}: H and loops",
            visual_bounds=_bounds(example_legend(ex)),
            background=BACKGROUND,
        )
        for ex in examples
    ]
    h_legend = model19_legend(model19) if model19 is not None else []
    fam_legend = family_legend(model19) if model19 is not None and model19.family is not None else []
    tabs.append(
        rrb.Horizontal(
            rrb.Spatial2DView(
                origin="/",
                contents=[f"{_e('model_19', 'H')}/**"],
                name="model (19): H over v (E fixed)",
                visual_bounds=_bounds(h_legend),
                background=BACKGROUND,
            ),
            rrb.Spatial2DView(
                origin="/",
                contents=[f"{_e('model_19', 'family')}/**"],
                name="model (19): loop family (Fig. 9(b))",
                visual_bounds=_bounds(fam_legend),
                background=BACKGROUND,
            ),
            name="model (19)",
        )
    )
    tabs.append(rrb.TextDocumentView(origin=_e("summary"), name="report"))
    return rrb.Blueprint(
        _fix_ids(rrb.Tabs(*tabs, name="bounding structures", active_tab=_tab_index(tabs, active_tab, 0))),
        *_panels(P.SAMPLE),
    )


def write_paper_recording(
    examples: Sequence[Any],
    model19: Any,
    bundle: Any,
    path: str | os.PathLike[str],
    markdown: str,
    options: TrackingOptions | None = None,
) -> Path:
    """Write the bounding-structure reproduction to ``path`` (atomically)."""
    opts = options or TrackingOptions()

    def fill(rec: rr.RecordingStream) -> None:
        for ex in examples:
            log_example(rec, ex)
        log_model_19(rec, model19, bundle)
        rec.log(_e("summary"), rr.TextDocument(viewer_safe(markdown), media_type=rr.MediaType.MARKDOWN), static=True)

    return save_atomically(
        Path(path),
        opts.application_id or APPLICATION_ID,
        "bounding-structure",
        paper_blueprint(examples, model19, opts.active_tab),
        fill,
    )


__all__ = ["write_paper_recording"]
