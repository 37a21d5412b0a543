"""Axis ranges that the bounded runs set, and the room a legend needs (pure functions).

A diverged free run grows to the simulation bound (about 10^6 times the output) before it stops; left
to the viewer's automatic range it flattens every other curve to a line at 0. Every time-series view
therefore gets a fixed y range from the *bounded* curves only (:func:`data_range`), a diverged curve is
logged only up to its divergence sample (:func:`until_divergence`) and marked there at the edge of that
range (:func:`marker_value`). Legends are drawn inside the plot by the viewer: the range is extended at
the top so the legend sits above the data (:func:`with_legend_room`), or, for the long records of a set tab,
at the right so it sits beside the data's end (:func:`with_legend_room_right`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

# viewer legend geometry, logical pixels (rerun 0.41, measured on screenshots: ~23 px per entry plus a
# frame; an entry longer than ~40 characters wraps onto a second line)
LEGEND_ROW_PX = 23.0
LEGEND_PAD_PX = 16.0
MAX_LEGEND_SHARE = 0.55
# a legend's width: ~6.5 px per character of its longest entry plus the colour swatch and the frame
# (measured on the 1600x900 screenshots); at most 40 % of a plot's width goes to it
LEGEND_CHAR_PX = 6.5
LEGEND_SWATCH_PX = 40.0
MAX_LEGEND_WIDTH_SHARE = 0.4


def until_divergence(values: np.ndarray, diverged_at: int | None) -> np.ndarray:
    """``values[:diverged_at]`` (the samples before the divergence), or all of them for a bounded run."""
    v = np.asarray(values)
    if diverged_at is None:
        return v
    k = int(diverged_at)
    if k < 0:
        raise ValueError(f"diverged_at must be >= 0, got {diverged_at!r}")
    return v[:k]


def data_range(
    arrays: Iterable[np.ndarray], pad: float = 0.06, fallback: tuple[float, float] = (-1.0, 1.0)
) -> tuple[float, float]:
    """(lo, hi) over the finite values of ``arrays`` widened by ``pad`` of the span on each side
    (a constant curve gets ±(|value|·pad or 1)); ``fallback`` when there is no finite value."""
    lo, hi = math.inf, -math.inf
    for a in arrays:
        a = np.asarray(a, dtype=float)
        a = a[np.isfinite(a)]
        if a.size:
            lo, hi = min(lo, float(a.min())), max(hi, float(a.max()))
    if not math.isfinite(lo):
        return (float(fallback[0]), float(fallback[1]))
    span = hi - lo
    if span <= 0:
        d = abs(lo) * pad or 1.0
        return (lo - d, hi + d)
    return (lo - pad * span, hi + pad * span)


def legend_share(rows: int, plot_px: float) -> float:
    """Fraction of a plot's height that a legend of ``rows`` entries takes (capped)."""
    if rows <= 0:
        return 0.0
    if plot_px <= 0:
        raise ValueError(f"plot_px must be positive, got {plot_px!r}")
    return min(MAX_LEGEND_SHARE, (rows * LEGEND_ROW_PX + LEGEND_PAD_PX) / plot_px)


def with_legend_room(lo: float, hi: float, rows: int, plot_px: float) -> tuple[float, float]:
    """(lo, hi') with the top ``legend_share`` of the axis left free: the data [lo, hi] fills the
    bottom ``1 - share`` of a view ``plot_px`` high, the legend (in a top corner) the rest."""
    f = legend_share(rows, plot_px)
    return (lo, hi + (hi - lo) * f / (1.0 - f))


def legend_width_share(chars: int, plot_width_px: float) -> float:
    """Fraction of a plot's width that a legend whose longest entry has ``chars`` characters takes (capped
    at :data:`MAX_LEGEND_WIDTH_SHARE`; 0 for an empty legend)."""
    if chars <= 0:
        return 0.0
    if plot_width_px <= 0:
        raise ValueError(f"plot_width_px must be positive, got {plot_width_px!r}")
    return min(MAX_LEGEND_WIDTH_SHARE, (chars * LEGEND_CHAR_PX + LEGEND_SWATCH_PX) / plot_width_px)


def with_legend_room_right(last: int, chars: int, plot_width_px: float) -> int:
    """The x axis' end (a sample index) that leaves the right :func:`legend_width_share` of a plot
    ``plot_width_px`` wide free for a legend in a right corner, the samples 0..``last`` filling the rest."""
    f = legend_width_share(chars, plot_width_px)
    return int(math.ceil(last / (1.0 - f)))


def marker_value(last: float, lo: float, hi: float) -> float:
    """Where the divergence marker goes: the last finite value, clipped into [lo, hi] (a NaN/inf last
    value goes to the edge its sign points at, NaN to ``hi``)."""
    if math.isnan(last):
        return hi
    return float(min(hi, max(lo, last)))


def last_finite(values: np.ndarray) -> float:
    """The last finite value of ``values`` (NaN when there is none)."""
    v = np.asarray(values, dtype=float)
    ok = np.flatnonzero(np.isfinite(v))
    return float(v[ok[-1]]) if ok.size else math.nan


def spans_decades(values: Iterable[float], decades: float = 2.0) -> bool:
    """True when all values are positive and finite and max/min ≥ 10^decades (a log axis reads better)."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    if v.size < 2 or not np.all(np.isfinite(v)) or np.any(v <= 0):
        return False
    return bool(np.log10(v.max() / v.min()) >= decades)
