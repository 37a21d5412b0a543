"""The frame of a 2-D plane view (x–y loops, bounding structures): axes, axis labels and a legend, and
the view bounds that show all of it. One helper for every 2-D view (run, sweep, paper recordings).

Display coordinates: a plane's transform (:func:`plane_transform`) divides by the loop's extent, so the
data fills about [-1, 1]² (y up). Around it: the x label under the data (y = -1.2), the y label above it
(y = +1.25), and the legend as a column of coloured points right of the data (x > 1.2), one entry per
row, each label centred under its point (how the viewer draws point labels). Nothing of the frame
lies inside [-1.1, 1.1]², so it never covers the curves, and the view title sits outside the bounds.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import rerun as rr
import rerun.blueprint as rrb

AXES = "axes"
LEGEND = "legend"
AXES_COLOR = (120, 120, 120)
BACKGROUND = (24, 24, 28)

DATA_EDGE = 1.1  # data (and axes) within ±DATA_EDGE
X_LABEL_Y = -1.14  # a point label hangs below its point: the x label spans about [-1.3, -1.14]
Y_LABEL_Y = 1.27
BOTTOM, TOP = -1.36, 1.36
LEGEND_LEFT = 1.2
ROW = 0.2  # legend row pitch; a label is ~20 px high, a view ~350 px over ~2.7 units
# label width estimate: ~6 logical px per character + 14 px frame, at ~130 px per display unit
PX_PER_CHAR, LABEL_FRAME_PX, PX_PER_UNIT = 6.2, 14.0, 130.0


def _rgba(c: Sequence[int], a: int = 255) -> tuple[int, int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]), a)


def plane_transform(sx: float, sy: float) -> rr.Transform3D:
    """Display transform of a 2-D plane: divide by the loop's extent (so it fills [-1, 1]²) and flip y
    (rerun's 2-D space points y down). The logged values stay in the models' units."""
    return rr.Transform3D(scale=[1.0 / sx, -1.0 / sy, 1.0])


def label_width(text: str) -> float:
    """Estimated width of a point label, display units."""
    return (PX_PER_CHAR * len(text) + LABEL_FRAME_PX) / PX_PER_UNIT


@dataclass(frozen=True)
class Frame:
    """Where a plane's frame puts things (display units, y up)."""

    legend_x: float
    legend_y: tuple[float, ...]
    right: float

    def extent(self) -> tuple[float, float, float, float]:
        """(x0, x1, y0, y1) of the view bounds (rerun's y points down: the flipped [BOTTOM, TOP])."""
        return (-1.22, float(self.right), -TOP, -BOTTOM)

    def bounds(self) -> rrb.VisualBounds2D:
        x0, x1, y0, y1 = self.extent()
        return rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1])


def frame_layout(legend: Sequence[str]) -> Frame:
    """Legend column right of the data, wide enough for the longest label; rows from the top down
    (closer when they would not fit between BOTTOM and TOP)."""
    if not legend:
        return Frame(DATA_EDGE, (), DATA_EDGE + 0.1)
    w = max(label_width(t) for t in legend)
    x = LEGEND_LEFT + w / 2
    pitch = min(ROW, (DATA_EDGE - BOTTOM - 0.15) / max(1, len(legend) - 1))  # the last label hangs ~0.15 below
    ys = tuple(DATA_EDGE - i * pitch for i in range(len(legend)))
    return Frame(x, ys, LEGEND_LEFT + w + 0.05)


def log_plane_frame(
    rec: rr.RecordingStream,
    root: str,
    sx: float,
    sy: float,
    x_label: str,
    y_label: str,
    legend: Sequence[tuple[str, Sequence[int]]],
) -> Frame:
    """Axes through the origin, the axis labels outside the data and the legend column right of it,
    under ``root`` (whose transform is ``plane_transform(sx, sy)``: positions are pre-multiplied by the
    scale). Returns the :class:`Frame` (its ``bounds()`` go in the view's blueprint)."""
    fr = frame_layout([n for n, _ in legend])
    e = DATA_EDGE
    r = min(sx, sy)  # radii in data units: the smaller scale keeps dots and lines thin in a stretched plane
    rec.log(
        f"{root}/{AXES}",
        rr.LineStrips2D(
            [[[-e * sx, 0.0], [e * sx, 0.0]], [[0.0, -e * sy], [0.0, e * sy]]],
            colors=[_rgba(AXES_COLOR)] * 2,
            radii=[0.003 * r] * 2,
            draw_order=-10.0,
        ),
        static=True,
    )
    rec.log(
        f"{root}/{AXES}/labels",
        rr.Points2D(
            [[0.0, X_LABEL_Y * sy], [0.0, Y_LABEL_Y * sy]],
            radii=[0.0, 0.0],
            labels=[x_label, y_label],
            colors=[_rgba(AXES_COLOR)] * 2,
            show_labels=True,
        ),
        static=True,
    )
    if legend:
        pos = [[fr.legend_x * sx, y * sy] for y in fr.legend_y]
        rec.log(
            f"{root}/{LEGEND}",
            rr.Points2D(
                pos,
                radii=[0.025 * r] * len(legend),
                colors=[_rgba(c) for _, c in legend],
                labels=[n for n, _ in legend],
                show_labels=True,
                draw_order=20.0,
            ),
            static=True,
        )
    return fr


def plane_view(name: str, contents: Sequence[str], bounds: rrb.VisualBounds2D | None = None) -> rrb.Spatial2DView:
    """A 2-D view of one plane with the frame's bounds (default: a legend column for short labels)."""
    return rrb.Spatial2DView(
        origin="/",
        contents=list(contents),
        name=name,
        visual_bounds=bounds or frame_layout(["x" * 14]).bounds(),
        background=BACKGROUND,
    )
