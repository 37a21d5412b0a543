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

#: starting points of the batched Newton iteration besides the previous command (evenly spaced in [lo, hi])
SCAN_POINTS = 8


def _output(fitted: RBFFitted, rows: torch.Tensor) -> torch.Tensor:
    return fitted.y_mean + fitted.y_std * fitted.net((rows - fitted._xm) / fitted._xs)


def _newton(
    fitted: RBFFitted,
    base: torch.Tensor,
    onehot: torch.Tensor,
    column: int,
    target: float,
    w0: list[float],
    lo: float,
    hi: float,
    iterations: int,
    tol: float,
) -> tuple[list[float], list[float]]:
    """Batched projected Newton from the starts ``w0``: the best (w, residual) of each start."""
    w = torch.tensor(w0, dtype=DTYPE, device=base.device)
    best_w, best_r = w.clone(), torch.full_like(w, math.inf)
    for _ in range(iterations):
        wt = w.detach().requires_grad_(True)
        r = _output(fitted, base + (wt[:, None] - base[column]) * onehot) - target
        (g,) = torch.autograd.grad(r.sum(), wt)  # rows are independent: d r_i / d w_i
        r, g = r.detach(), g.detach()
        better = r.abs() < best_r.abs()
        best_w, best_r = torch.where(better, wt.detach(), best_w), torch.where(better, r, best_r)
        if bool((best_r.abs() <= tol).any()):
            break
        step = torch.where(g != 0, r / g, torch.zeros_like(r))
        w = (wt.detach() - step).clamp(lo, hi)
    return best_w.tolist(), best_r.tolist()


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
    tol: float = 1e-9,
) -> tuple[float, float]:
    """w in [lo, hi] with f(row[column] = w) = ``target``: projected Newton steps, the derivative by
    autograd, from ``start`` (the previous command: its branch is kept); if they do not reach |residual|
    <= ``tol``, from ``SCAN_POINTS`` evenly spaced commands at once (one batched evaluation per step).
    Returns (w, f(w) - target) in model units: a start that reaches the target (the one nearest ``start``),
    else the smallest residual found.
    """
    base = torch.as_tensor(np.asarray(row, dtype=float), dtype=DTYPE, device=fitted.device)
    onehot = torch.zeros_like(base)
    onehot[column] = 1.0
    ws, rs = _newton(fitted, base, onehot, column, target, [min(max(float(start), lo), hi)], lo, hi, iterations, tol)
    if abs(rs[0]) > tol:
        scan = np.linspace(lo, hi, SCAN_POINTS).tolist()
        w2, r2 = _newton(fitted, base, onehot, column, target, scan, lo, hi, iterations, tol)
        ws, rs = ws + w2, rs + r2
    reached = [i for i, v in enumerate(rs) if abs(v) <= tol]
    i = min(reached, key=lambda j: abs(ws[j] - start)) if reached else min(range(len(rs)), key=lambda j: abs(rs[j]))
    return ws[i], rs[i]
