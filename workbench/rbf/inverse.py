"""The RBF-NARX one-step map solved for one regressor (the command) by Newton steps, torch autograd.

Used by ``workbench.control.rbf`` (the control layer imports no torch): given a regressor row (model
units) and the column of the unknown command, find w in [lo, hi] with f(row with w) = target.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from workbench.rbf.fitted import RBFFitted
from workbench.rbf.network import DTYPE

#: starting points of the fallback scan when Newton from the previous command does not converge
SCAN_POINTS = 17


def _output(fitted: RBFFitted, rows: torch.Tensor) -> torch.Tensor:
    return fitted.y_mean + fitted.y_std * fitted.net((rows - fitted._xm) / fitted._xs)


def newton_command(
    fitted: RBFFitted,
    row: np.ndarray,
    column: int,
    target: float,
    lo: float,
    hi: float,
    start: float,
    *,
    iterations: int = 8,
    tol: float = 1e-10,
) -> tuple[float, float]:
    """w in [lo, hi] with f(row[column] = w) = ``target``: projected Newton steps from ``start``, the
    derivative by autograd; if they stall, Newton again from the best of ``SCAN_POINTS`` evenly spaced
    commands. Returns (w, f(w) - target), model units; |residual| <= ``tol`` means reached.
    """
    base = torch.as_tensor(np.asarray(row, dtype=float), dtype=DTYPE, device=fitted.device)
    onehot = torch.zeros_like(base)
    onehot[column] = 1.0
    best = (float(start), math.inf)
    for w0 in (float(start), None):
        if w0 is None:  # scan: one batched evaluation
            grid = torch.linspace(lo, hi, SCAN_POINTS, dtype=DTYPE, device=base.device)
            with torch.no_grad():
                r = _output(fitted, base + (grid[:, None] - base[column]) * onehot) - target
            w0 = float(grid[int(torch.argmin(r.abs()))])
        w = min(max(w0, lo), hi)
        for _ in range(iterations):
            wt = torch.tensor(w, dtype=DTYPE, device=base.device, requires_grad=True)
            r = _output(fitted, base + (wt - base[column]) * onehot) - target
            (g,) = torch.autograd.grad(r, wt)
            rv, gv = float(r.detach()), float(g)
            if abs(rv) < abs(best[1]):
                best = (w, rv)
            if abs(rv) <= tol or gv == 0.0 or not math.isfinite(gv):
                break
            w = min(max(w - rv / gv, lo), hi)
        if abs(best[1]) <= tol:
            break
    return best
