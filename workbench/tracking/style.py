"""Colours and the series primitives every recording shares: a fixed colour per known pipeline (the same in
every run and in a sweep), the static series styles, whole series via ``send_columns``, markers."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import rerun as rr

# the colour table lives below every renderer (workbench.core.palette: the figures use the same colours);
# re-exported here, where the recordings' modules import them from
from workbench.core.palette import (  # noqa: F401
    BRANCH_COLORS,
    CLUSTER_PALETTE,
    KNOWN,
    MEASURED_COLOR,
    PALETTE,
    pipeline_colors,
)
from workbench.tracking import paths as P

UNSTABLE_ALPHA = 120
LOOP_RADIUS = 0.006


def _dim(c: Sequence[int]) -> tuple[int, int, int]:
    """The colour halfway to the background grey: the 'before' curve of a before/after pair."""
    return tuple(int(round(0.5 * v + 0.5 * 90)) for v in c[:3])  # type: ignore[return-value]


def _rgba(c: Sequence[int], a: int = 255) -> tuple[int, int, int, int]:
    return (int(c[0]), int(c[1]), int(c[2]), a)


# -- small helpers -------------------------------------------------------------------


def _indexes(ds: Any, n: int | None = None) -> list[rr.TimeColumn]:
    """``sample`` and ``time`` columns of the first ``n`` samples of ``ds`` (all by default)."""
    n = len(ds) if n is None else int(n)
    return [
        rr.TimeColumn(P.SAMPLE, sequence=np.arange(n, dtype=np.int64)),
        rr.TimeColumn(P.TIME, duration=np.asarray(ds.t[:n], dtype=np.float64) - float(ds.t[0])),
    ]


def _series(rec: rr.RecordingStream, path: str, indexes: list, values: np.ndarray) -> None:
    rec.send_columns(path, indexes=indexes, columns=rr.Scalars.columns(scalars=np.asarray(values, dtype=np.float64)))


def _style(rec: rr.RecordingStream, path: str, name: str, color: Sequence[int], width: float = 1.5) -> None:
    """The static style of a series. Where a pixel covers many samples the viewer keeps each pixel's minimum and
    maximum (``MinMax``): its default average washes a broadband or swept record (the oscillator's 150 Hz end of
    the sweep) into a flat line, so the envelope a reader expects would vanish."""
    rec.log(
        path,
        rr.SeriesLines(
            colors=[_rgba(color)],
            names=[name],
            widths=[width],
            aggregation_policy=rr.components.AggregationPolicy.MinMax,
        ),
        static=True,
    )


def log_marker(
    rec: rr.RecordingStream,
    path: str,
    sample: int,
    value: float,
    name: str,
    color: Sequence[int],
    seconds: float | None = None,
) -> None:
    """One cross at (``sample``, ``value``) named ``name`` in the legend (a divergence marker); also on the
    ``time`` timeline when ``seconds`` (from the record's start) is given."""
    rec.log(
        path, rr.SeriesPoints(colors=[_rgba(color)], names=[name], markers=["cross"], marker_sizes=[9.0]), static=True
    )
    idx = [rr.TimeColumn(P.SAMPLE, sequence=np.array([int(sample)], dtype=np.int64))]
    if seconds is not None:
        idx.append(rr.TimeColumn(P.TIME, duration=np.array([float(seconds)], dtype=np.float64)))
    _series(rec, path, idx, np.array([value], dtype=np.float64))


#: glyphs the viewer's only font (Inter) lacks: the viewer panics on them ("No glyph for '≡'"), so every
#: document is written with these spelled in characters it has
VIEWER_GLYPHS = {"≡": "=", "⊘": "/", "‖": "||", "ᵀ": "^T", "∂": "d", "∑": "Σ", "⊗": "x", "∘": "o", "√": "sqrt "}


def viewer_safe(text: str) -> str:
    """``text`` with the glyphs of :data:`VIEWER_GLYPHS` replaced, and any other mathematical operator
    (U+2200–U+22FF) the viewer cannot be trusted to draw except − ≤ ≥ ≈ ≠ ∞ ± spelled as ``?``."""
    out = text.translate(str.maketrans(VIEWER_GLYPHS))
    keep = set("−≤≥≈≠∞±")
    return "".join("?" if "\u2200" <= ch <= "\u22ff" and ch not in keep else ch for ch in out)
