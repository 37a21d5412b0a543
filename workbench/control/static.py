"""The static inverse: a steady-state output map y_s(v, u) looked up at the measured velocity, no dynamics.

The usual baseline of MR-damper control: the force–velocity–voltage map of constant-velocity tests
(``systems.damper_plant.constant_velocity_force``), interpolated linearly in the velocity and solved for
the command along the command grid (piecewise linear; outside the map's range the command saturates).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.control.limits import REACHED, SATURATED


class StaticInverse:
    """Table ``table[i, j]`` = y_s(velocities[i], commands[j]), both grids increasing."""

    def __init__(self, velocities: Any, commands: Any, table: Any) -> None:
        self.v = np.asarray(velocities, dtype=float)
        self.u = np.asarray(commands, dtype=float)
        self.table = np.asarray(table, dtype=float)
        if self.table.shape != (self.v.size, self.u.size):
            raise ValueError(f"table has shape {self.table.shape}, the grids give ({self.v.size}, {self.u.size})")
        for name, g in (("velocities", self.v), ("commands", self.u)):
            if g.size < 2 or not np.all(np.diff(g) > 0):
                raise ValueError(f"{name} grid must have at least 2 strictly increasing values")

    def map_at(self, v: float) -> np.ndarray:
        """y_s(v, commands) (n_u,), linear in v between the grid's velocities (clamped at its ends)."""
        i = int(np.clip(np.searchsorted(self.v, v) - 1, 0, self.v.size - 2))
        t = float(np.clip((v - self.v[i]) / (self.v[i + 1] - self.v[i]), 0.0, 1.0))
        return (1.0 - t) * self.table[i] + t * self.table[i + 1]

    def command(self, v: float, target: float) -> tuple[float, int]:
        """The command whose steady-state output at velocity ``v`` is ``target`` (status REACHED), else
        the command of the nearest output of the map (SATURATED)."""
        f = self.map_at(v)
        e = f - target
        cross = np.flatnonzero(np.sign(e[:-1]) * np.sign(e[1:]) <= 0)
        if cross.size:
            j = int(cross[0])
            den = f[j + 1] - f[j]
            s = 0.0 if den == 0.0 else (target - f[j]) / den
            return float(self.u[j] + s * (self.u[j + 1] - self.u[j])), REACHED
        return float(self.u[int(np.argmin(np.abs(e)))]), SATURATED

    def commands(self, velocity: Any, target: Any) -> tuple[np.ndarray, np.ndarray]:
        """Commands (N,) and statuses (N,) for a record of velocities and targets."""
        out = [self.command(float(v), float(t)) for v, t in zip(np.asarray(velocity), np.asarray(target))]
        return np.array([c for c, _ in out]), np.array([s for _, s in out], dtype=np.int8)
