"""The frame of a 2-D plane view (x–y loops, bounding structures): axes, axis labels and a legend, and
the view bounds that show all of it. One helper for every 2-D view (run, sweep, paper recordings).

Display coordinates: a plane's transform (:func:`plane_transform`) divides by the loop's extent, so the
data fills about [-1, 1]² (y up). Around it: a box with tick marks and their values (a 2-D view of rerun
0.41 draws no axes of its own; the values are in the units the caller names, physical where it knows
them), faint grid lines at the ticks, the x label under the tick values, the y label above the data,
and the legend as a column of coloured points right of the data (x > 1.2), one entry per row, each
label centred under its point (how the viewer draws point labels). Nothing of the frame but the grid
lies inside [-1.1, 1.1]², so it never covers the curves, and the view title sits outside the bounds.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import rerun as rr
import rerun.blueprint as rrb

AXES = "axes"
LEGEND = "legend"
GRID, TICKS, TICK_VALUES = "grid", "ticks", "tick_values"  # under AXES: every frame part travels with it
AXES_COLOR = (120, 120, 120)
GRID_COLOR = (52, 52, 60)
BACKGROUND = (24, 24, 28)

DATA_EDGE = 1.1  # data (and axes) within ±DATA_EDGE
TICK = 0.04  # tick mark length, outside the box
X_TICK_Y = -DATA_EDGE - TICK - 0.01  # a point label hangs below its point: x tick values span ~[-1.3, -1.15]
LABEL_DROP = 0.075  # a y tick value's point sits this far above the tick, so the label's centre is on it
X_LABEL_Y = -1.34  # the x label under the tick values: about [-1.5, -1.34]
Y_LABEL_Y = 1.27
BOTTOM, TOP = -1.54, 1.36
TICK_CHARS = 7  # the widest tick value the frame leaves room for ("-0.0025", "-1500")
LEGEND_LEFT = 1.2
ROW = 0.2  # legend row pitch; a label is ~20 px high, a view ~350 px over ~2.7 units
# label width estimate: ~6 logical px per character + 14 px frame, at ~130 px per display unit
PX_PER_CHAR, LABEL_FRAME_PX, PX_PER_UNIT = 6.2, 14.0, 130.0


def nice_step(span: float, n: int = 4) -> float:
    """A 1, 2, 2.5 or 5 × 10^k step that cuts ``span`` into about ``n`` parts."""
    if not (span > 0 and math.isfinite(span)):
        return 1.0
    raw = span / n
    e = math.floor(math.log10(raw))
    for m in (1.0, 2.0, 2.5, 5.0, 10.0):
        if m * 10.0**e >= raw * (1 - 1e-9):
            return m * 10.0**e
    return 10.0 ** (e + 1)  # pragma: no cover - the loop always returns


def tick_label(v: float, step: float) -> str:
    """``v`` with the decimals ``step`` needs, at most :data:`TICK_CHARS` characters (scientific beyond)."""
    if v == 0:
        return "0"
    d = next((d for d in range(12) if abs(round(step, d) - step) <= 1e-9 * step), 12)
    text = f"{v:.{d}f}"
    if len(f"{-abs(v):.{d}f}") > TICK_CHARS:  # by the negative value's length: both signs alike
        text = f"{v:.2g}".replace("e-0", "e-").replace("e+0", "e")
    return text


def ticks(unit: float) -> tuple[tuple[float, str], ...]:
    """(display position, label) of the tick values of one axis whose display unit 1 is ``unit`` in the
    labelled units (the data fills ±1, the box ±DATA_EDGE): 3 to 7 values a nice step apart, 0 among them."""
    u = abs(float(unit)) if unit and math.isfinite(unit) else 1.0
    half = DATA_EDGE * u
    step = nice_step(2 * half, 6)  # at least one value each side of 0, at most 7 values
    k = math.floor(half / step + 1e-9)
    return tuple((i * step / u, tick_label(i * step, step)) for i in range(-k, k + 1))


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
        return (LEFT, float(self.right), -TOP, -BOTTOM)

    def bounds(self) -> rrb.VisualBounds2D:
        """The view bounds of :meth:`extent` as rerun's ``VisualBounds2D``."""
        x0, x1, y0, y1 = self.extent()
        return rrb.VisualBounds2D(x_range=[x0, x1], y_range=[y0, y1])


#: the left edge of the view: the y tick values right-aligned against their tick marks
LEFT = -(DATA_EDGE + TICK + 0.04 + label_width("-" * TICK_CHARS))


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
    units: tuple[float, float] = (1.0, 1.0),
) -> Frame:
    """Axes through the origin, a box with tick values, the axis labels outside the data and the legend
    column right of it, under ``root`` (whose transform is ``plane_transform(sx, sy)``: positions are
    pre-multiplied by the scale). ``units``: the labelled value of one logged unit of x and of y (a loop
    logged in normalised units and labelled in newtons: the output's scale; default: the logged units).
    Returns the :class:`Frame` (its ``bounds()`` go in the view's blueprint)."""
    fr = frame_layout([n for n, _ in legend])
    xt, yt = ticks(sx * units[0]), ticks(sy * units[1])
    _log_box_and_grid(rec, root, sx, sy, xt, yt)
    _log_tick_values(rec, root, sx, sy, xt, yt)
    _log_axes_and_labels(rec, root, sx, sy, x_label, y_label)
    if legend:
        log_legend(rec, f"{root}/{LEGEND}", fr, sx, sy, legend)
    return fr


def log_legend(
    rec: rr.RecordingStream, path: str, fr: Frame, sx: float, sy: float, items: Sequence[tuple[str, Sequence[int]]]
) -> None:
    """The legend column of the frame ``fr``: a dot in each item's colour with its name, at the frame's legend
    positions (pre-multiplied by the plane's scales ``sx``, ``sy``), at ``path``."""
    pos = [[fr.legend_x * sx, y * sy] for y in fr.legend_y]
    rec.log(
        path,
        rr.Points2D(
            pos,
            radii=[0.025 * min(sx, sy)] * len(items),
            colors=[_rgba(c) for _, c in items],
            labels=[n for n, _ in items],
            show_labels=True,
            draw_order=20.0,
        ),
        static=True,
    )


def _log_box_and_grid(rec: rr.RecordingStream, root: str, sx: float, sy: float, xt: list, yt: list) -> None:
    """The grid lines at the ticks (behind everything), the box's left and bottom edges and the tick marks.
    Radii in data units of the smaller scale: dots and lines stay thin in a stretched plane."""
    e, r = DATA_EDGE, min(sx, sy)
    box = [[[-e * sx, -e * sy], [e * sx, -e * sy]], [[-e * sx, -e * sy], [-e * sx, e * sy]]]
    marks = [[[x * sx, -e * sy], [x * sx, -(e + TICK) * sy]] for x, _ in xt]
    marks += [[[-e * sx, y * sy], [-(e + TICK) * sx, y * sy]] for y, _ in yt]
    grid = [[[x * sx, -e * sy], [x * sx, e * sy]] for x, _ in xt if x != 0]
    grid += [[[-e * sx, y * sy], [e * sx, y * sy]] for y, _ in yt if y != 0]
    rec.log(
        f"{root}/{AXES}/{GRID}",
        rr.LineStrips2D(grid, colors=[_rgba(GRID_COLOR)] * len(grid), radii=[0.002 * r] * len(grid), draw_order=-20.0),
        static=True,
    )
    rec.log(
        f"{root}/{AXES}/{TICKS}",
        rr.LineStrips2D(
            box + marks,
            colors=[_rgba(AXES_COLOR)] * (len(box) + len(marks)),
            radii=[0.003 * r] * (len(box) + len(marks)),
        ),
        static=True,
    )


def _log_tick_values(rec: rr.RecordingStream, root: str, sx: float, sy: float, xt: list, yt: list) -> None:
    """The tick values: x's under the box, y's right-aligned left of it (a label is centred on its point)."""
    x_right = -(DATA_EDGE + TICK + 0.02)  # y tick values end here
    rec.log(
        f"{root}/{AXES}/{TICK_VALUES}",
        rr.Points2D(
            [[x * sx, X_TICK_Y * sy] for x, _ in xt]
            + [[(x_right - label_width(t) / 2) * sx, (y + LABEL_DROP) * sy] for y, t in yt],
            radii=[0.0] * (len(xt) + len(yt)),
            labels=[t for _, t in xt] + [t for _, t in yt],
            colors=[_rgba(AXES_COLOR)] * (len(xt) + len(yt)),
            show_labels=True,
        ),
        static=True,
    )


def _log_axes_and_labels(rec: rr.RecordingStream, root: str, sx: float, sy: float, x_label: str, y_label: str) -> None:
    """The axes through the origin and the axis labels outside the data."""
    e, r = DATA_EDGE, min(sx, sy)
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


def plane_view(name: str, contents: Sequence[str], bounds: rrb.VisualBounds2D | None = None) -> rrb.Spatial2DView:
    """A 2-D view of one plane with the frame's bounds (default: a legend column for short labels)."""
    return rrb.Spatial2DView(
        origin="/",
        contents=list(contents),
        name=name,
        visual_bounds=bounds or frame_layout(["x" * 14]).bounds(),
        background=BACKGROUND,
    )
