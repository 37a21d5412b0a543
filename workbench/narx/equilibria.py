"""Equilibria of NARX models for constant inputs, and their stability.

For a polynomial model at steady state every term of a cluster takes the
same value, so the static model is the polynomial
ȳ = Σ_Ω Σ_Ω · ȳ^{p_y(Ω)} · Π_i ū_i^{p_i(Ω)} (Aguirre & Billings 1995;
Martins & Aguirre 2016, Prop. 3.3). Its real roots are the equilibria; each is
classified by the eigenvalues of the companion Jacobian of the map
(y(k-1), …, y(k-n_y)) -> y(k) at (ȳ, ū) (eq. 7 of the paper): stable iff all
|λ| < 1. A multi-valued input φ is given its constant value (e.g. +1 for
loading, -1 for unloading). A factor of the output's own increments (sign(Δy), |Δy|; docs/design.md,
"Output-driven hysteresis") takes its quasi-static value on the branch ``direction``: sign(Δy) = ±1
(0 at rest), |Δy| = 0; its linearisation along the branch enters the companion Jacobian.

For non-polynomial one-step maps (the RBF baseline) :func:`fixed_points`
searches a bracket numerically.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from workbench.narx.output_functions import names_of, output_key, static_factor, static_gradient
from workbench.narx.terms import Cluster, Term


class PolynomialNARX(Protocol):
    """What the equilibrium analysis reads of a polynomial model (``workbench.narx.model.PolynomialNARX``)."""

    output: str
    inputs: tuple[str, ...]
    terms: tuple[Term, ...]
    theta: np.ndarray

    @property
    def ylag(self) -> int:
        """Largest output lag."""
        ...

    def clusters(self) -> dict[Cluster, float]:
        """Cluster -> coefficient sum Σ (the model's cluster coefficients)."""
        ...


@dataclass(frozen=True)
class Equilibrium:
    """A steady state ȳ for constant inputs ``u`` with its companion-Jacobian eigenvalues."""

    y: float
    stable: bool
    eigenvalues: np.ndarray = field(repr=False)
    u: tuple[float, ...] = ()

    @property
    def spectral_radius(self) -> float:
        """max |eigenvalue| of the companion Jacobian (< 1: locally stable)."""
        return float(np.max(np.abs(self.eigenvalues), initial=0.0))


def companion_eigenvalues(lag_gradient: Sequence[float]) -> np.ndarray:
    """Eigenvalues of the companion matrix whose first row is ∂y(k)/∂y(k-i), i = 1..n_y."""
    a = np.asarray(lag_gradient, dtype=float).reshape(-1)
    n = a.shape[0]
    if n == 0:
        return np.zeros(0, dtype=complex)
    C = np.zeros((n, n))
    C[0] = a
    C[1:, :-1] = np.eye(n - 1)
    return np.linalg.eigvals(C).astype(complex)


def equilibria_rescaled(eqs: Sequence[Equilibrium], y_scale: float, u_scales: Sequence[float]) -> list[Equilibrium]:
    """``eqs`` with ȳ × ``y_scale`` and ū × ``u_scales`` (n_inputs,): model units -> physical for a model
    identified on data scaled by them. Stability and eigenvalues are unchanged: ∂y(k)/∂y(k−i) is a ratio
    of two quantities in the output's unit."""
    return [
        Equilibrium(e.y * float(y_scale), e.stable, e.eigenvalues, tuple(float(u) * s for u, s in zip(e.u, u_scales)))
        for e in eqs
    ]


def constant_inputs(names: Sequence[str], u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
    """Constant inputs ū (n_inputs,) in ``names`` order, from a mapping name -> value or a sequence."""
    names = list(names)
    if isinstance(u_bar, Mapping):
        missing = [k for k in names if k not in u_bar]
        extra = [k for k in u_bar if k not in names]
        if missing or extra:
            raise ValueError(f"constant inputs must name exactly {names}; missing {missing}, unknown {extra}")
        u = np.array([float(u_bar[k]) for k in names])
    else:
        u = np.asarray(u_bar, dtype=float).reshape(-1)
        if u.shape[0] != len(names):
            raise ValueError(f"expected {len(names)} constant inputs {names}, got {u.shape[0]}")
    if not np.all(np.isfinite(u)):
        raise ValueError(f"constant inputs must be finite, got {u.tolist()}")
    return u


def _input_vector(model: PolynomialNARX, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
    return constant_inputs(model.inputs, u_bar)


def _check_direction(direction: float) -> float:
    if direction not in (-1.0, 0.0, 1.0):
        raise ValueError(f"direction must be +1 (loading), -1 (unloading) or 0 (at rest), got {direction!r}")
    return float(direction)


def static_polynomial(
    model: PolynomialNARX, u_bar: Mapping[str, float] | Sequence[float], direction: float = 0.0
) -> np.ndarray:
    """Coefficients c_p (low to high degree) of F(ȳ) = Σ_p c_p ȳ^p, the static model at ``u_bar``.

    Built from the cluster coefficients (lags are irrelevant at steady state); clusters with sign(Δy)
    take ``direction``^p, those with |Δy| vanish (quasi-static).
    """
    u = _input_vector(model, u_bar)
    d = _check_direction(direction)
    values = dict(zip(model.inputs, u))
    derived = set(names_of(model.output))
    clusters = model.clusters()
    coef = np.zeros(1 + max([0] + [c.power_of(model.output) for c in clusters]))
    for cl, sigma in clusters.items():
        v = sigma
        for s, p in cl.powers:
            if s in derived:
                v *= static_factor(s, p, d)
            elif s != model.output:
                v *= values[s] ** p
        coef[cl.power_of(model.output)] += v
    return coef


def lag_gradient(model: PolynomialNARX, y_bar: float, u: np.ndarray, direction: float = 0.0) -> np.ndarray:
    """∂y(k)/∂y(k-i) for i = 1..n_y at the steady state (ȳ, ū), shape (n_y,); on the branch ``direction``
    for sign(Δy)/|Δy| factors (see :func:`workbench.narx.output_functions.static_gradient`)."""
    values = dict(zip(model.inputs, u))
    grad = np.zeros(model.ylag)
    derived = set(names_of(model.output))
    for t, th in zip(model.terms, model.theta):
        ys = [f for f in t.factors if f.signal == model.output]
        ds = [f for f in t.factors if f.signal in derived]
        if not ys and not ds:
            continue
        xpart = float(th)
        for f in t.factors:
            if f.signal != model.output and f.signal not in derived:
                xpart *= values[f.signal] ** f.power
        if ds:
            grad += xpart * static_gradient(output_key(t.factors, model.output), y_bar, direction, model.ylag)
            continue
        py = sum(f.power for f in ys)
        for f in ys:
            grad[f.lag - 1] += xpart * f.power * y_bar ** (py - 1)
    return grad


def polynomial_equilibria(
    model: PolynomialNARX,
    u_bar: Mapping[str, float] | Sequence[float],
    *,
    imag_tol: float = 1e-8,
    direction: float = 0.0,
) -> list[Equilibrium]:
    """All real equilibria ȳ = F(ȳ, ū) of a polynomial model, sorted by ȳ.

    ``direction``: the quasi-static branch for factors of the output's increments: +1 loading
    (sign(Δy) = 1), -1 unloading, 0 at rest (sign(0) = 0); |Δy| = 0 on every branch. Inert for a
    model without such factors.
    Roots of F(ȳ) - ȳ (companion-matrix root finder, then Newton polishing).
    A static model with F(ȳ) ≡ ȳ (every ȳ an equilibrium) raises ValueError;
    one with no real root returns an empty list.
    """
    u = _input_vector(model, u_bar)
    coef = static_polynomial(model, u, direction).copy()
    if coef.shape[0] < 2:
        coef = np.append(coef, 0.0)
    coef[1] -= 1.0
    scale = np.max(np.abs(coef))
    nz = np.flatnonzero(np.abs(coef) > 1e-14 * max(scale, 1e-300))
    if scale == 0.0 or nz.size == 0:
        raise ValueError(f"degenerate static model at u={u.tolist()}: every ȳ is an equilibrium")
    coef = coef[: nz[-1] + 1]
    if coef.shape[0] == 1:
        return []  # a nonzero constant: no equilibrium
    roots = np.polynomial.polynomial.polyroots(coef)
    real = roots[np.abs(roots.imag) <= imag_tol * np.maximum(1.0, np.abs(roots))].real
    dcoef = np.polynomial.polynomial.polyder(coef)
    out: list[Equilibrium] = []
    for r in np.unique(real):
        for _ in range(3):
            d = np.polynomial.polynomial.polyval(r, dcoef)
            if d == 0:
                break
            r = r - np.polynomial.polynomial.polyval(r, coef) / d
        eig = companion_eigenvalues(lag_gradient(model, float(r), u, direction))
        out.append(Equilibrium(float(r), bool(np.all(np.abs(eig) < 1.0)), eig, tuple(u.tolist())))
    out.sort(key=lambda e: e.y)
    merged: list[Equilibrium] = []
    for e in out:  # merge roots that polishing made coincide
        if merged and abs(e.y - merged[-1].y) <= 1e-12 * max(1.0, abs(e.y)):
            continue
        merged.append(e)
    return merged


def fixed_points(
    step: Callable[[np.ndarray], np.ndarray],
    bracket: tuple[float, float],
    *,
    lag_gradient: Callable[[float], np.ndarray],
    n_grid: int = 2001,
    xtol: float = 1e-12,
    u: tuple[float, ...] = (),
) -> list[Equilibrium]:
    """Numeric equilibria of a one-step map with every output lag set to ȳ.

    ``step(ybar)`` maps an array of candidate ȳ (G,) to the next output (G,);
    roots of step(ȳ) - ȳ are bracketed on a grid of ``n_grid`` points over
    ``bracket`` and refined with Brent's method; ``lag_gradient(ȳ)`` gives
    ∂y(k)/∂y(k-i) (n_y,) for the stability test. Roots without a sign change
    (tangencies) are not found; an empty list means none in the bracket.
    """
    from scipy.optimize import brentq  # imported here: the polynomial path never needs scipy.optimize

    lo, hi = float(bracket[0]), float(bracket[1])
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ValueError(f"bracket must be finite with lo < hi, got {bracket}")
    if n_grid < 3:
        raise ValueError(f"n_grid must be >= 3, got {n_grid}")
    grid = np.linspace(lo, hi, n_grid)
    h = np.asarray(step(grid), dtype=float) - grid
    a, b = h[:-1], h[1:]
    finite = np.isfinite(a) & np.isfinite(b)
    exact = finite & (a == 0.0)
    crossing = finite & (a * b < 0.0)
    f = lambda s: float(np.asarray(step(np.array([s])), dtype=float)[0] - s)
    roots: list[float] = []
    for i in np.flatnonzero(exact | crossing):  # grid order, as the roots are reported
        roots.append(float(grid[i]) if exact[i] else float(brentq(f, grid[i], grid[i + 1], xtol=xtol)))
    if h[-1] == 0.0:
        roots.append(float(grid[-1]))
    out = []
    for r in roots:
        eig = companion_eigenvalues(lag_gradient(r))
        out.append(Equilibrium(r, bool(np.all(np.abs(eig) < 1.0)), eig, tuple(u)))
    return out


def stability_domain(model: PolynomialNARX, points: np.ndarray) -> np.ndarray:
    """For each constant-input point (G, n_inputs): does the model have a stable equilibrium there? (G,) bool.

    Comparing the domains of two models on the same points says whether a change of parameters
    (e.g. simulation-error refinement) moved the region where the model has a stable steady state.
    """
    pts = np.asarray(points, dtype=float)
    out = np.zeros(pts.shape[0], dtype=bool)
    for i, row in enumerate(pts):
        try:
            out[i] = any(e.stable for e in polynomial_equilibria(model, row))
        except ValueError:  # degenerate static model at this point: no isolated equilibrium
            out[i] = False
    return out
