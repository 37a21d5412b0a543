"""The numba-compiled Newmark steps of the Bouc–Wen oscillator for ν = 1 (docs/design.md, "The compiled
free run"; the scheme: :func:`workbench.systems.bouc_wen._steps_nu1`).

Imported on first use only (numba's import costs ~0.5 s). One explicit signature, compiled once and cached
on disk. The arithmetic is the CPython steps' operation for operation (no fast-math, no contraction), so
the states are the same to the last bit (tested): z₁ of each trapezoidal step in closed form in the sign
region guessed from the explicit Euler predictor, the other three regions if the guess is inconsistent,
Newton's method if none is.
"""

from __future__ import annotations

import math

import numpy as np
from numba import float64, int64, types

from workbench.core.jit import cached_njit

_VECTOR = types.Array(float64, 1, "C", readonly=True)
_OUT = float64[::1]
#: (u, h2, hm, D, B, m, c, k, alpha, beta, gamma, delta, y, v, z, newton_tol, max_newton, ys, vs, zs, acc)
_SIGNATURE = int64(_VECTOR, *([float64] * 14), float64, int64, _OUT, _OUT, _OUT, _OUT)


@cached_njit(nogil=True)
def _other_regions(A, B, q0, h2, al, kappa, tried):  # pragma: no cover - compiled
    """The closed-form root in the first consistent sign region other than ``tried``, else NaN."""
    for region in range(4):
        if region == tried:
            continue
        sv = 1.0 if region < 2 else -1.0
        sz = 1.0 if region % 2 == 0 else -1.0
        kp = kappa[region]
        q2 = -h2 * B * kp
        q1 = 1.0 + h2 * (A * kp + B * al)
        disc = q1 * q1 - 4.0 * q2 * q0
        if disc < 0.0 or q1 <= 0.0:
            continue
        z1 = -2.0 * q0 / (q1 + math.sqrt(disc))
        if z1 * sz >= 0.0 and (A - B * z1) * sv >= 0.0:
            return z1
    return math.nan


@cached_njit(nogil=True)
def _newton_z(A, B, rhs, z1, h2, al, be, ga, de, tol, max_newton):  # pragma: no cover - compiled
    """z₁ of one step by Newton's method from ``z1``; NaN when it does not converge."""
    for _ in range(max_newton):
        v1 = A - B * z1
        g1 = al * v1 - be * (ga * abs(v1) * z1 + de * v1 * abs(z1))
        dgv = al - be * (ga * math.copysign(1.0, v1) * z1 + de * abs(z1))
        dgz = -be * (ga * abs(v1) + de * v1 * math.copysign(1.0, z1))
        dz = (z1 - rhs - h2 * g1) / (1.0 - h2 * (dgz - B * dgv))
        z1 -= dz
        if abs(dz) <= tol * abs(z1) or dz == 0.0:
            return z1
    return math.nan


@cached_njit(_SIGNATURE, nogil=True)
def steps_nu1(u, h2, hm, D, B, m, c, k, al, be, ga, de, y, v, z, tol, max_newton, ys, vs, zs, acc):
    """The states (n,) into ``ys``, ``vs``, ``zs``, ``acc`` from the initial (y, v, z) at u[0]; returns -1,
    or the sample index where Newton's method did not converge (the caller raises)."""
    n = u.shape[0]
    a = (u[0] - c * v - k * y - z) / m
    ys[0], vs[0], zs[0], acc[0] = y, v, z, a
    h = 2.0 * h2
    kappa = np.empty(4)  # regions (sv, sz) = (+,+), (+,-), (-,+), (-,-)
    kappa[0], kappa[1] = be * (ga + de), be * (ga - de)
    kappa[2], kappa[3] = be * (-ga + de), be * (-ga - de)
    cv, ca, cu, cy = (1.0 - hm * k * h2) / D, h2 / D, hm / D, hm * k / D
    h2B, h2al, Bal = h2 * B, h2 * al, B * al
    for i in range(1, n):
        g0 = al * v - be * (ga * (v if v >= 0.0 else -v) * z + de * v * (z if z >= 0.0 else -z))
        ui = u[i]
        A = v * cv + a * ca + ui * cu - y * cy
        q0 = -(z + h2 * g0 + h2al * A)
        zp = z + h * g0
        sv = 1.0 if A - B * zp >= 0.0 else -1.0
        if zp >= 0.0:
            sz = 1.0
            region = 0 if sv > 0.0 else 2
        else:
            sz = -1.0
            region = 1 if sv > 0.0 else 3
        kp = kappa[region]
        q1 = 1.0 + h2 * (A * kp + Bal)
        disc = q1 * q1 + 4.0 * h2B * kp * q0
        z1 = -2.0 * q0 / (q1 + math.sqrt(disc)) if disc >= 0.0 and q1 > 0.0 else math.nan
        v1 = A - B * z1
        if not (z1 * sz >= 0.0 and v1 * sv >= 0.0):  # the guessed region was wrong (or NaN)
            z1 = _other_regions(A, B, q0, h2, al, kappa, region)
            if math.isnan(z1):
                z1 = _newton_z(A, B, z + h2 * g0, zp, h2, al, be, ga, de, tol, max_newton)
                if math.isnan(z1):
                    return i
            v1 = A - B * z1
        y1 = y + h2 * (v + v1)
        a = (ui - c * v1 - k * y1 - z1) / m
        y, v, z = y1, v1, z1
        ys[i], vs[i], zs[i], acc[i] = y, v, z, a
    return -1
