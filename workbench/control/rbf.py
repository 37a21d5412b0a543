"""The RBF-NARX model inverted for its command by Newton steps (the torch part: ``workbench.rbf.inverse``)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from workbench.control.limits import REACHED, SATURATED, UNREACHABLE, bound_inputs, channel_scales
from workbench.control.polynomial import command_channels
from workbench.rbf.fitted import RBFFitted
from workbench.rbf.inverse import CommandMap, single_thread


class RBFInverse:
    """``fitted`` solved for its ``command`` channel (same interface as ``PolynomialInverse``).

    The regressor row of y(k) is [y(k-1..k-ylag), u_j(k-1..k-xlag_j)]: the command enters at lags
    1..xlag, so the delay is 1. ``scales`` as for the polynomial inverse (model = physical / scale).
    Derived channels of the command are refused (the network reads each channel as a separate input).
    """

    kind = "rbf"

    def __init__(
        self, fitted: RBFFitted, command: str, scales: Mapping[str, float] | None = None, *, tol: float = 1e-9
    ) -> None:
        self.fitted = fitted
        self.command = str(command)
        self.input_names = tuple(fitted.input_names)
        kinds = command_channels(self.input_names, self.command)
        if len(kinds) > 1:
            raise ValueError(f"RBF inverse: input channel(s) {sorted(set(kinds) - {command})} derive from the command")
        self.scale = channel_scales(scales, (*self.input_names, fitted.output_name))
        self.sy = self.scale[fitted.output_name]
        self.delay = 1
        self.max_lag = int(fitted.max_lag)
        self.tol = float(tol)
        j = self.input_names.index(self.command)
        self.column = fitted.ylag + sum(fitted.xlags[:j])  # the command at lag 1
        self.map = CommandMap(fitted, self.column)
        self._U: np.ndarray | None = None

    def session(self):
        """The context a tracking run holds: torch on one thread."""
        return single_thread()

    def bind(self, inputs: Mapping[str, Any]) -> RBFInverse:
        """The other input channels over a record (physical, (N,) each); returns self."""
        self._U = bound_inputs(self.input_names, self.command, inputs, self.scale)
        return self

    @property
    def record_length(self) -> int | None:
        """The samples of the record bound by :meth:`bind` (None before, or without other inputs)."""
        others = [ch for ch in self.input_names if ch != self.command]
        return None if self._U is None or not others else int(self._U.shape[0])

    def _row(self, k: int, y: Sequence[float], c: Sequence[float]) -> np.ndarray:
        f = self.fitted
        cols = [y[k - i] / self.sy for i in range(1, f.ylag + 1)]
        for j, (ch, xl) in enumerate(zip(self.input_names, f.xlags)):
            if ch == self.command:
                cols += [c[k - i] / self.scale[ch] for i in range(1, xl + 1)]
            else:
                cols += [self._U[k - i, j] for i in range(1, xl + 1)]
        return np.asarray(cols, dtype=float)

    def predict(self, k: int, y: Sequence[float], c: Sequence[float]) -> float:
        """The network's one-step output y(k) in physical units, from the outputs ``y`` and commands ``c``
        before k (absolute indices) and the bound record's other inputs.
        """
        return self.map.value(self._row(k, y, c)) * self.sy

    def solve(
        self, k: int, target: float, y: Sequence[float], c: Sequence[float], lo: float, hi: float, previous: float
    ) -> tuple[float, int]:
        """The command c(k-1) in [lo, hi] for y(k) = ``target`` (physical): (command, status)."""
        s = self.scale[self.command]
        row = self._row(k, y, c)
        row[self.column] = 0.0  # the unknown (not yet chosen: NaN in the loop's buffer)
        w, r = self.map.solve(row, target / self.sy, lo / s, hi / s, previous / s, tol=self.tol)
        if abs(r) <= self.tol:
            return w * s, REACHED
        return w * s, (SATURATED if w in (lo / s, hi / s) else UNREACHABLE)
