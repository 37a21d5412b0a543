"""The RBF-NARX one-step map solved for one regressor (the command) by Newton steps, torch autograd.

Used by ``workbench.control.rbf`` (the control layer imports no torch). Only one regressor varies while a
step is solved, so the map is split once per step: the Gaussian units' squared distances over the other
regressors and the linear part over them are constants (NumPy), and the Newton iteration runs torch
autograd on the one-variable remainder, f(w) = ȳ + s_y (Σ_i a_i exp(−(d_i + ((z(w) − c_i)/w_i)²)) + b +
l_rest + l_c z(w)), z(w) = (w − x̄_c)/s_c: the same function as the network's forward pass
(``rbf.network.RBFNet``), a few tiny tensor operations per step instead of the whole network's.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from workbench.rbf.device import torch_threads
from workbench.rbf.fitted import RBFFitted
from workbench.rbf.network import DTYPE

#: starting points of the batched Newton iteration when the start from the previous command fails
SCAN_POINTS = 8


class CommandMap:
    """The one-step map of ``fitted`` as a function of regressor ``column`` (the command), rows in model units."""

    def __init__(self, fitted: RBFFitted, column: int) -> None:
        net = fitted.net
        with torch.no_grad():
            self.centers = net.centers.detach().cpu().numpy().astype(float)  # (C, D)
            self.iw = np.exp(-net.log_width.detach().cpu().numpy().astype(float))  # (C, D): 1 / width
            self.a = net.weight.detach().cpu().numpy().astype(float)
            self.b = float(net.bias.detach().cpu())
            self.lin = None if net.linear is None else net.linear.detach().cpu().numpy().astype(float)
        self.xm, self.xs = np.asarray(fitted.x_mean, float), np.asarray(fitted.x_std, float)
        self.ym, self.ys = float(fitted.y_mean), float(fitted.y_std)
        self.col = int(column)
        self.others = np.array([d for d in range(self.centers.shape[1]) if d != self.col], dtype=int)
        t = lambda v: torch.as_tensor(np.ascontiguousarray(v), dtype=DTYPE)
        self.t_c, self.t_iw, self.t_a = t(self.centers[:, self.col]), t(self.iw[:, self.col]), t(self.a)
        self.l_c = 0.0 if self.lin is None else float(self.lin[self.col])

    def value(self, row: np.ndarray) -> float:
        """The one-step output for a regressor row (D,) (NumPy; the network's forward pass)."""
        z = (np.asarray(row, float) - self.xm) / self.xs
        d2 = (((z - self.centers) * self.iw) ** 2).sum(axis=1)
        out = float(np.exp(-d2) @ self.a) + self.b + (0.0 if self.lin is None else float(z @ self.lin))
        return self.ym + self.ys * out

    def _split(self, row: np.ndarray) -> tuple[torch.Tensor, float]:
        z = (np.asarray(row, float) - self.xm) / self.xs
        o = self.others
        d_rest = (((z[o] - self.centers[:, o]) * self.iw[:, o]) ** 2).sum(axis=1)
        lin_rest = self.b + (0.0 if self.lin is None else float(z[o] @ self.lin[o]))
        return torch.as_tensor(d_rest, dtype=DTYPE), lin_rest

    def _newton(self, d_rest, lin_rest, target, w0, lo, hi, iterations, tol):
        """Batched projected Newton from the starts ``w0``: the best (w, residual) of each start."""
        xm, xs = float(self.xm[self.col]), float(self.xs[self.col])
        w = torch.tensor(w0, dtype=DTYPE)
        best_w, best_r = w.clone(), torch.full_like(w, math.inf)
        for _ in range(iterations):
            wt = w.detach().requires_grad_(True)
            zc = (wt - xm) / xs
            d2 = d_rest + ((zc[:, None] - self.t_c) * self.t_iw) ** 2  # (B, C)
            r = self.ym + self.ys * (torch.exp(-d2) @ self.t_a + lin_rest + self.l_c * zc) - target
            (g,) = torch.autograd.grad(r.sum(), wt)  # the starts are independent: d r_i / d w_i
            r, g = r.detach(), g.detach()
            better = r.abs() < best_r.abs()
            best_w, best_r = torch.where(better, wt.detach(), best_w), torch.where(better, r, best_r)
            if bool((best_r.abs() <= tol).any()):
                break
            w = (wt.detach() - torch.where(g != 0, r / g, torch.zeros_like(r))).clamp(lo, hi)
        return best_w.tolist(), best_r.tolist()

    def solve(self, row, target, lo, hi, start, *, iterations: int = 8, tol: float = 1e-9) -> tuple[float, float]:
        """w in [lo, hi] with f(row with w) = ``target``: Newton from ``start`` (the previous command: its branch
        is kept), then, if it does not reach |residual| <= ``tol``, from ``SCAN_POINTS`` evenly spaced commands
        at once. Returns (w, f(w) − target): a start that reaches the target (the one nearest ``start``), else
        the smallest residual found."""
        d_rest, lin_rest = self._split(row)
        w0 = min(max(float(start), lo), hi)
        ws, rs = self._newton(d_rest, lin_rest, target, [w0], lo, hi, iterations, tol)
        if abs(rs[0]) > tol:
            w2, r2 = self._newton(
                d_rest, lin_rest, target, np.linspace(lo, hi, SCAN_POINTS).tolist(), lo, hi, iterations, tol
            )
            ws, rs = ws + w2, rs + r2
        reached = [i for i, v in enumerate(rs) if abs(v) <= tol]
        if reached:
            i = min(reached, key=lambda j: abs(ws[j] - start))
        else:
            i = min(range(len(rs)), key=lambda j: abs(rs[j]))
        return ws[i], rs[i]


def single_thread():
    """torch on one intra-op thread for a tracking run (tensors of a few dozen values: more threads only wait)."""
    return torch_threads(1)


def newton_command(
    fitted: RBFFitted, row: np.ndarray, column: int, target: float, lo: float, hi: float, start: float, **kw
) -> tuple[float, float]:
    """:meth:`CommandMap.solve` for one row (builds the map; a loop keeps one ``CommandMap``)."""
    return CommandMap(fitted, column).solve(row, target, lo, hi, start, **kw)
