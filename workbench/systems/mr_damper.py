"""Bouc–Wen magnetorheological damper, phenomenological model of Spencer et al. (1997).

(Longer than most modules: the parameter table with its checks, the sub-step rule and the generated RK4
loop are one simulator.)

Model (units cm, N, s, V); the two parameter sets are ``PARAMETER_SETS`` below::

    F   = c1*dy + k1*(x - x0)
    dy  = [alpha*z + c0*dx + k0*(x - y)] / (c0 + c1)
    dz  = -gamma*|dx - dy|*z*|z|^(n-1) - beta*(dx - dy)*|z|^n + A*(dx - dy)
    alpha = alpha_a + alpha_b*u,  c1 = c1a + c1b*u,  c0 = c0a + c0b*u
    du  = -eta*(u - E)

References: B. F. Spencer Jr., S. J. Dyke, M. K. Sain, J. D. Carlson,
"Phenomenological model for magnetorheological dampers", J. Eng. Mech. 123
(1997) 230–238; the ``leva_piroddi_2002`` set is the one used by Martins &
Aguirre, Mech. Syst. Signal Process. 75 (2016) 607–617.

Integration: classical RK4 with ``m_k`` equal sub-steps on sample interval
[t_k, t_k+1]: a fixed ``substeps``, or (default) chosen per interval from that
interval's velocity and the voltages seen so far (``interval_substeps``), so the
output prefix depends only on the input prefix, never on the record's length.
Displacement, velocity and voltage are interpolated *linearly*
between samples inside the integrator (not held). When ``velocity`` is not
given it is the second-order central difference of ``x`` (``numpy.gradient``
with ``edge_order=2``), i.e. consistent with ``x`` to O(dt^2).

Bound on z: for ``A > 0``, ``beta + gamma > 0`` and ``gamma >= 0`` the interval
``|z| <= z_max = (A / (beta + gamma))**(1/n)`` is invariant: at ``z = +z_max``
``dz = (dx-dy)*(A - (beta+gamma)*z_max^n) = 0`` when ``dx-dy > 0`` and
``dz = (dx-dy)*2*gamma*A/(beta+gamma) <= 0`` when ``dx-dy < 0``; symmetrically at
``-z_max``. With ``|z(0)| <= z_max`` (default 0) the exact state stays inside, and
z_max is reached under sustained motion in one direction (z_max is the fixed point).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from workbench.core.validation import integer, positive, signal_1d

__all__ = [
    "MRDamperParams",
    "PARAMETER_SETS",
    "DamperResponse",
    "resolve_params",
    "z_max",
    "simulate",
    "auto_substeps",
    "interval_substeps",
]

#: Fewest RK4 sub-steps per sample interval chosen by ``substeps=None`` (automatic).
MIN_AUTO_SUBSTEPS = 4
#: Target |lambda|*h of the automatic choice (RK4's real stability limit is about 2.78).
AUTO_LAMBDA_H = 2.0


#: parameters that must not be negative (a negative damping or stiffness is not a damper)
NONNEGATIVE = ("c0a", "c0b", "k0", "c1a", "c1b", "k1", "alpha_a", "alpha_b", "A")


@dataclass(frozen=True)
class MRDamperParams:
    """Parameters of the Spencer et al. (1997) model.

    Units: c* in N·s/cm (``*b`` per V), k* in N/cm, x0 in cm, alpha in N/cm
    (``alpha_b`` per V), gamma and beta in cm^-2 (for n = 2), A dimensionless, eta in 1/s.
    """

    c0a: float
    c0b: float
    k0: float
    c1a: float
    c1b: float
    k1: float
    x0: float
    alpha_a: float
    alpha_b: float
    gamma: float
    beta: float
    A: float
    n: float
    eta: float

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                fv = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"MR damper parameter {f.name!r} must be a number, got {value!r}") from None
            if not math.isfinite(fv):
                raise ValueError(f"MR damper parameter {f.name!r} must be finite, got {value!r}")
            object.__setattr__(self, f.name, fv)
        if self.n <= 0:
            raise ValueError(f"MR damper parameter 'n' must be > 0, got {self.n}")
        for name in NONNEGATIVE:  # damping, stiffness and Bouc–Wen gains are physical magnitudes
            if getattr(self, name) < 0:
                raise ValueError(f"MR damper parameter {name!r} must be >= 0, got {getattr(self, name)}")
        if self.eta <= 0:
            raise ValueError(f"MR damper parameter 'eta' (voltage filter rate) must be > 0, got {self.eta}")
        if self.c0a + self.c1a <= 0:  # c0 + c1 divides the internal velocity: zero at u = 0 is singular
            raise ValueError(
                f"MR damper parameters need c0a + c1a > 0 (c0 + c1 divides the internal velocity), "
                f"got c0a={self.c0a}, c1a={self.c1a}"
            )
        if self.beta + self.gamma <= 0:
            raise ValueError(f"MR damper parameters need beta + gamma > 0, got beta={self.beta}, gamma={self.gamma}")

    def to_dict(self) -> dict[str, float]:
        """Plain ``{name: float}`` mapping (JSON friendly)."""
        return asdict(self)

    @property
    def z_max(self) -> float:
        """Invariant bound of |z|: ``(A / (beta + gamma))**(1/n)``."""
        return z_max(self)


PARAMETER_SETS: Mapping[str, MRDamperParams] = {
    "leva_piroddi_2002": MRDamperParams(
        c0a=20.2,
        c0b=2.68,
        k0=15.0,
        c1a=350.0,
        c1b=70.7,
        k1=5.37,
        x0=0.0,
        alpha_a=44.9,
        alpha_b=638.0,
        gamma=39.3,
        beta=39.3,
        A=47.2,
        n=2.0,
        eta=251.0,
    ),
    "spencer_1997": MRDamperParams(
        c0a=21.0,
        c0b=3.50,
        k0=46.9,
        c1a=283.0,
        c1b=2.95,
        k1=5.00,
        x0=14.3,
        alpha_a=140.0,
        alpha_b=695.0,
        gamma=363.0,
        beta=363.0,
        A=301.0,
        n=2.0,
        eta=190.0,
    ),
}

_PARAM_NAMES = tuple(f.name for f in fields(MRDamperParams))


def resolve_params(params: str | MRDamperParams | Mapping[str, Any]) -> MRDamperParams:
    """A parameter-set name, an ``MRDamperParams`` or a full mapping -> ``MRDamperParams``.

    Unknown set names or mapping keys raise ``ValueError`` naming them and listing
    the allowed ones; a mapping must give every parameter.
    """
    if isinstance(params, MRDamperParams):
        return params
    if isinstance(params, str):
        try:
            return PARAMETER_SETS[params]
        except KeyError:
            raise ValueError(f"unknown MR damper parameter set {params!r}; allowed: {sorted(PARAMETER_SETS)}") from None
    if isinstance(params, Mapping):
        given = {str(k): v for k, v in params.items()}
        unknown = sorted(set(given) - set(_PARAM_NAMES))
        if unknown:
            raise ValueError(f"unknown MR damper parameter(s) {unknown}; allowed: {list(_PARAM_NAMES)}")
        missing = [k for k in _PARAM_NAMES if k not in given]
        if missing:
            raise ValueError(f"missing MR damper parameter(s) {missing}; required: {list(_PARAM_NAMES)}")
        return MRDamperParams(**given)
    raise ValueError(
        f"params must be a parameter-set name {sorted(PARAMETER_SETS)}, a mapping or MRDamperParams, "
        f"got {type(params).__name__}"
    )


def z_max(params: str | MRDamperParams | Mapping[str, Any] = "leva_piroddi_2002") -> float:
    """Bound ``(A / (beta + gamma))**(1/n)`` of the Bouc–Wen state z (see module docstring)."""
    p = resolve_params(params)
    return (p.A / (p.beta + p.gamma)) ** (1.0 / p.n)


@dataclass(frozen=True)
class DamperResponse:
    """Simulated damper record; every array has shape (N,).

    ``force`` [N], ``y`` [cm] (internal displacement), ``z`` [cm] (Bouc–Wen
    evolutionary variable), ``u`` [V] (filtered voltage), ``velocity`` [cm/s]
    (the dx/dt used by the integrator at the samples), ``dy`` [cm/s];
    ``substeps_per_interval`` (N-1,) the RK4 sub-steps of each sample interval.
    """

    force: np.ndarray
    y: np.ndarray
    z: np.ndarray
    u: np.ndarray
    velocity: np.ndarray
    dy: np.ndarray
    params: MRDamperParams
    dt: float
    substeps: int  # the most sub-steps of any interval
    substeps_per_interval: np.ndarray | None = None  # (N-1,) RK4 sub-steps on [t_k, t_k+1]


def simulate(
    x: Any,
    voltage: Any,
    *,
    dt: float,
    params: str | MRDamperParams | Mapping[str, Any] = "leva_piroddi_2002",
    velocity: Any | None = None,
    substeps: int | None = None,
    y0: float | None = None,
    z0: float = 0.0,
    u0: float | None = None,
) -> DamperResponse:
    """Simulate the Spencer et al. (1997) MR damper.

    Parameters
    ----------
    x : array_like
        Displacement [cm], shape (N,), sampled every ``dt``.
    voltage : array_like or float
        Command voltage E [V], shape (N,) or a scalar.
    dt : float
        Sampling step [s], > 0.
    params : str, MRDamperParams or mapping
        Parameter-set name, ``MRDamperParams`` or full mapping.
    velocity : array_like, optional
        dx/dt [cm/s], shape (N,); default: central difference of ``x``.
    substeps : int, optional
        RK4 steps per sample interval (>= 1); ``None`` picks them per interval with ``interval_substeps`` from
        the local stiffness bound (4 for the default parameters and the paper's random record, up to about
        25-36 for ``spencer_1997``); the same input prefix gives the same output prefix.
    y0, z0, u0 : float, optional
        Initial state; defaults y0 = x[0] (no initial spring force), z0 = 0, u0 = E[0] (filter at rest).

    Returns
    -------
    DamperResponse
        Arrays of shape (N,); ``force[k]`` is F(t_k).
    """
    p = resolve_params(params)
    dt_f = positive(dt, "dt")
    if substeps is not None:
        integer(substeps, "substeps", 1)
    xs, es, vs = _drive(x, voltage, velocity, dt_f)
    u_init = float(es[0]) if u0 is None else float(u0)
    if substeps is not None:
        counts = np.full(max(xs.shape[0] - 1, 0), int(substeps), dtype=np.int64)
    else:
        counts = interval_substeps(p, dt_f, vs, es, u_init)
    y0_f = float(xs[0]) if y0 is None else float(y0)
    y, dy, z, u = _integrate(xs.tolist(), vs.tolist(), es.tolist(), counts.tolist(), dt_f, p, y0_f, float(z0), u_init)
    y_a = np.array(y)
    dy_a = np.array(dy)
    u_a = np.array(u)
    force = (p.c1a + p.c1b * u_a) * dy_a + p.k1 * (xs - p.x0)
    arrays = {
        "force": force,
        "y": y_a,
        "z": np.array(z),
        "u": u_a,
        "velocity": np.array(vs, dtype=float),
        "dy": dy_a,
        "substeps_per_interval": counts,
    }
    for a in arrays.values():
        a.setflags(write=False)
    m = int(counts.max()) if counts.size else (int(substeps) if substeps is not None else MIN_AUTO_SUBSTEPS)
    return DamperResponse(**arrays, params=p, dt=dt_f, substeps=m)


def _drive(x: Any, voltage: Any, velocity: Any | None, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The checked drive of :func:`simulate`: displacement [cm], voltage [V] (a scalar broadcast) and velocity
    [cm/s] (default: central difference of x), each (N,)."""
    xs = signal_1d(x, "x")
    n_samples = xs.shape[0]
    if n_samples < 1:
        raise ValueError("x must have at least one sample")
    es = np.asarray(voltage, dtype=float)
    if es.ndim == 0:
        es = np.full(n_samples, float(es))
    es = signal_1d(es, "voltage")
    if es.shape[0] != n_samples:
        raise ValueError(f"voltage has {es.shape[0]} samples, x has {n_samples}")
    if velocity is None:
        vs = (
            np.gradient(xs, dt, edge_order=2)
            if n_samples >= 3
            else (np.gradient(xs, dt) if n_samples == 2 else np.zeros(1))
        )
    else:
        vs = signal_1d(velocity, "velocity")
        if vs.shape[0] != n_samples:
            raise ValueError(f"velocity has {vs.shape[0]} samples, x has {n_samples}")
    return xs, es, vs


def auto_substeps(p: MRDamperParams, dt: float, v_max: float, u_min: float, u_max: float) -> int:
    """RK4 sub-steps per interval from a bound of the Jacobian's spectral radius.

    ``lambda = n (beta+gamma) z_max^(n-1) r_max + |A| max(alpha/(c0+c1)) + eta`` with
    ``r_max = v_max + max(alpha) z_max / min(c0+c1)`` bounding |dx - dy|; returns
    ``max(MIN_AUTO_SUBSTEPS, ceil(lambda dt / AUTO_LAMBDA_H))``.
    """
    zm = z_max(p)
    us = (u_min, u_max)
    alpha = [abs(p.alpha_a + p.alpha_b * u) for u in us]
    csum = [abs(p.c0a + p.c0b * u + p.c1a + p.c1b * u) for u in us]
    ratio = max(a / c for a, c in zip(alpha, csum))
    r_max = abs(v_max) + max(alpha) * zm / min(csum)
    lam = p.n * (p.beta + p.gamma) * zm ** (p.n - 1.0) * r_max + abs(p.A) * ratio + abs(p.eta)
    return max(MIN_AUTO_SUBSTEPS, int(math.ceil(lam * dt / AUTO_LAMBDA_H)))


def interval_substeps(p: MRDamperParams, dt: float, velocity: np.ndarray, voltage: np.ndarray, u0: float) -> np.ndarray:
    """RK4 sub-steps (N-1,) of each sample interval [t_k, t_k+1], from local data only.

    The bound of :func:`auto_substeps` with v_max = max(|v_k|, |v_k+1|) and the filtered
    voltage's range bounded by the hull of u0 and E_0..E_k+1 (u is a first-order lag of E,
    so it stays inside): interval k depends only on samples 0..k+1, hence a prefix of a
    record is integrated exactly as the record itself. Elementwise IEEE operations only
    (no vectorised transcendental functions), so the counts are bitwise reproducible.
    """
    v = np.abs(np.asarray(velocity, dtype=float))
    e = np.asarray(voltage, dtype=float)
    if v.shape[0] < 2:
        return np.zeros(0, dtype=np.int64)
    v_int = np.maximum(v[:-1], v[1:])
    u_lo = np.minimum(np.minimum.accumulate(e)[1:], u0)
    u_hi = np.maximum(np.maximum.accumulate(e)[1:], u0)
    zm = z_max(p)
    alpha_lo, alpha_hi = np.abs(p.alpha_a + p.alpha_b * u_lo), np.abs(p.alpha_a + p.alpha_b * u_hi)
    c_lo = np.abs(p.c0a + p.c0b * u_lo + p.c1a + p.c1b * u_lo)
    c_hi = np.abs(p.c0a + p.c0b * u_hi + p.c1a + p.c1b * u_hi)
    ratio = np.maximum(alpha_lo / c_lo, alpha_hi / c_hi)
    r_max = v_int + np.maximum(alpha_lo, alpha_hi) * zm / np.minimum(c_lo, c_hi)
    lam = p.n * (p.beta + p.gamma) * zm ** (p.n - 1.0) * r_max + abs(p.A) * ratio + abs(p.eta)
    return np.maximum(MIN_AUTO_SUBSTEPS, np.ceil(lam * dt / AUTO_LAMBDA_H)).astype(np.int64)


# One RK4 right-hand side, inlined four times per sub-step (a call per stage costs ~20 %).
# {X},{V},{E},{Y},{Z},{U}: the stage's inputs and state; {o}: suffix of the results;
# {AZ}: |z|^(n-1) (``az`` itself for n = 2, else ``azn1`` computed on the {AZN1} line).
_RHS = """
            c0 = c0a + c0b * {U}
            csum = c0 + (c1a + c1b * {U})
            a{o} = ((aa + ab * {U}) * {Z} + c0 * {V} + k0 * ({X} - {Y})) / csum
            r = {V} - a{o}
            az = fabs({Z}){AZN1}
            b{o} = -gam * fabs(r) * {Z} * {AZ} - bet * r * {AZ} * az + A * r
            g{o} = -eta * ({U} - {E})"""

_LOOP = """
def _run(xs, vs, es, counts, dt, y, z, u, ys, dys, zs, us, fabs=fabs):
    for k in range(len(counts)):
        m = counts[k]
        h = dt / m
        h2 = 0.5 * h
        h6 = h / 6.0
        inv_m = 1.0 / m
        xa, va, ea = xs[k], vs[k], es[k]
        dxs = (xs[k + 1] - xa) * inv_m
        dvs = (vs[k + 1] - va) * inv_m
        des = (es[k + 1] - ea) * inv_m
        for j in range(m):
            # inputs at the sub-step start, middle and end (linear interpolation)
            x1 = xa + j * dxs
            v1 = va + j * dvs
            e1 = ea + j * des
            x2 = x1 + 0.5 * dxs
            v2 = v1 + 0.5 * dvs
            e2 = e1 + 0.5 * des
            x3 = x1 + dxs
            v3 = v1 + dvs
            e3 = e1 + des
{S1}
            ys2 = y + h2 * a1
            zs2 = z + h2 * b1
            us2 = u + h2 * g1
{S2}
            ys3 = y + h2 * a2
            zs3 = z + h2 * b2
            us3 = u + h2 * g2
{S3}
            ys4 = y + h * a3
            zs4 = z + h * b3
            us4 = u + h * g3
{S4}
            y += h6 * (a1 + 2.0 * (a2 + a3) + a4)
            z += h6 * (b1 + 2.0 * (b2 + b3) + b4)
            u += h6 * (g1 + 2.0 * (g2 + g3) + g4)
        ys[k + 1], zs[k + 1], us[k + 1] = y, z, u
{S5}
        dys[k + 1] = a5
"""


def _stage(o: str, X: str, V: str, E: str, Y: str, Z: str, U: str, azn1: str) -> str:
    az = "az" if azn1 == "az" else "azn1"
    line = "" if azn1 == "az" else f"\n            azn1 = {azn1}"
    return "\n".join(_RHS.format(o=o, X=X, V=V, E=E, Y=Y, Z=Z, U=U, AZN1=line, AZ=az).splitlines()[1:])


_KERNELS: dict[bool, Any] = {}


def _kernel(n_is_2: bool):
    """The integration loop with the right-hand side inlined (``|z|^(n-1)`` as ``az`` for n = 2)."""
    if n_is_2 not in _KERNELS:
        azn1 = "az" if n_is_2 else "az ** nm1"
        stages = {
            "S1": _stage("1", "x1", "v1", "e1", "y", "z", "u", azn1),
            "S2": _stage("2", "x2", "v2", "e2", "ys2", "zs2", "us2", azn1),
            "S3": _stage("3", "x2", "v2", "e2", "ys3", "zs3", "us3", azn1),
            "S4": _stage("4", "x3", "v3", "e3", "ys4", "zs4", "us4", azn1),
            # dy at the new sample, from its inputs and state (an 8-space body)
            "S5": "\n".join(
                line[4:]
                for line in _stage("5", "xs[k + 1]", "vs[k + 1]", "es[k + 1]", "y", "z", "u", azn1).splitlines()
            ),
        }
        _KERNELS[n_is_2] = _LOOP.format(**stages)
    return _KERNELS[n_is_2]


_RUNNERS: dict[MRDamperParams, Any] = {}


def compiled_runner(p: MRDamperParams):
    """The generated RK4 loop for ``p`` (parameters inlined as float literals; compiled once per parameter set).

    ``_run(xs, vs, es, counts, dt, y, z, u, ys, dys, zs, us)`` integrates interval k of the sample lists with
    ``counts[k]`` sub-steps and writes the states at sample k + 1 into ``ys, dys, zs, us``.
    """
    if p not in _RUNNERS:
        # the parameters enter the generated loop as float literals (exact: repr round-trips)
        consts = {
            "c0a": p.c0a,
            "c0b": p.c0b,
            "k0": p.k0,
            "c1a": p.c1a,
            "c1b": p.c1b,
            "aa": p.alpha_a,
            "ab": p.alpha_b,
            "gam": p.gamma,
            "bet": p.beta,
            "A": p.A,
            "eta": p.eta,
            "nm1": p.n - 1.0,
        }
        src = _kernel(p.n == 2.0)
        for name, value in consts.items():
            src = re.sub(rf"\b{name}\b", f"({float(value)!r})", src)
        namespace: dict[str, Any] = {"fabs": math.fabs}
        exec(compile(src, "<mr-damper rk4>", "exec"), namespace)
        _RUNNERS[p] = namespace["_run"]
    return _RUNNERS[p]


def initial_dy(p: MRDamperParams, x: float, v: float, y: float, z: float, u: float) -> float:
    """dy/dt at a sample from its inputs and state (the right-hand side's first component)."""
    c0 = p.c0a + p.c0b * u
    return ((p.alpha_a + p.alpha_b * u) * z + c0 * v + p.k0 * (x - y)) / (c0 + (p.c1a + p.c1b * u))


def _integrate(
    xs: list[float],
    vs: list[float],
    es: list[float],
    counts: list[int],
    dt: float,
    p: MRDamperParams,
    y: float,
    z: float,
    u: float,
) -> tuple[list[float], list[float], list[float], list[float]]:
    """RK4 over each sample interval k with ``counts[k]`` sub-steps; plain scalar floats (fast in CPython).

    Returns lists (N,) of y, dy, z, u at the samples.
    """
    n_samples = len(xs)
    ys = [0.0] * n_samples
    dys = [0.0] * n_samples
    zs = [0.0] * n_samples
    us = [0.0] * n_samples
    ys[0], zs[0], us[0] = y, z, u
    dys[0] = initial_dy(p, xs[0], vs[0], y, z, u)
    compiled_runner(p)(xs, vs, es, counts, dt, y, z, u, ys, dys, zs, us)
    return ys, dys, zs, us
