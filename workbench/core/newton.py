"""A scalar equation r(w) = 0 on an interval, by batched projected Newton steps (NumPy).

The model inverses solve one-step maps for a command: :func:`solve_scalar` starts from the previous command
(its branch of a multi-valued inverse is kept) and, when that start does not reach the tolerance, from
:data:`SCAN_POINTS` evenly spaced commands at once (``workbench.rbf.inverse``, ``workbench.neural.inverse``).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

#: starting points of the batched Newton iteration when the start from the previous command fails
SCAN_POINTS = 8

#: r(w) -> (r, dr/dw) over a batch of points w (B,), each (B,)
Residual = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]


def newton(residual: Residual, w0: np.ndarray, lo: float, hi: float, iterations: int, tol: float) -> tuple[list, list]:
    """Batched projected Newton on ``residual(w) -> (r, dr/dw)`` from the starts ``w0`` (B,) within [lo, hi]:
    the best (w, r) of each start, as lists."""
    w = np.asarray(w0, dtype=float)
    best_w, best_r = w.copy(), np.full(w.shape, math.inf)
    for _ in range(iterations):
        r, g = residual(w)
        better = np.abs(r) < np.abs(best_r)
        best_w, best_r = np.where(better, w, best_w), np.where(better, r, best_r)
        if bool((np.abs(best_r) <= tol).any()):
            break
        step = np.divide(r, g, out=np.zeros_like(r), where=g != 0)
        w = np.clip(w - step, lo, hi)
    return best_w.tolist(), best_r.tolist()


def solve_scalar(
    residual: Residual, lo: float, hi: float, start: float, *, iterations: int = 8, tol: float = 1e-9
) -> tuple[float, float]:
    """w in [lo, hi] with residual(w) = 0: Newton from ``start`` (the previous command: its branch is kept),
    then, if that does not reach |r| <= ``tol``, from :data:`SCAN_POINTS` evenly spaced starts at once.
    Returns (w, r(w)): the reaching start nearest ``start``, else the smallest residual found."""
    w0 = min(max(float(start), lo), hi)
    ws, rs = newton(residual, np.array([w0]), lo, hi, iterations, tol)
    if abs(rs[0]) > tol:
        w2, r2 = newton(residual, np.linspace(lo, hi, SCAN_POINTS), lo, hi, iterations, tol)
        ws, rs = ws + w2, rs + r2
    reached = [i for i, v in enumerate(rs) if abs(v) <= tol]
    if reached:
        i = min(reached, key=lambda j: abs(ws[j] - start))
    else:
        i = min(range(len(rs)), key=lambda j: abs(rs[j]))
    return ws[i], rs[i]
