"""Model validation in the run recording (docs/design.md, "Model validation"): the Billings–Voon
correlation functions as bars with their 95 % band, the k-step-ahead RRSE against k, and the band
ȳ ± 1.96 s.e. around each bounding structure.

Each correlation function is one 2-D view in display units: x = τ/L ∈ [−1, 1], y = φ/s with s the view's
scale (the tick values on the left: φ = s, 0, −s and the band; under the axis the lags −L..L), bars of the tested lags in blue (red outside the band), the lags a
function does not test (φ_ξξ at τ < 0 mirrors τ > 0; φ_ξ(ξu) at τ < 0) in grey, the band ±1.96/√N as two
yellow lines and the Bonferroni bound of the verdict as two faint grey ones (the title gives the verdict).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from workbench.narx.uncertainty import Z95
from workbench.tracking import paths as P
from workbench.tracking.frame import AXES_COLOR, BACKGROUND, GRID_COLOR
from workbench.tracking.style import BRANCH_COLORS, _rgba, _series, _style

INSIDE_COLOR = (86, 180, 233)
OUTSIDE_COLOR = (230, 60, 50)
BAND_COLOR = (240, 228, 66)
UNTESTED_COLOR = (110, 110, 110)
#: display geometry of a correlation view: x = τ/L in [-1, 1], y = HEIGHT·φ/s in [-HEIGHT, HEIGHT]
HEIGHT = 0.6
#: room on the left for the φ tick values (x = Y_TICK_X), below for the τ ones (y down: the x labels sit below)
BOUNDS = rrb.VisualBounds2D(x_range=[-1.42, 1.12], y_range=[-0.76, 0.8])
#: display x of the φ tick values and display y of the τ tick values
Y_TICK_X, X_TICK_Y = -1.24, 0.71
#: the band's tick value is drawn only this far (display units) from the 0 and the top values
TICK_GAP = 0.12
#: the free run's point on the RRSE-against-k axis: this many times the largest k shown
FREE_AT = 1.5


def test_key(test: Any) -> str:
    """The entity name of one correlation test: function, and input where there is one."""
    return test.function + (f"_{test.input}" if test.input else "")


def test_title(test: Any) -> str:
    """E.g. "φ_uξ [v]: FAIL 9/41" (lags outside the band of those tested)."""
    verdict = "pass" if test.passed else "FAIL"
    return f"{test.label}: {verdict} {test.outside}/{len(test.verdict_lags)}"


def _scale(test: Any) -> float:
    """The view's y scale: the largest |φ| of the tested lags, at least three bands and the peak bound
    (an untested lag, e.g. φ_ξ(ξu) at τ = −1 where (ξu)(k+1) = ξ(k)u(k), may be clipped)."""
    show = np.abs(np.nan_to_num(test.values[np.isin(test.lags, test.verdict_lags)]))
    return 1.05 * float(max(np.max(show, initial=0.0), 3.0 * test.band, test.peak_bound))


def correlation_ticks(L: int, s: float, band: float) -> tuple[list[list[float]], list[str]]:
    """Tick values of a correlation view (display coordinates, y down): the lags −L, −L/2, 0, L/2, L under the
    axis ("τ = 0" at the middle) and, on the left, φ = s, 0 and −s (the view's scale, its top and bottom) with
    the band ±1.96/√N where it does not crowd them, and the axis name "φ" above them."""
    xs = (-1.0, -0.5, 0.0, 0.5, 1.0)
    pos = [[x, X_TICK_Y] for x in xs]
    labels = [("τ = 0" if x == 0 else f"{x * L:g}".replace("-", "−")) for x in xs]
    yb = HEIGHT * band / s
    phis = [(s, -HEIGHT), (0.0, 0.0), (-s, HEIGHT)]
    if TICK_GAP < yb < HEIGHT - TICK_GAP:
        phis += [(band, -yb), (-band, yb)]
    for value, y in phis:
        pos.append([Y_TICK_X, y])
        labels.append("0" if value == 0 else f"{value:.2g}".replace("-", "−"))
    pos.append([Y_TICK_X, -HEIGHT - 0.09])
    labels.append("φ")
    return pos, labels


def _labels(L: int, s: float, band: float) -> rr.Points2D:
    pos, labels = correlation_ticks(L, s, band)
    return rr.Points2D(
        pos, radii=[0.0] * len(pos), labels=labels, colors=[_rgba(AXES_COLOR)] * len(pos), show_labels=True
    )


def correlation_strips(test: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every line of one function's view — two axes, the band and the peak bound (two lines each), one bar per
    drawn lag — as strips (n, 2, 2), colours (n, 4) and radii (n,), in display coordinates (y down: φ > 0 up)."""
    L = int(np.max(test.lags))
    s = _scale(test)
    e, h = 1.05, HEIGHT * 1.05
    yb, yp = HEIGHT * test.band / s, HEIGHT * test.peak_bound / s
    frame = np.array(
        [[[-e, 0.0], [e, 0.0]], [[0.0, -h], [0.0, h]], [[-e, -yb], [e, -yb]], [[-e, yb], [e, yb]]]
        + [[[-e, -yp], [e, -yp]], [[-e, yp], [e, yp]]]
        + [[[-e, -HEIGHT], [e, -HEIGHT]], [[-e, HEIGHT], [e, HEIGHT]]]  # grid lines at φ = ±s (the tick values)
    )
    frame_colors = [_rgba(AXES_COLOR)] * 2 + [_rgba(BAND_COLOR, 220)] * 2 + [_rgba(AXES_COLOR, 220)] * 2
    frame_colors += [_rgba(GRID_COLOR)] * 2
    tested = np.isin(test.lags, test.verdict_lags)
    outside = tested & (np.abs(test.values) > test.band)
    drawn = tested | ~((test.function == "xi_xi") & (test.lags == 0))  # φ_ξξ(0) = 1 is not drawn
    x = test.lags[drawn] / L
    bars = np.zeros((x.size, 2, 2))
    bars[:, :, 0] = x[:, None]
    bars[:, 1, 1] = -HEIGHT * np.clip(test.values[drawn] / s, -1.1, 1.1)
    palette = np.array([_rgba(UNTESTED_COLOR), _rgba(INSIDE_COLOR), _rgba(OUTSIDE_COLOR)], dtype=np.uint8)
    kind = np.where(outside[drawn], 2, np.where(tested[drawn], 1, 0))
    colors = np.concatenate([np.array(frame_colors, dtype=np.uint8), palette[kind]])
    radii = np.concatenate([[0.003, 0.003, 0.006, 0.006, 0.003, 0.003, 0.002, 0.002], np.full(x.size, 0.3 / L)])
    return np.concatenate([frame, bars]).astype(np.float32), colors, radii.astype(np.float32)


def log_correlation_test(rec: rr.RecordingStream, root: str, test: Any) -> None:
    """One function's view under ``root`` (module docstring): two logged entities, the lines and the labels."""
    strips, colors, radii = correlation_strips(test)
    rec.log(
        f"{root}/lines",
        rr.LineStrips2D(strips, colors=colors, radii=radii),
        static=True,
    )
    rec.log(f"{root}/labels", _labels(int(np.max(test.lags)), _scale(test), test.band), static=True)


def log_residual_tests(rec: rr.RecordingStream, report: Any) -> None:
    """Every pipeline's correlation tests (one subtree per one-step predictor)."""
    for pipe, run in report.runs.items():
        for a in run.residual_tests:
            for t in a.tests:
                if t.passed is not None:  # a test that does not apply has no view (summary.md says why)
                    log_correlation_test(rec, P.residual_test(pipe, a.predictor, test_key(t)), t)


def _finite_k(values: Mapping[str, float]) -> tuple[np.ndarray, np.ndarray]:
    ks = np.array([int(k) for k in values if k != "free"], dtype=np.int64)
    v = np.array([values[str(k)] for k in ks], dtype=np.float64)
    ok = np.isfinite(v)
    return ks[ok], v[ok]


def log_k_step(rec: rr.RecordingStream, report: Any, colors: Mapping[str, Sequence[int]]) -> None:
    """RRSE of ŷ_k against k per validation set and pipeline, the free run as the curve's last point (at
    ``FREE_AT`` × the largest k; a diverged k-step prediction is left out)."""
    for pipe, run in report.runs.items():
        for set_name, sr in run.sets.items():
            if not sr.k_step_rrse:
                continue
            ks, v = _finite_k(sr.k_step_rrse)
            free = sr.k_step_rrse.get("free", float("inf"))
            if np.isfinite(free):
                ks = np.append(ks, int(FREE_AT * max(int(ks.max(initial=1)), 1)))
                v = np.append(v, free)
            path = P.k_step(set_name, pipe)
            _style(rec, path, f"{pipe}", colors[pipe], 2.0)
            if ks.size:
                _series(rec, path, [rr.TimeColumn(P.STEPS_AHEAD, sequence=ks), rr.TimeColumn(P.SAMPLE, sequence=ks)], v)


def k_step_range(report: Any, set_name: str) -> tuple[float, float] | None:
    """The y range (0, 1.1 × the largest finite k-step RRSE of any pipeline) of a record's k-step view;
    None where no RRSE is finite.
    """
    vals = [
        v
        for run in report.runs.values()
        if set_name in run.sets
        for v in run.sets[set_name].k_step_rrse.values()
        if np.isfinite(v)
    ]
    return (0.0, 1.1 * max(vals)) if vals else None


def _stable_runs(g: np.ndarray, y: np.ndarray, keep: np.ndarray) -> list[np.ndarray]:
    """Strips (k, 2) of each column of ``y`` (G, R) over the runs of ``keep`` with at least two points;
    y points down in rerun's 2-D space, the root's transform flips it."""
    out = []
    for r in range(y.shape[1]):
        m = np.concatenate([[False], keep[:, r], [False]]).astype(np.int8)
        d = np.diff(m)
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            if b - a >= 2:
                out.append(np.column_stack([g[a:b], y[a:b, r]]).astype(np.float32))
    return out


def band_color(c: Sequence[int]) -> tuple[int, int, int, int]:
    """A branch colour halfway to white: the band around the branch."""
    return (*(int(round(0.5 * v + 0.5 * 255)) for v in c[:3]), 200)  # type: ignore[return-value]


def has_band(run: Any) -> bool:
    """Whether a pipeline run has equilibrium standard errors to draw."""
    return run.uncertainty is not None and bool(run.uncertainty.equilibria_se) and run.equilibria is not None


def log_equilibrium_band(
    rec: rr.RecordingStream, pipe: str, branch: Any, g: np.ndarray, se: np.ndarray | None, sy: float, clip: float
) -> None:
    """ȳ ± 1.96 s.e. (``se`` (G, R)) along the stable parts of one branch of the bounding structure, in the
    branch's colour, under the branch's entity (the root's display transform applies); ``sy`` the plane's
    y scale, ``clip`` the |ȳ ± 1.96 s.e.| beyond which nothing is drawn."""
    if se is None:
        return
    stable = np.asarray(branch.stable, bool) & np.isfinite(se)
    strips = []
    for sign in (-1.0, 1.0):
        edge = np.asarray(branch.y, float) + sign * Z95 * se
        keep = stable & (np.abs(np.nan_to_num(edge, nan=np.inf)) <= clip)
        strips += _stable_runs(np.asarray(g, float), edge, keep)
    if strips:
        c = band_color(BRANCH_COLORS.get(branch.name, AXES_COLOR))
        rec.log(
            P.equilibria(pipe, branch.name, "band"),
            rr.LineStrips2D(strips, colors=[c] * len(strips), radii=[0.004 * sy] * len(strips), draw_order=0.4),
            static=True,
        )


# -- blueprint ------------------------------------------------------------------------


def residual_views(report: Any) -> dict[str, tuple[tuple[str, str], ...]]:
    """Per "<pipeline>: <predictor>" the (entity root, title) of each correlation view."""
    out = {}
    for pipe, run in report.runs.items():
        for a in run.residual_tests:
            out[f"{pipe}: {a.predictor}"] = tuple(
                (P.residual_test(pipe, a.predictor, test_key(t)), test_title(t))
                for t in a.tests
                if t.passed is not None
            )
    return out


def validation_tab(
    residuals: Mapping[str, tuple[tuple[str, str], ...]],
    k_sets: Sequence[str],
    k_ranges: Mapping[str, tuple[float, float]],
) -> rrb.Container | None:
    """The "model validation" tab: RRSE against k per set (left), the correlation views per pipeline and
    predictor (a tab each, right)."""
    tabs = []
    for name, views in residuals.items():
        v = [
            rrb.Spatial2DView(
                origin="/", contents=[f"{root}/**"], name=title, visual_bounds=BOUNDS, background=BACKGROUND
            )
            for root, title in views
        ]
        tabs.append(rrb.Grid(*v, grid_columns=min(4, len(v)), name=name))
    ks = []
    for s in k_sets:
        kw: dict[str, Any] = {"plot_legend": rrb.PlotLegend(corner="RightBottom")}
        if s in k_ranges:
            kw["axis_y"] = rrb.ScalarAxis(range=k_ranges[s], zoom_lock=False)
        ks.append(
            rrb.TimeSeriesView(
                origin="/",
                contents=[f"{P.k_step_root(s)}/**"],
                name=f"{s}: RRSE of ŷ_k vs k",  # the last point of each curve: the free run
                **kw,
            )
        )
    if not tabs and not ks:
        return None
    cols = ([rrb.Vertical(*ks)] if ks else []) + ([rrb.Tabs(*tabs)] if tabs else [])
    return rrb.Horizontal(*cols, column_shares=[1, 3] if len(cols) == 2 else None, name="model validation")
