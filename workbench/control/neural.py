"""The neural state-space model inverted for its command by Newton steps (the torch part:
``workbench.neural.inverse``, read once into NumPy arrays).

A state-space model has no regressor of measured outputs; its prediction of y(j) from the measurements is
the encoder's state at j − 1 from the window before it, one state step with the inputs at j − 1 and the
output map with the inputs at j (``NeuralSSFitted.predict(steps=2)``, :class:`NeuralSSInverse`). The command
chosen at k acts on y(k + 1) through the state step and on y(k) through the model's direct feedthrough; the
inverse has delay 1 and holds the command over both samples while it solves (c(k + 1) = c(k)): where the
next command differs, the feedthrough moves y(k + 1) by D_c·(c(k + 1) − c(k)) — the feedback loop's next
measurement corrects it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from workbench.control.limits import REACHED, SATURATED, UNREACHABLE, bound_inputs, channel_scales
from workbench.control.polynomial import command_channels
from workbench.core.newton import solve_scalar
from workbench.neural.fitted import NeuralSSFitted
from workbench.neural.inverse import StateSpaceMap


class NeuralSSInverse:
    """``fitted`` solved for its ``command`` channel (the interface of ``PolynomialInverse``).

    Parameters
    ----------
    fitted : NeuralSSFitted
        The model.
    command : str
        The input channel solved for (a channel derived from it is refused: the network reads every channel
        as a separate input).
    scales : mapping of str to float, optional
        channel -> scale, model value = physical / scale (None: physical units).
    tol : float
        |residual| (model units of the output) below which a target counts as reached.

    Attributes
    ----------
    delay : int
        1: the command chosen at k is solved for y(k + 1).
    max_lag : int
        The encoder's window + 1: a prediction of y(j) reads the outputs up to j − 2 and the inputs up to j.
    """

    kind = "neural_ss"

    def __init__(
        self, fitted: NeuralSSFitted, command: str, scales: Mapping[str, float] | None = None, *, tol: float = 1e-9
    ) -> None:
        self.fitted, self.command = fitted, str(command)
        self.input_names = tuple(fitted.input_names)
        kinds = command_channels(self.input_names, self.command)
        if len(kinds) > 1:
            raise ValueError(
                f"neural_ss inverse: input channel(s) {sorted(set(kinds) - {command})} derive from the command"
            )
        self.scale = channel_scales(scales, (*self.input_names, fitted.output_name))
        self.sy = self.scale[fitted.output_name]
        self.map = StateSpaceMap(fitted)
        self.j = self.input_names.index(self.command)
        self.window = int(fitted.max_lag)
        self.delay, self.max_lag, self.tol = 1, self.window + 1, float(tol)
        self._Ut: np.ndarray | None = None  # (N, n_u) standardised, the command's column unused
        sc = self.map.scaler
        self._mu, self._sigma = float(sc.u_mean[self.j]), float(sc.u_std[self.j])

    def bind(self, inputs: Mapping[str, Any]) -> NeuralSSInverse:
        """The other input channels over a record (physical, (N,) each); returns self."""
        U = bound_inputs(self.input_names, self.command, inputs, self.scale)
        self._Ut = self.map.scaler.inputs(U)
        return self

    @property
    def record_length(self) -> int | None:
        """The samples of the record bound by :meth:`bind` (None before, or without other inputs)."""
        others = [ch for ch in self.input_names if ch != self.command]
        return None if self._Ut is None or not others else int(self._Ut.shape[0])

    def _inputs(self, k: int, commands: Any) -> np.ndarray:
        """Standardised inputs ũ (len(commands), n_u) at sample ``k`` with the command column set to
        ``commands`` (model units)."""
        w = np.atleast_1d(np.asarray(commands, dtype=float))
        row = self._Ut[k] if self._Ut is not None else np.zeros(len(self.input_names))
        U = np.repeat(row[None, :], w.size, axis=0)
        U[:, self.j] = (w - self._mu) / self._sigma
        return U

    def _state_before(self, j: int, y: Sequence[float], c: Sequence[float]) -> np.ndarray:
        """The encoder's state x(j − 1) from the outputs and inputs at j − 1 − window .. j − 2."""
        a, b = j - 1 - self.window, j - 1
        yt = self.map.scaler.outputs(np.asarray(y[a:b], dtype=float) / self.sy)
        s = self.scale[self.command]
        if self._Ut is not None:
            U = self._Ut[a:b].copy()
        else:
            U = np.zeros((b - a, len(self.input_names)))
        U[:, self.j] = (np.asarray(c[a:b], dtype=float) / s - self._mu) / self._sigma
        return self.map.encode(yt, U)

    def _value(self, ym: np.ndarray) -> np.ndarray:
        return self.map.scaler.output_values(ym)

    def predict(self, k: int, y: Sequence[float], c: Sequence[float]) -> float:
        """y(k) (physical) from y up to k − 2 and the commands up to k (c(k) held from c(k − 1) while unknown)."""
        s = self.scale[self.command]
        x0 = self._state_before(k, y, c)
        ck = c[k] if np.isfinite(c[k]) else c[k - 1]
        x1 = self.map.step(x0, self._inputs(k - 1, c[k - 1] / s))
        return float(self._value(self.map.output(x1, self._inputs(k, ck / s)))[0]) * self.sy

    def residual(self, k: int, target: float, x0: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """y(k) − ``target`` (model units) and its derivative for the commands ``w`` (B,) (model units) held at
        k − 1 and k, the state x(k − 1) = ``x0``."""
        yt, dyt = self.map.output_derivative(x0, self._inputs(k - 1, w), self._inputs(k, w), self.j)
        return self._value(yt) - target, self.map.scaler.y_std * dyt / self._sigma

    def solve(
        self, k: int, target: float, y: Sequence[float], c: Sequence[float], lo: float, hi: float, previous: float
    ) -> tuple[float, int]:
        """The command c(k − 1) = c(k) in [lo, hi] for y(k) = ``target`` (physical): (command, status)."""
        s = self.scale[self.command]
        x0 = self._state_before(k, y, c)
        t = target / self.sy
        w, r = solve_scalar(lambda w: self.residual(k, t, x0, w), lo / s, hi / s, previous / s, tol=self.tol)
        if abs(r) <= self.tol:
            return w * s, REACHED
        return w * s, (SATURATED if w in (lo / s, hi / s) else UNREACHABLE)
