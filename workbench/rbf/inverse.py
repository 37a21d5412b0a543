"""The RBF-NARX one-step map solved for one regressor (the command) by Newton steps.

Used by ``workbench.control.rbf`` (the control layer imports no torch). Only one regressor varies while a
step is solved, so the map is split once per step: the Gaussian units' squared distances over the other
regressors and the linear part over them are constants, and the Newton iteration runs on the one-variable
remainder, f(w) = ȳ + s_y (Σ_i a_i exp(−(d_i + ((z(w) − c_i)/w_i)²)) + b + l_rest + l_c z(w)),
z(w) = (w − x̄_c)/s_c: the same function as the network's forward pass (``rbf.network.RBFNet``), with its
derivative written out (NumPy on (starts, units) arrays: 0.6 ms a solve where torch autograd on the same
few values took 2.4 ms; the tests compare it with autograd).
"""

from __future__ import annotations

import numpy as np
import torch

from workbench.core.newton import solve_scalar
from workbench.rbf.device import torch_threads
from workbench.rbf.fitted import RBFFitted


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
        self.c_col, self.iw_col = self.centers[:, self.col].copy(), self.iw[:, self.col].copy()
        self.l_c = 0.0 if self.lin is None else float(self.lin[self.col])

    def value(self, row: np.ndarray) -> float:
        """The one-step output for a regressor row (D,) (NumPy; the network's forward pass)."""
        z = (np.asarray(row, float) - self.xm) / self.xs
        d2 = (((z - self.centers) * self.iw) ** 2).sum(axis=1)
        out = float(np.exp(-d2) @ self.a) + self.b + (0.0 if self.lin is None else float(z @ self.lin))
        return self.ym + self.ys * out

    def _split(self, row: np.ndarray) -> tuple[np.ndarray, float]:
        z = (np.asarray(row, float) - self.xm) / self.xs
        o = self.others
        d_rest = (((z[o] - self.centers[:, o]) * self.iw[:, o]) ** 2).sum(axis=1)
        lin_rest = self.b + (0.0 if self.lin is None else float(z[o] @ self.lin[o]))
        return d_rest, lin_rest

    def residual(
        self, d_rest: np.ndarray, lin_rest: float, target: float, w: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """f(w) − target and its derivative df/dw at the commands ``w`` (B,), each (B,): the one-variable
        remainder of the map (module docstring), differentiated by hand,
        df/dw = s_y (Σ_i a_i e_i (−2 (z − c_i) / w_i²) + l_c) / s_c, e_i = exp(−(d_i + ((z − c_i)/w_i)²))."""
        xs = float(self.xs[self.col])
        zc = (w - float(self.xm[self.col])) / xs
        q = (zc[:, None] - self.c_col) * self.iw_col  # (B, C)
        e = np.exp(-(d_rest + q * q)) * self.a  # (B, C)
        r = self.ym + self.ys * (e.sum(axis=1) + lin_rest + self.l_c * zc) - target
        g = self.ys * ((e * (-2.0 * q * self.iw_col)).sum(axis=1) + self.l_c) / xs
        return r, g

    def solve(self, row, target, lo, hi, start, *, iterations: int = 8, tol: float = 1e-9) -> tuple[float, float]:
        """w in [lo, hi] with f(row with w) = ``target`` (:func:`workbench.core.newton.solve_scalar`: Newton from
        ``start``, the previous command, whose branch is kept, then from evenly spaced commands). Returns
        (w, f(w) − target)."""
        d_rest, lin_rest = self._split(row)
        return solve_scalar(
            lambda w: self.residual(d_rest, lin_rest, target, w), lo, hi, start, iterations=iterations, tol=tol
        )


def single_thread():
    """torch on one intra-op thread for a tracking run (tensors of a few dozen values: more threads only wait)."""
    return torch_threads(1)


def newton_command(
    fitted: RBFFitted, row: np.ndarray, column: int, target: float, lo: float, hi: float, start: float, **kw
) -> tuple[float, float]:
    """:meth:`CommandMap.solve` for one row (builds the map; a loop keeps one ``CommandMap``)."""
    return CommandMap(fitted, column).solve(row, target, lo, hi, start, **kw)
