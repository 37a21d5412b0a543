"""Recording views of the compensation experiment: per demand, the desired force F_d against the achieved
forces, the commands against E_ref, and the F–v loops (docs/design.md, "Control").

Entities under ``/compensation/<demand>/``: ``force/<controller>``, ``command/<controller>``,
``loop/<controller>`` (a 2-D strip of the last ``LOOP_SAMPLES`` samples), where a controller is
``<pipeline> (<mode>)`` or a baseline; the target is ``force/target`` and the reference ``command/E_ref``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from workbench.tracking import blueprint as bp
from workbench.tracking.frame import frame_layout, log_plane_frame, plane_transform
from workbench.tracking.style import LOOP_RADIUS, MEASURED_COLOR, _rgba, _series, _style

ROOT = "/compensation"
#: samples of the F–v loop view (the sine demand: one period at 1 Hz, 2 ms)
LOOP_SAMPLES = 500
BASELINE_COLORS = {
    "passive_off": (120, 120, 120),
    "passive_on": (170, 170, 170),
    "constant": (200, 200, 120),
    "static_inverse": (255, 105, 180),
}
SHOWN_BASELINES = ("static_inverse", "constant")


def _key(name: str) -> str:
    return name.replace(" ", "_").replace("(", "").replace(")", "")


def _controllers(r: Any, colors: Mapping[str, Sequence[int]]) -> list[tuple[str, Any, tuple[int, int, int]]]:
    """(label, ControlRun, colour): every model and mode (feedforward dimmed), then the shown baselines."""
    out = []
    for p, modes in r.runs.items():
        for m, t in modes.items():
            c = tuple(colors.get(p, (200, 200, 200)))
            out.append((f"{p} ({m})", t, c if m == "feedback" else tuple(int(0.6 * v) for v in c)))
    out += [(b, r.baselines[b], BASELINE_COLORS[b]) for b in SHOWN_BASELINES if b in r.baselines]
    return out


def _loop(rec: rr.RecordingStream, name: str, r: Any, who: list, colors_target: Sequence[int]) -> None:
    d = r.demand
    s = slice(max(0, d.t.size - LOOP_SAMPLES), None)
    sx = float(np.max(np.abs(d.v[s]))) or 1.0
    sy = float(np.max(np.abs(d.target[s]))) or 1.0
    root = f"{ROOT}/{name}/loop"
    r = min(sx, sy)  # radii in data units: the smaller scale keeps the lines thin in the stretched plane
    rec.log(root, plane_transform(sx, sy), static=True)
    legend = [("F_d (target)", colors_target)] + [(lab, c) for lab, _, c in who]
    log_plane_frame(rec, root, sx, sy, "v [cm/s]", "F [N]", legend)
    rec.log(
        f"{root}/target",
        rr.LineStrips2D(
            [np.column_stack([d.v[s], d.target[s]])],
            colors=[_rgba(colors_target)],
            radii=[LOOP_RADIUS * 1.6 * r],
            draw_order=1.0,
        ),
        static=True,
    )
    for lab, t, c in who:
        rec.log(
            f"{root}/{_key(lab)}",
            rr.LineStrips2D(
                [np.column_stack([d.v[s], t.output[s]])], colors=[_rgba(c)], radii=[LOOP_RADIUS * r], draw_order=2.0
            ),
            static=True,
        )


def log_compensation(rec: rr.RecordingStream, comp: Any, colors: Mapping[str, Sequence[int]]) -> None:
    """Every demand of a ``CompensationResult``: force and command series, F–v loops."""
    for name, r in comp.demands.items():
        d = r.demand
        idx = [
            rr.TimeColumn("sample", sequence=np.arange(d.t.size, dtype=np.int64)),
            rr.TimeColumn("time", duration=np.asarray(d.t, dtype=np.float64)),
        ]
        who = _controllers(r, colors)
        _style(rec, f"{ROOT}/{name}/force/target", "F_d (target)", MEASURED_COLOR, 2.5)
        _series(rec, f"{ROOT}/{name}/force/target", idx, d.target)
        if d.e_ref is not None:
            _style(rec, f"{ROOT}/{name}/command/E_ref", "E_ref", MEASURED_COLOR, 2.5)
            _series(rec, f"{ROOT}/{name}/command/E_ref", idx, d.e_ref)
        for lab, t, c in who:
            _style(rec, f"{ROOT}/{name}/force/{_key(lab)}", lab, c)
            _series(rec, f"{ROOT}/{name}/force/{_key(lab)}", idx, t.output)
            _style(rec, f"{ROOT}/{name}/command/{_key(lab)}", lab, c)
            _series(rec, f"{ROOT}/{name}/command/{_key(lab)}", idx, t.command)
        _loop(rec, name, r, who, MEASURED_COLOR)


def compensation_tabs(comp: Any) -> list[rrb.Container]:
    """One tab per demand: F_d vs achieved F, commands vs E_ref (stacked), the F–v loop beside them."""
    if comp is None:
        return []
    tabs = []
    for name, r in comp.demands.items():
        xr = (0, int(r.demand.t.size) - 1)  # the demand's own samples: the timeline runs on to the longest record
        series = rrb.Vertical(
            bp.time_series("F_d and achieved F [N]", [f"{ROOT}/{name}/force/**"], x_range=xr),
            bp.time_series("commands [V]", [f"{ROOT}/{name}/command/**"], x_range=xr),
        )
        legend = ["F_d (target)"] + [lab for lab, _, _ in _controllers(r, {})]
        loop = rrb.Spatial2DView(
            origin="/",
            visual_bounds=frame_layout(legend).bounds(),
            contents=[f"{ROOT}/{name}/loop/**"],
            name=f"F–v loop (last {LOOP_SAMPLES} samples)",
            background=bp.BACKGROUND,
        )
        tabs.append(rrb.Horizontal(series, loop, column_shares=[3, 2], name=f"compensation: {name}"))
    return tabs
