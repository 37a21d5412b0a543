"""Hysteresis analysis: bounding structures, loops, loop areas, containment,
rate independence, stability domain, operating range and local memory.

Martins & Aguirre (2016): the equilibria of a model with a multi-valued input
φ form the *bounding structure* H (one branch per value of φ: loading φ = +1,
unloading φ = -1); as the input frequency ω -> 0 the loop converges to H
(Property 3.1), and rate-independent hysteresis needs H to enclose an area.
Works with anything exposing ``equilibria(u_bar)`` and ``input_names`` (or
``inputs``): polynomial models, fitted pipelines, the RBF baseline.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.narx.equilibria import Equilibrium
from workbench.narx.model import PolynomialNARX
from workbench.narx.terms import Term

PHI_VALUES = {"loading": 1.0, "unloading": -1.0}


def _input_names(model: Any) -> tuple[str, ...]:
    names = getattr(model, "input_names", None) or getattr(model, "inputs", None)
    if names is None:
        raise ValueError(f"{type(model).__name__} exposes neither input_names nor inputs")
    return tuple(names)


@dataclass(frozen=True)
class Branch:
    """Equilibria along a path of constant inputs for one value of φ.

    ``points`` (G, n_inputs) the constant inputs (φ column set to ``phi``);
    ``y`` (G, R) equilibria sorted per point, NaN-padded; ``stable`` (G, R).
    """

    name: str
    phi: float
    points: np.ndarray
    y: np.ndarray
    stable: np.ndarray

    def stable_extreme(self, which: str = "max") -> np.ndarray:
        """Per point (G,), the largest (or smallest) stable equilibrium, NaN if none."""
        vals = np.where(self.stable, self.y, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN rows -> NaN
            return np.nanmax(vals, axis=1) if which == "max" else np.nanmin(vals, axis=1)

    @property
    def unique_stable(self) -> np.ndarray:
        """(G,) the stable equilibrium where exactly one exists, else NaN."""
        n = self.stable.sum(axis=1)
        out = np.full(self.y.shape[0], np.nan)
        one = n == 1
        if one.any():
            out[one] = np.where(self.stable[one], self.y[one], 0.0).sum(axis=1)
        return out


@dataclass(frozen=True)
class BoundingStructure:
    """H: one :class:`Branch` per value of the multi-valued input ``phi_input``."""

    phi_input: str
    input_names: tuple[str, ...]
    branches: dict[str, Branch]
    message: str = ""

    def envelope(self) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper stable bounds (G,) over all branches."""
        lows = np.vstack([b.stable_extreme("min") for b in self.branches.values()])
        highs = np.vstack([b.stable_extreme("max") for b in self.branches.values()])
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmin(lows, axis=0), np.nanmax(highs, axis=0)


def equilibria_at(model: Any, points: np.ndarray, direction: float | None = None) -> list[list[Equilibrium]]:
    """``model``'s equilibria at every row of ``points`` (G, n_inputs), one list per row: in one batch where
    the model has ``equilibria_many`` (docs/design.md, "Batched equilibria"), else point by point through
    ``equilibria(u_bar[, direction=...])``. ``direction`` None: the model's default branch."""
    names = _input_names(model)
    kw = {} if direction is None else {"direction": float(direction)}
    many = getattr(model, "equilibria_many", None)
    if callable(many):
        return many(np.asarray(points, dtype=float).reshape(-1, len(names)), **kw)
    return [model.equilibria(dict(zip(names, row)), **kw) for row in points]


def equilibrium_table(eqs: Sequence[Sequence[Equilibrium]]) -> tuple[np.ndarray, np.ndarray]:
    """The equilibria of G points as (Y, S), each (G, R) with R the most roots at any point (at least 1):
    ȳ sorted as returned, NaN where a point has fewer; S whether each is stable."""
    R = max([len(e) for e in eqs] + [1])
    Y = np.full((len(eqs), R), np.nan)
    S = np.zeros((len(eqs), R), dtype=bool)
    for g, e in enumerate(eqs):
        for r, q in enumerate(e):
            Y[g, r], S[g, r] = q.y, q.stable
    return Y, S


def bounding_structure(
    model: Any, path: Mapping[str, Sequence[float]] | np.ndarray, phi: str, phi_values: Mapping[str, float] = PHI_VALUES
) -> BoundingStructure:
    """Equilibria of ``model`` along a path of constant inputs, per value of φ.

    ``path``: a mapping input name -> (G,) values for every input except
    ``phi`` (scalars broadcast), or an array (G, n_inputs) whose φ column is
    overwritten. Prop. 3.3: with other inputs the branches are sets dense in x̄.
    """
    names = _input_names(model)
    if phi not in names:
        raise ValueError(
            f"model has no multi-valued input {phi!r} (inputs: {list(names)}): a bounding structure needs one"
        )
    if isinstance(path, Mapping):
        unknown = [k for k in path if k not in names]
        if unknown:
            raise ValueError(f"unknown input(s) {unknown} in the path; inputs: {list(names)}")
        missing = [k for k in names if k != phi and k not in path]
        if missing:
            raise ValueError(f"the path must give every input but {phi!r}; missing {missing}")
        cols = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in path.items() if k != phi}
        G = max([c.shape[0] for c in cols.values()] + [1])
        pts = np.column_stack([np.broadcast_to(cols[k], (G,)) if k != phi else np.zeros(G) for k in names])
    else:
        pts = np.array(path, dtype=float, ndmin=2)
        if pts.shape[1] != len(names):
            raise ValueError(f"path must have {len(names)} columns {list(names)}, got {pts.shape}")
    j = names.index(phi)
    check = np.delete(pts, j, axis=1)
    bad = np.argwhere(~np.isfinite(check))
    if bad.size:
        raise ValueError(f"the path has a non-finite value at point {bad[0][0]}")
    branches = {}
    for name, val in phi_values.items():
        p = pts.copy()
        p[:, j] = val
        Y, S = equilibrium_table(equilibria_at(model, p))
        branches[name] = Branch(name, float(val), p, Y, S)
    return BoundingStructure(phi, names, branches)


def output_bounding_structure(
    model: Any, path: Mapping[str, Sequence[float]] | np.ndarray, phi_values: Mapping[str, float] = PHI_VALUES
) -> BoundingStructure:
    """H of a model whose multi-valued ϕ is a function of its own output's increments (docs/design.md,
    "Output-driven hysteresis"): per branch, the equilibria at sign(Δy) = ``phi_values[name]`` (loading +1,
    unloading -1) and |Δy| = 0 (quasi-static), along ``path`` (mapping input -> (G,) values, scalars
    broadcast, or an array (G, n_inputs)). ``model.equilibria(u_bar, direction=...)``; ``phi_input`` is
    the derived signal's name (``sign_dy``), not an input.
    """
    names = _input_names(model)
    inner = getattr(model, "model", model)
    if not getattr(inner, "output_driven", False):
        raise ValueError("the model has no factor of sign(Δy) or |Δy|: no output-driven bounding structure")
    if isinstance(path, Mapping):
        unknown = [k for k in path if k not in names]
        missing = [k for k in names if k not in path]
        if unknown or missing:
            raise ValueError(f"the path must give every input {list(names)}; missing {missing}, unknown {unknown}")
        cols = {k: np.atleast_1d(np.asarray(v, dtype=float)) for k, v in path.items()}
        G = max([c.shape[0] for c in cols.values()] + [1])
        pts = np.column_stack([np.broadcast_to(cols[k], (G,)) for k in names]) if names else np.zeros((G, 0))
    else:
        pts = np.array(path, dtype=float, ndmin=2)
        if pts.shape[1] != len(names):
            raise ValueError(f"path must have {len(names)} columns {list(names)}, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError(f"the path has a non-finite value at point {int(np.argwhere(~np.isfinite(pts))[0][0])}")
    branches = {}
    for name, val in phi_values.items():
        Y, S = equilibrium_table(equilibria_at(model, pts, float(val)))
        branches[name] = Branch(name, float(val), pts.copy(), Y, S)
    return BoundingStructure(f"sign_d{inner.output}", names, branches)


def output_rih_check(
    model: PolynomialNARX,
    omegas: Sequence[float],
    drive: Callable[[float], np.ndarray],
    *,
    x: str,
    y0: Sequence[float] | None = None,
    area_floor: float = 1e-6,
) -> RIHResult:
    """Property 3.1 for an output-driven ϕ: run ``model`` on ``drive(ω)`` (N, n_inputs) for decreasing ω; per
    sample of the last cycle of input ``x``, the distance of ŷ(k) to the stable equilibrium of the branch that
    the free run's own sign(Δŷ(k)) selects at the inputs ū = u(k) (|Δy| = 0); and the x–ŷ loop's area."""
    names = _input_names(model)
    ix = names.index(x)
    om = np.sort(np.asarray(omegas, dtype=float))[::-1]
    dist, area = [], []
    for w in om:
        U = drive(float(w))
        ic = np.zeros(model.max_lag) if y0 is None else np.asarray(y0, dtype=float)
        y = model.simulate(U, ic).y
        cyc = last_cycle(U[:, ix])
        phi = np.sign(np.diff(y, prepend=y[0]))[cyc]
        Uc, yc = U[cyc], y[cyc]
        target = np.full(yc.shape, np.nan)
        for k, (row, s) in enumerate(zip(Uc, phi)):
            st = [e.y for e in model.equilibria(row, direction=float(s)) if e.stable] if s != 0 else []
            if len(st) == 1:
                target[k] = st[0]
        ok = np.isfinite(target)
        dist.append(float(np.mean(np.abs(yc[ok] - target[ok]))) if ok.any() else float("nan"))
        area.append(loop_area(Uc[:, ix], yc))
    d, a = np.array(dist), np.array(area)
    return RIHResult(om, d, a, bool(np.all(np.diff(d) < 0)), bool(a[-1] >= area_floor))


# -- loops -------------------------------------------------------------------


def reversal_points(x: np.ndarray) -> np.ndarray:
    """Indices where the direction of x changes (sign of Δx flips), ignoring flat steps."""
    d = np.sign(np.diff(np.asarray(x, dtype=float)))
    nz = np.flatnonzero(d)
    if nz.size < 2:
        return np.zeros(0, dtype=int)
    flips = nz[1:][d[nz[1:]] != d[nz[:-1]]]
    return flips  # sample index of the turning point (x[flips] is an extremum)


def last_cycle(x: np.ndarray) -> slice:
    """The last full loading–unloading cycle of x: between the last two maxima (inclusive)."""
    x = np.asarray(x, dtype=float)
    rev = reversal_points(x)
    d = np.sign(np.diff(x))
    maxima = [i for i in rev if d[i - 1] > 0] if rev.size else []
    if len(maxima) < 2:
        raise ValueError("the input holds no complete loading–unloading cycle (fewer than two maxima)")
    return slice(int(maxima[-2]), int(maxima[-1]) + 1)


def loop_area(x: np.ndarray, y: np.ndarray) -> float:
    """|∮ y dx| over the closed curve (x, y) (trapezoid rule, closed end to start), (N,) each."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape:
        raise ValueError(f"x and y must have equal shapes, got {x.shape} and {y.shape}")
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        return float("nan")
    xc, yc = np.append(x, x[0]), np.append(y, y[0])
    return float(abs(np.sum(0.5 * (yc[1:] + yc[:-1]) * np.diff(xc))))


def active_branch(H: BoundingStructure, phi: np.ndarray) -> np.ndarray:
    """Per path point (G,), the stable equilibrium of the branch that φ selects there
    (loading for φ > 0, unloading for φ < 0); NaN for φ = 0 or without a unique stable one."""
    phi = np.asarray(phi, dtype=float)
    out = np.full(phi.shape[0], np.nan)
    for br in H.branches.values():
        pick = np.sign(phi) == np.sign(br.phi)
        out[pick] = br.unique_stable[pick]
    return out


def branch_distance(y: np.ndarray, H: BoundingStructure, phi: np.ndarray) -> float:
    """RMS(y - ȳ_active) / RMS(y) over the path points with an active equilibrium (see :func:`active_branch`).

    0 means the loop lies on its bounding structure (the quasi-static limit of Property 3.1).
    """
    y = np.asarray(y, dtype=float)
    target = active_branch(H, phi)
    ok = np.isfinite(target) & np.isfinite(y)
    if not ok.any():
        return float("nan")
    rms = float(np.sqrt(np.mean(y[ok] ** 2)))
    return float(np.sqrt(np.mean((y[ok] - target[ok]) ** 2)) / rms) if rms > 0 else float("nan")


def containment(y: np.ndarray, lower: np.ndarray, upper: np.ndarray, tol: float = 1e-9) -> float:
    """Fraction of samples with lower - tol <= y <= upper + tol (samples with NaN bounds excluded)."""
    y, lower, upper = (np.asarray(a, dtype=float) for a in (y, lower, upper))
    ok = np.isfinite(lower) & np.isfinite(upper) & np.isfinite(y)
    if not ok.any():
        return float("nan")
    span = np.maximum(np.abs(upper[ok] - lower[ok]), 1.0)
    inside = (y[ok] >= lower[ok] - tol * span) & (y[ok] <= upper[ok] + tol * span)
    return float(np.mean(inside))


@dataclass(frozen=True)
class RIHResult:
    """Property 3.1 check: per ω, the loop's mean distance to H and its area.

    ``converges``: the distance shrinks monotonically as ω decreases;
    ``area_persists``: the area at the smallest ω is at least ``area_floor``.
    """

    omegas: np.ndarray
    distances: np.ndarray
    areas: np.ndarray
    converges: bool
    area_persists: bool


def rih_check(
    model: PolynomialNARX,
    omegas: Sequence[float],
    drive: Callable[[float], np.ndarray],
    *,
    phi: str,
    x: str,
    y0: Sequence[float] | None = None,
    area_floor: float = 1e-6,
) -> RIHResult:
    """Run ``model`` on ``drive(ω)`` (N, n_inputs) for decreasing ω and compare with H.

    Distance: mean |y(k) - ȳ_φ(k)(ū(k))| over the last cycle, with ȳ the
    stable equilibrium of the branch selected by φ(k) at the current inputs.
    """
    names = _input_names(model)
    ix, iphi = names.index(x), names.index(phi)
    om = np.sort(np.asarray(omegas, dtype=float))[::-1]
    dist, area = [], []
    for w in om:
        U = drive(float(w))
        ic = np.zeros(model.max_lag) if y0 is None else np.asarray(y0, dtype=float)
        sim = model.simulate(U, ic)
        cyc = last_cycle(U[:, ix])
        Uc, yc = U[cyc], sim.y[cyc]
        target = np.full(yc.shape, np.nan)
        for k, row in enumerate(Uc):
            st = [e.y for e in model.equilibria(row) if e.stable]
            if len(st) == 1 and row[iphi] != 0:
                target[k] = st[0]
        ok = np.isfinite(target)
        dist.append(float(np.mean(np.abs(yc[ok] - target[ok]))) if ok.any() else float("nan"))
        area.append(loop_area(Uc[:, ix], yc))
    d, a = np.array(dist), np.array(area)
    return RIHResult(om, d, a, bool(np.all(np.diff(d) < 0)), bool(a[-1] >= area_floor))


# -- the paper's analysis of its identified model ----------------------------


def stability_interval(model: PolynomialNARX, monomial: Sequence[str]) -> tuple[float, float]:
    """Interval of m = Π_{s∈monomial} x̄_s where the equilibria are stable.

    For models whose output enters linearly at lag 1 through clusters Ω_y and
    Ω_{y·monomial} only (e.g. the paper's model (19): m = x̄2·x̄3), the
    Jacobian is Σ_y + Σ_{y·m}·m and stability needs |Σ_y + Σ_{y·m}·m| < 1.
    """
    y = model.output
    mono = tuple(sorted(monomial))
    a = b = 0.0
    for cl, v in model.clusters().items():
        py = cl.power_of(y)
        if py == 0:
            continue
        rest = tuple(sorted(s for s, p in cl.powers if s != y for _ in range(p)))
        if py == 1 and rest == ():
            a += v
        elif py == 1 and rest == mono:
            b += v
        else:
            raise ValueError(f"cluster {cl} is outside the form Σ_y + Σ_(y·{'·'.join(mono)})·m")
    if model.ylag > 1:
        raise ValueError("stability_interval needs the output at lag 1 only")
    if b == 0.0:
        return (-np.inf, np.inf) if abs(a) < 1 else (np.nan, np.nan)
    lo, hi = sorted(((-1.0 - a) / b, (1.0 - a) / b))
    return float(lo), float(hi)


def operating_range(model: Any, U: np.ndarray) -> np.ndarray:
    """Per sample (N,), whether the model has a stable equilibrium at the inputs ū = U[k].

    The fraction ``mean()`` is the share of a record inside the stability domain
    (Martins & Aguirre 2016, sec. 4.3.1).
    """
    names = _input_names(model)
    U = np.asarray(U, dtype=float)
    if U.ndim != 2 or U.shape[1] != len(names):
        raise ValueError(f"U must be (N, {len(names)}) for {list(names)}, got {U.shape}")
    first: dict[bytes, int] = {}  # row -> its first sample: identical rows are evaluated once, in one batch
    at = np.array([first.setdefault(row.tobytes(), k) for k, row in enumerate(U)], dtype=np.intp)
    firsts = np.array(list(first.values()), dtype=np.intp)  # increasing: the distinct rows in order of appearance
    stable = np.array([any(e.stable for e in eqs) for eqs in equilibria_at(model, U[firsts])], dtype=bool)
    return stable[np.searchsorted(firsts, at)]


@dataclass(frozen=True)
class LocalMemory:
    """Free-run RMSE within ``window`` samples after a reversal of x, and elsewhere."""

    rmse_near: float
    rmse_far: float
    n_near: int
    n_far: int

    @property
    def ratio(self) -> float:
        """``rmse_near / rmse_far``: above 1 where the error concentrates after the input's reversals (inf where
        the far RMSE is 0).
        """
        return self.rmse_near / self.rmse_far if self.rmse_far > 0 else float("inf")


def local_memory(y: np.ndarray, yhat: np.ndarray, x: np.ndarray, window: int = 25, skip: int = 0) -> LocalMemory:
    """Remark 3.7: errors concentrated after input reversals signal local memory."""
    y, yhat, x = (np.asarray(a, dtype=float) for a in (y, yhat, x))
    if not (y.shape == yhat.shape == x.shape):
        raise ValueError(f"y, yhat and x must have equal shapes, got {y.shape}, {yhat.shape}, {x.shape}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    near = np.zeros(y.shape[0], dtype=bool)
    for r in reversal_points(x):
        near[r : r + window] = True
    valid = np.zeros_like(near)
    valid[skip:] = True
    valid &= np.isfinite(yhat)
    e2 = (y - yhat) ** 2
    n1, n2 = int(np.sum(near & valid)), int(np.sum(~near & valid))
    r1 = float(np.sqrt(np.mean(e2[near & valid]))) if n1 else float("nan")
    r2 = float(np.sqrt(np.mean(e2[~near & valid]))) if n2 else float("nan")
    return LocalMemory(r1, r2, n1, n2)


def parameter_family(
    model: PolynomialNARX, term: str, values: Sequence[float], U: np.ndarray, y0: Sequence[float]
) -> np.ndarray:
    """Free runs (len(values), N) with one parameter replaced by each value (the paper's Fig. 9(b))."""
    t = Term.parse(term)
    if t not in model.terms:
        raise ValueError(f"term {term!r} is not in the model; terms: {[str(s) for s in model.terms]}")
    i = model.terms.index(t)
    out = []
    for v in values:
        th = np.array(model.theta)
        th[i] = v
        m = PolynomialNARX(model.output, model.inputs, model.terms, th)
        out.append(m.simulate(U, y0).y)
    return np.array(out)
