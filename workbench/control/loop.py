"""The tracking loop: an inverted model commands a plant so that its output follows a target (docs/design.md,
"Control").

Timing (the data recipe's): the plant ramps its command linearly over each sample interval, so the output
y(k) needs the command c(k), and a controller choosing c(k) has measured y up to y(k−1). With the model's
delay d (c(k) acts first on y(k + d)) the step k is:

1. the outputs y(k), ..., y(k + d − 1) are predicted by the model (they depend on commands up to c(k−1)),
   from the plant's measured outputs up to y(k−1) (``mode="feedback"``: feedforward with measured
   feedback, as a real controller runs) or from the model's own simulated outputs (``"feedforward"``);
2. the model equation for y(k + d) is solved for c(k) = the command that makes it y_d(k + d), within the
   actuator limits (saturation; a step where no admissible command reaches y_d is marked);
3. the plant is stepped with c(k) and returns y(k).

The first ``start`` = max_lag samples get the initial commands; the last d samples hold the last command.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from workbench.control.limits import REACHED, SATURATED, UNREACHABLE, ActuatorLimits
from workbench.core.validation import check_bound, check_finite, numeric_array, positive

MODES = ("feedback", "feedforward")


class CommandInverse(Protocol):
    """A model solved for its command (``PolynomialInverse``, ``RBFInverse``, ``NeuralSSInverse``); values
    physical, indices absolute; ``kind`` names the model's kind in reports."""

    kind: str
    delay: int
    max_lag: int

    def predict(self, k: int, y: Any, c: Any) -> float:
        """The model's output y(k) (physical units) from the outputs ``y`` and commands ``c`` before it (both
        indexable by absolute sample, length N)."""
        ...

    def solve(self, k: int, target: float, y: Any, c: Any, lo: float, hi: float, previous: float) -> tuple[float, int]:
        """The command c(k − delay) in [``lo``, ``hi``] that makes y(k) = ``target``, and its status.

        Parameters
        ----------
        k : int
            The absolute sample whose output is targeted.
        target : float
            y_d(k), in the output's unit.
        y, c : sequence of float
            The outputs and commands so far (length N, absolute indices; NaN where not yet known).
        lo, hi : float
            The admissible command interval of this step (actuator range and rate limit), the command's unit.
        previous : float
            The last command c(k − delay − 1), the tie-break where several commands reach the target.

        Returns
        -------
        command : float
            The command chosen.
        status : int
            ``limits.REACHED``, ``SATURATED`` (no admissible command reaches it: the nearest end) or ``UNREACHABLE``.
        """
        ...


class Plant(Protocol):
    """``step(c_k) -> y(k)``: apply the command at the next sample and return the output there."""

    def step(self, command: float) -> float:
        """Apply ``command`` (the command's unit) over the next sample interval; the output y(k) there."""
        ...


class ModelPlant:
    """The model itself as the plant (y(k) = the model's prediction from its own past): with it the
    feedback loop tracks any target within the limits exactly (a check of the loop's bookkeeping)."""

    def __init__(self, inverse: CommandInverse, n: int, initial_outputs: Any) -> None:
        self.inverse = inverse
        self.y = [math.nan] * n
        self.c = [math.nan] * n
        self.init = [float(v) for v in np.asarray(initial_outputs, dtype=float)]
        self.k = -1

    def step(self, command: float) -> float:
        """Record ``command`` as c(k) of the next sample k; y(k) is the initial output there, else the model's
        prediction from its own past."""
        self.k += 1
        k = self.k
        self.c[k] = float(command)
        self.y[k] = self.init[k] if k < len(self.init) else self.inverse.predict(k, self.y, self.c)
        return self.y[k]


@dataclass
class ControlRun:
    """One run of the control loop (reference tracking: not a recording of :mod:`workbench.tracking`), arrays
    (N,) in physical units.

    ``target`` y_d, ``output`` the plant's y, ``command`` c, ``model_output`` the model's y (its one-step
    prediction from measured outputs in feedback mode, its own free run in feedforward mode), ``status``
    per controlled step (``limits.REACHED``/``SATURATED``/``UNREACHABLE``; -1 where no command was
    solved for); controlled samples (those whose output a solved command set) are k >= ``first``.
    """

    mode: str
    target: np.ndarray
    output: np.ndarray
    command: np.ndarray
    model_output: np.ndarray
    status: np.ndarray
    first: int
    metrics: dict[str, float] = field(default_factory=dict)
    diverged_at: int | None = None  # feedforward: the sample where the model's own run left the bound


def tracking_metrics(
    target: np.ndarray, output: np.ndarray, command: np.ndarray, status: np.ndarray, first: int
) -> dict[str, float]:
    """NRMSE = RMS(y − y_d)/RMS(y_d) over the controlled samples, shares of saturated / unreachable
    steps, RMS command (the command's unit), RMS error (the output's unit)."""
    e = output[first:] - target[first:]
    rms_t = float(np.sqrt(np.mean(target[first:] ** 2)))
    rms_e = float(np.sqrt(np.mean(e**2))) if np.all(np.isfinite(e)) else math.inf
    solved = status[status >= 0]
    n = max(1, solved.size)
    return {
        "nrmse": rms_e / rms_t if rms_t > 0 else math.inf,
        "rms_error": rms_e,
        "saturated_share": float(np.sum(solved == SATURATED)) / n,
        "unreachable_share": float(np.sum(solved == UNREACHABLE)) / n,
        "rms_command": float(np.sqrt(np.mean(command[first:] ** 2))),
    }


def _initial(initial_command: Any, n: int, start: int, limits: ActuatorLimits) -> list[float]:
    """The first ``start`` commands, finite and within ``limits`` (ValueError naming the value, in volts or
    the command's unit: the plant is never sent a command beyond the actuator's range)."""
    c0 = numeric_array(initial_command, "initial_command")
    c0 = np.full(start, float(c0)) if c0.ndim == 0 else c0
    if c0.ndim != 1 or c0.shape[0] < start or not np.all(np.isfinite(c0[:start])):
        raise ValueError(f"initial_command must give {start} finite commands (the model's max_lag), got {c0.shape}")
    outside = [float(v) for v in c0[:start] if not limits.lo <= v <= limits.hi]
    if outside:
        raise ValueError(
            f"initial_command {outside[0]!r} is outside the actuator limits [{limits.lo!r}, {limits.hi!r}]"
        )
    return [float(v) for v in c0[:start]] + [math.nan] * (n - start)


def _target(target: Any, inverse: CommandInverse) -> np.ndarray:
    """The target (N,) checked: finite (a NaN would make every error metric meaningless), longer than
    max_lag + delay, and no longer than the record the inverse was bound to (``record_length``)."""
    yd = numeric_array(target, "target")
    if yd.ndim != 1:
        raise ValueError(f"target must be one-dimensional (N,), got shape {yd.shape}")
    check_finite(yd, "target")
    n, need = yd.shape[0], int(inverse.max_lag) + int(inverse.delay)
    if n <= need:
        raise ValueError(f"target has {n} samples; the loop needs more than max_lag + delay = {need}")
    length = getattr(inverse, "record_length", None)
    if length is not None and n > length:
        raise ValueError(
            f"target has {n} samples but the inverse was bound to a record of {length} (bind() a record as long)"
        )
    return yd


def track(
    inverse: CommandInverse,
    plant: Plant,
    target: Any,
    limits: ActuatorLimits,
    *,
    mode: str = "feedback",
    initial_command: Any,
    dt: float = 1.0,
    bound: float = math.inf,
) -> ControlRun:
    """Drive ``plant`` with the commands of ``inverse`` so that its output follows ``target`` (N,).

    ``initial_command``: a scalar or the first max_lag commands; ``dt``: the sample interval (for the rate
    limit). A model output that is non-finite or beyond ``bound`` (a number > 0, ``inf`` for none; ValueError
    otherwise) (a diverged feedforward run) stops the control: the command is held from there and ``diverged_at`` says where. Returns :class:`ControlRun`.
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {list(MODES)}, got {mode!r}")
    yd = _target(target, inverse)
    positive(dt, "dt")
    bound = check_bound(bound)  # a NaN, 0 or negative bound would stop the loop at its first step
    with getattr(inverse, "session", contextlib.nullcontext)():  # e.g. torch on one thread for the RBF inverse
        return _track(inverse, plant, yd, limits, mode, initial_command, dt, bound)


def _track(inverse, plant, yd, limits, mode, initial_command, dt, bound) -> ControlRun:
    """The loop of :func:`track` (module docstring: steps 1-3)."""
    n, d, start = yd.shape[0], int(inverse.delay), int(inverse.max_lag)
    c = _initial(initial_command, n, start, limits)
    y_meas = [plant.step(c[k]) for k in range(start)]
    y = list(y_meas) + [math.nan] * (n - start)  # the outputs the model reads
    model_y = list(y)
    status = [-1] * n
    for k in range(start, start + d):  # feedforward: the model's outputs the initial commands set
        model_y[k] = y[k] = inverse.predict(k, y, c)
    diverged = None
    for k in range(start, n):
        if k + d >= n or diverged is not None:  # nothing left to target, or the model's run diverged: hold
            c[k] = c[k - 1]
        else:
            if mode == "feedback":
                y[k - 1] = y_meas[k - 1]
                for j in range(k, k + d):
                    y[j] = inverse.predict(j, y, c)
            lo, hi = limits.interval(c[k - 1], dt)
            c[k], status[k] = inverse.solve(k + d, float(yd[k + d]), y, c, lo, hi, c[k - 1])
            model_y[k + d] = v = inverse.predict(k + d, y, c)
            if not (math.isfinite(c[k]) and abs(v) <= bound):
                diverged, c[k], status[k] = k + d, c[k - 1], -1
            if mode == "feedforward":
                y[k + d] = model_y[k + d]
        y_meas.append(plant.step(c[k]))
    out = np.asarray(y_meas)
    cmd, st = np.asarray(c), np.asarray(status, dtype=np.int8)
    first = start + d
    metrics = tracking_metrics(yd, out, cmd, st, first)
    return ControlRun(mode, yd, out, cmd, np.asarray(model_y), st, first, metrics, diverged)


def open_loop(plant: Plant, commands: Any) -> np.ndarray:
    """The plant's outputs (N,) under a fixed command sequence (the passive and static baselines)."""
    return np.asarray([plant.step(float(v)) for v in np.asarray(commands, dtype=float)])


__all__ = [
    "MODES",
    "REACHED",
    "CommandInverse",
    "ControlRun",
    "ModelPlant",
    "Plant",
    "open_loop",
    "track",
    "tracking_metrics",
]
