"""The Spencer MR damper as a plant stepped one sample at a time (closed-loop control), and its
constant-velocity force map (the static inverse's table).

``DamperPlant`` integrates exactly as :func:`workbench.systems.mr_damper.simulate` does — the same generated
RK4 loop, the voltage interpolated linearly between samples, the same automatic sub-step rule with the
running voltage range — so that stepping a command sequence gives the forces of ``simulate`` on the whole
sequence, bit for bit. Interval [t_k-1, t_k] needs E(k) (linear interpolation), so the force F(k) is known
only once the command E(k) is chosen: a controller choosing E(k) has measured F up to k-1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from workbench.core.validation import positive, signal_1d
from workbench.systems.mr_damper import (
    AUTO_LAMBDA_H,
    MIN_AUTO_SUBSTEPS,
    MRDamperParams,
    compiled_runner,
    initial_dy,
    resolve_params,
    z_max,
)
from workbench.systems.mr_damper import simulate as simulate_damper

__all__ = ["DamperPlant", "constant_velocity_force"]


class DamperPlant:
    """The damper driven by a motion record (x, v) [cm, cm/s], stepped by commands E [V].

    ``step(E_k) -> F(k)`` [N]: the first call sets the initial state (y0 = x[0], z0 = 0, u0 = E_0, like
    ``simulate``) and returns F(0); call k integrates [t_k-1, t_k] with the voltage ramping E(k-1) -> E(k).
    ``substeps=None`` chooses the RK4 sub-steps per interval from the velocity and the voltages seen so
    far (``mr_damper.interval_substeps``), as the data recipe does.
    """

    def __init__(
        self,
        x: Any,
        velocity: Any,
        *,
        dt: float,
        params: str | MRDamperParams | Mapping[str, Any] = "leva_piroddi_2002",
        substeps: int | None = None,
    ) -> None:
        self.p = resolve_params(params)
        self.dt = positive(dt, "dt")
        self.x = signal_1d(x, "x").tolist()
        self.v = signal_1d(velocity, "velocity").tolist()
        if len(self.v) != len(self.x):
            raise ValueError(f"velocity has {len(self.v)} samples, x has {len(self.x)}")
        if substeps is not None and (isinstance(substeps, bool) or int(substeps) != substeps or substeps < 1):
            raise ValueError(f"substeps must be an integer >= 1 or None, got {substeps!r}")
        self.substeps = substeps
        self._run = compiled_runner(self.p)
        self._zm = z_max(self.p)
        self.k = -1  # the last sample whose force is known

    def __len__(self) -> int:
        return len(self.x)

    def _count(self, k: int, e_next: float) -> int:
        """RK4 sub-steps of interval [t_k, t_k+1] (``mr_damper.interval_substeps`` for one interval)."""
        if self.substeps is not None:
            return int(self.substeps)
        self.e_lo, self.e_hi = min(self.e_lo, e_next), max(self.e_hi, e_next)
        p, zm = self.p, self._zm
        v_int = max(abs(self.v[k]), abs(self.v[k + 1]))
        lo, hi = self.e_lo, self.e_hi
        alpha_lo, alpha_hi = abs(p.alpha_a + p.alpha_b * lo), abs(p.alpha_a + p.alpha_b * hi)
        c_lo = abs(p.c0a + p.c0b * lo + p.c1a + p.c1b * lo)
        c_hi = abs(p.c0a + p.c0b * hi + p.c1a + p.c1b * hi)
        ratio = max(alpha_lo / c_lo, alpha_hi / c_hi)
        r_max = v_int + max(alpha_lo, alpha_hi) * zm / min(c_lo, c_hi)
        lam = p.n * (p.beta + p.gamma) * zm ** (p.n - 1.0) * r_max + abs(p.A) * ratio + abs(p.eta)
        return max(MIN_AUTO_SUBSTEPS, int(math.ceil(lam * self.dt / AUTO_LAMBDA_H)))

    def step(self, command: float) -> float:
        """Apply E(k) = ``command`` [V] at the next sample k and return the force F(k) [N]."""
        e = float(command)
        if not math.isfinite(e):
            raise ValueError(f"command at sample {self.k + 1} is not finite ({command!r})")
        if self.k + 1 >= len(self.x):
            raise ValueError(f"the motion record has {len(self.x)} samples; no sample {self.k + 1} to step to")
        p = self.p
        if self.k < 0:
            self.k = 0
            self.y, self.z, self.u, self.e = self.x[0], 0.0, e, e
            self.e_lo = self.e_hi = e
            self.dy = initial_dy(p, self.x[0], self.v[0], self.y, self.z, self.u)
            return self.force()
        k = self.k
        m = self._count(k, e)
        ys, dys, zs, us = [0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]
        self._run(
            self.x[k : k + 2], self.v[k : k + 2], [self.e, e], [m], self.dt, self.y, self.z, self.u, ys, dys, zs, us
        )
        self.y, self.dy, self.z, self.u, self.e, self.k = ys[1], dys[1], zs[1], us[1], e, k + 1
        return self.force()

    def force(self) -> float:
        """F at the current sample: (c1a + c1b u) dy + k1 (x - x0) [N]."""
        p = self.p
        return (p.c1a + p.c1b * self.u) * self.dy + p.k1 * (self.x[self.k] - p.x0)


def constant_velocity_force(
    velocities: Any,
    voltages: Any,
    *,
    dt: float,
    params: str | MRDamperParams | Mapping[str, Any] = "leva_piroddi_2002",
    settle: float = 0.25,
) -> np.ndarray:
    """The damper's steady-state force–velocity–voltage map F_s(v, E) [N], shape (n_v, n_E).

    What a constant-velocity test on a damper testing machine measures: for each velocity v [cm/s] and
    constant voltage E [V] the damper moves at v for ``settle`` seconds (the voltage filter and the
    Bouc–Wen variable settle within it), passing x = 0 at the end, and F_s is the force there. The slow
    internal spring k0 (time constant (c0 + c1)/k0, about 25 s) has not relaxed: this is the post-yield /
    pre-yield branch of the force–velocity loop, the map MR-damper static inverses use.
    """
    vs = signal_1d(velocities, "velocities")
    es = signal_1d(voltages, "voltages")
    n = max(3, int(round(positive(settle, "settle") / positive(dt, "dt"))) + 1)
    t = dt * np.arange(n) - dt * (n - 1)
    out = np.empty((vs.shape[0], es.shape[0]))
    for i, v in enumerate(vs):
        for j, e in enumerate(es):
            r = simulate_damper(v * t, float(e), dt=dt, params=params, velocity=np.full(n, float(v)))
            out[i, j] = r.force[-1]
    return out
