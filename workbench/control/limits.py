"""Actuator limits: amplitude [lo, hi] and an optional rate limit, enforced by saturation."""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

#: status of a controlled step: the command reaches the target / it is held at an amplitude or rate limit
#: because the exact solution lies beyond it / no admissible command reaches the target and the best one
#: lies inside the limits (no real solution at all, or the command has no effect at this step)
REACHED, SATURATED, UNREACHABLE = 0, 1, 2
STATUS_NAMES = {REACHED: "reached", SATURATED: "saturated", UNREACHABLE: "unreachable"}


def _real(v: object) -> bool:
    """A real number of any kind (Python's, NumPy's float32/int64, ...), not a bool."""
    return isinstance(v, numbers.Real) and not isinstance(v, bool) and type(v).__name__ != "bool_"


def channel_scales(scales: Mapping[str, float] | None, channels: Iterable[str]) -> dict[str, float]:
    """The scale of each of ``channels`` for an inverse (model value = physical / scale; 1 where ``scales``
    names none), each a positive finite number.

    Parameters
    ----------
    scales
        channel -> scale, or None (physical units).
    channels
        The model's input channels and its output.

    Returns
    -------
    dict
        channel -> scale (float).

    Raises
    ------
    ValueError
        Naming the channel whose scale is not a positive finite number (a zero scale divides by zero).
    """
    given = dict(scales or {})
    out = {}
    for ch in channels:
        v = given.get(ch, 1.0)
        if not (_real(v) and math.isfinite(float(v)) and float(v) > 0):
            raise ValueError(f"scales[{ch!r}] must be a positive finite number (model = physical / scale), got {v!r}")
        out[ch] = float(v)
    return out


@dataclass(frozen=True)
class ActuatorLimits:
    """Command limits in physical units: ``lo <= u <= hi`` and ``|u(k) - u(k-1)| <= rate * dt``.

    ``rate`` (units of the command per second) is optional (None: no rate limit). ``ValueError`` names
    the offending field.
    """

    lo: float
    hi: float
    rate: float | None = None

    def __post_init__(self) -> None:
        for name in ("lo", "hi"):
            v = getattr(self, name)
            if not _real(v) or not math.isfinite(v):
                raise ValueError(f"limits.{name} must be a finite number, got {v!r}")
        if not self.lo < self.hi:
            raise ValueError(f"limits: lo must be below hi, got lo={self.lo!r}, hi={self.hi!r}")
        r = self.rate
        if r is not None and (not _real(r) or not (r > 0 and math.isfinite(r))):
            raise ValueError(f"limits.rate must be a positive finite number or None, got {r!r}")

    def interval(self, previous: float, dt: float) -> tuple[float, float]:
        """The admissible commands of a step after ``previous``: [lo, hi] ∩ [prev - rate·dt, prev + rate·dt]."""
        if not _real(dt) or not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite sample interval (s), got {dt!r}")
        if self.rate is None:
            return float(self.lo), float(self.hi)
        d = self.rate * dt
        prev = min(max(previous, self.lo), self.hi)
        return max(self.lo, prev - d), min(self.hi, prev + d)


def bound_inputs(
    channels: Sequence[str], command: str, inputs: Mapping[str, Any], scale: Mapping[str, float]
) -> np.ndarray:
    """The model-unit input matrix (N, len(channels)) of a record's other channels (``inputs``: channel -> (N,)
    physical values, model value = physical / ``scale``), the command's column zero (it is solved for);
    ValueError naming the channels ``inputs`` lacks."""
    others = [ch for ch in channels if ch != command]
    missing = [ch for ch in others if ch not in inputs]
    if missing:
        raise ValueError(f"inputs lack channel(s) {missing}; the model reads {others}")
    n = len(np.asarray(inputs[others[0]])) if others else 0
    return np.column_stack(
        [np.asarray(inputs[ch], float) / scale[ch] if ch in inputs else np.zeros(n) for ch in channels]
    )
