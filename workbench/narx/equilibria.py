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
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np

from workbench.narx.static_tables import (
    EquilibriumTables,
    companion_eigenvalues_many,
    equilibrium_tables,
    lag_gradients,
    newton_polish,
    polyroots_many,
    static_coefficients,
)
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
        u = np.array([_constant(u_bar[k], k) for k in names])
    else:
        values = np.asarray(u_bar, dtype=object)
        if values.ndim > 1:
            raise ValueError(f"constant inputs must be one number per input {names}, got shape {values.shape}")
        values = values.reshape(-1)
        if values.shape[0] != len(names):
            raise ValueError(f"expected {len(names)} constant inputs {names}, got {values.shape[0]}")
        u = np.array([_constant(v, n) for v, n in zip(values.tolist(), names)], dtype=float)
    if not np.all(np.isfinite(u)):
        raise ValueError(f"constant inputs must be finite, got {u.tolist()}")
    return u


def constant_input_rows(names: Sequence[str], U: object) -> np.ndarray:
    """Rows of constant inputs (G, n_inputs) in ``names`` order, checked: a 2-D array of numbers with one
    column per input (one input: (G,) too; one point: (n_inputs,) too). An array of another width is
    refused, never reshaped into rows of other inputs.

    Parameters
    ----------
    names
        The input channels, in column order.
    U
        The points.

    Returns
    -------
    numpy.ndarray
        (G, n_inputs) float64.

    Raises
    ------
    ValueError
        Naming the shape given and the one expected, or a value that is not a number.
    """
    names = list(names)
    A = np.asarray(U)
    if A.dtype.kind not in "iuf":
        raise ValueError(f"constant inputs U must hold numbers, got an array of dtype {A.dtype}")
    A = A.astype(float)
    if A.ndim == 1 and (len(names) == 1 or A.shape[0] == len(names)):
        A = A[:, None] if len(names) == 1 else A[None, :]
    if A.ndim != 2 or A.shape[1] != len(names):
        raise ValueError(
            f"constant inputs U must have shape (G, {len(names)}) (one column per input {names}), got {A.shape}"
        )
    return A


def _constant(value: object, name: str) -> float:
    """One constant input ``value`` of channel ``name`` as a float, else ValueError naming the channel (an
    array for one channel, a string, a bool)."""
    if isinstance(value, np.ndarray) and value.ndim == 0 and value.dtype.kind in "iuf":
        value = value.item()
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"constant input {name!r} must be one number, got {value!r}")
    return float(value)


def _input_vector(model: PolynomialNARX, u_bar: Mapping[str, float] | Sequence[float]) -> np.ndarray:
    return constant_inputs(model.inputs, u_bar)


def _check_direction(direction: float) -> float:
    if direction not in (-1.0, 0.0, 1.0):
        raise ValueError(f"direction must be +1 (loading), -1 (unloading) or 0 (at rest), got {direction!r}")
    return float(direction)


def _tables(model: PolynomialNARX) -> EquilibriumTables:
    """The model's :class:`~workbench.narx.static_tables.EquilibriumTables`, cached where the model caches
    them (``PolynomialNARX.equilibrium_tables``), else built."""
    cached = getattr(model, "equilibrium_tables", None)
    return cached() if callable(cached) else equilibrium_tables(model)


def static_polynomial(
    model: PolynomialNARX, u_bar: Mapping[str, float] | Sequence[float], direction: float = 0.0
) -> np.ndarray:
    """Coefficients c_p (low to high degree) of F(ȳ) = Σ_p c_p ȳ^p, the static model at ``u_bar``.

    Built from the cluster coefficients (lags are irrelevant at steady state); clusters with sign(Δy)
    take ``direction``^p, those with |Δy| vanish (quasi-static).
    """
    u = _input_vector(model, u_bar)
    return static_coefficients(_tables(model), u[None], _check_direction(direction))[0]


def lag_gradient(model: PolynomialNARX, y_bar: float, u: np.ndarray, direction: float = 0.0) -> np.ndarray:
    """∂y(k)/∂y(k-i) for i = 1..n_y at the steady state (ȳ, ū), shape (n_y,); on the branch ``direction``
    for sign(Δy)/|Δy| factors (see :func:`workbench.narx.output_functions.static_gradient`)."""
    U = np.asarray(u, dtype=float).reshape(1, -1)
    return lag_gradients(_tables(model), np.array([float(y_bar)]), U, float(direction))[0]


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
    one with no real root returns an empty list. One point of :func:`polynomial_equilibria_many`.
    """
    u = _input_vector(model, u_bar)
    return polynomial_equilibria_many(model, u[None], imag_tol=imag_tol, direction=direction)[0]


def polynomial_equilibria_many(
    model: PolynomialNARX, U: np.ndarray, *, imag_tol: float = 1e-8, direction: float = 0.0
) -> list[list[Equilibrium]]:
    """:func:`polynomial_equilibria` at every row of ``U`` (G, n_inputs), evaluated together (docs/design.md,
    "Batched equilibria"): one list per row, as the per-point function returns it; the first degenerate row
    (F(ȳ) ≡ ȳ) raises its ValueError."""
    out = _equilibria_rows(model, constant_input_rows(model.inputs, U), imag_tol, direction)
    for e in out:
        if isinstance(e, ValueError):
            raise e
    return out  # type: ignore[return-value]


def _equilibria_rows(
    model: PolynomialNARX, U: np.ndarray, imag_tol: float, direction: float
) -> list[list[Equilibrium] | ValueError]:
    """Per row of ``U`` (G, n_inputs) its equilibria, or the ValueError of a degenerate static model."""
    U = np.asarray(U, dtype=float).reshape(-1, len(model.inputs))
    d = _check_direction(direction)
    tables = _tables(model)
    finite = np.all(np.isfinite(U), axis=1)
    U0 = np.where(finite[:, None], U, 0.0)
    with np.errstate(over="ignore", invalid="ignore"):
        C = _shifted(static_coefficients(tables, U0, d))
        overflow = finite & ~np.all(np.isfinite(C), axis=1)  # u so large that a coefficient leaves float64
        C = np.where(overflow[:, None], 0.0, C)  # (before the cancellation test, which reads inf as cancelled)
        C = np.where(_cancelled(C, tables, U0, d), 0.0, C)
    s = _balancing_scale(C)
    C = C * np.exp2(np.log2(s)[:, None] * np.arange(C.shape[1]))  # ȳ = s·z: coefficients of z, exact powers of 2
    top, degenerate = _leading(C)
    degenerate |= ~finite | overflow
    C = np.where(np.arange(C.shape[1]) <= top[:, None], C, 0.0)
    row, z = _real_roots(C, top, degenerate, imag_tol)
    y = newton_polish(C[row], z) * s[row]
    eig = companion_eigenvalues_many(lag_gradients(tables, y, U[row], d))
    stable = np.all(np.abs(eig) < 1.0, axis=1)
    found: list[list[Equilibrium]] = [[] for _ in range(U.shape[0])]
    for k, (g, r) in enumerate(zip(row.tolist(), y.tolist())):
        found[g].append(Equilibrium(r, bool(stable[k]), eig[k], tuple(U[g].tolist())))
    out: list[list[Equilibrium] | ValueError] = []
    for g, eqs in enumerate(found):
        if not finite[g]:
            out.append(ValueError(f"constant inputs must be finite, got {U[g].tolist()}"))
        elif overflow[g]:
            out.append(
                ValueError(
                    f"constant inputs u={U[g].tolist()} (model units) are too large: a coefficient of the static "
                    "polynomial overflows float64 there, its equilibria cannot be computed"
                )
            )
        elif degenerate[g]:
            out.append(ValueError(f"degenerate static model at u={U[g].tolist()}: every ȳ is an equilibrium"))
        else:
            out.append(_merged(eqs))
    return out


def _shifted(coef: np.ndarray) -> np.ndarray:
    """F(ȳ) - ȳ: the static coefficients (G, P) with at least two columns and 1 subtracted at degree 1."""
    C = coef if coef.shape[1] >= 2 else np.concatenate([coef, np.zeros((coef.shape[0], 1))], axis=1)
    C = C.copy()
    C[:, 1] -= 1.0
    return C


def _cancelled(C: np.ndarray, tables: EquilibriumTables, U: np.ndarray, direction: float) -> np.ndarray:
    """Which coefficients of F(ȳ) - ȳ (G, P) are zero up to rounding: at most 64 ε of the sum of the absolute
    values of the cluster contributions (and the 1 at degree 1) that made them (G, P) bool."""
    magnitude = static_coefficients(replace(tables, sigma=np.abs(tables.sigma)), np.abs(U), abs(direction))
    magnitude = np.concatenate([magnitude, np.zeros((C.shape[0], C.shape[1] - magnitude.shape[1]))], axis=1)
    magnitude[:, 1] += 1.0
    return np.abs(C) <= 64 * np.finfo(float).eps * magnitude


def _balancing_scale(C: np.ndarray) -> np.ndarray:
    """Per row of ``C`` (G, P) a power of two s (G,) for which ȳ = s·z balances the lowest and the highest
    nonzero coefficients of the polynomial in z (|c_m| s^m ≈ |c_n| s^n): the root finder and the negligible-
    coefficient test of :func:`_leading` then see every coefficient at the scale of the roots, not of ȳ = 1
    (``equilibria([1e14])`` of y(k) = 0.5 y(k-1) + u(k-1): ȳ = 2e14). 1 where it would overflow."""
    nz = C != 0.0
    P = C.shape[1]
    any_nz = nz.any(axis=1)
    low = np.argmax(nz, axis=1)
    high = P - 1 - np.argmax(nz[:, ::-1], axis=1)
    rows = np.arange(C.shape[0])
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        ratio = np.log2(np.abs(C[rows, low])) - np.log2(np.abs(C[rows, high]))
        k = np.round(ratio / np.maximum(high - low, 1))
        k = np.where(any_nz & (high > low) & np.isfinite(k), k, 0.0)
        fits = np.all(np.isfinite(C * np.exp2(k[:, None] * np.arange(P))), axis=1)
    return np.exp2(np.where(fits, k, 0.0))


def _leading(C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per row of ``C`` (G, P): the index of the highest coefficient above 1e-14 of the largest (G,), and
    whether the row is degenerate (all zero, F(ȳ) ≡ ȳ) (G,)."""
    scale = np.max(np.abs(C), axis=1)
    nz = np.abs(C) > 1e-14 * scale[:, None]  # relative only: a balanced row may be all subnormal (ȳ = 5e-324)
    degenerate = (scale == 0.0) | ~nz.any(axis=1)
    top = C.shape[1] - 1 - np.argmax(nz[:, ::-1], axis=1)
    return np.where(degenerate, 0, top), degenerate


def _real_roots(C: np.ndarray, top: np.ndarray, skip: np.ndarray, imag_tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The distinct real roots of every row of ``C`` (G, P) of degree ``top`` (G,), rows ``skip`` (G,) left
    out: as flat arrays (row (R,), root (R,)), sorted by row then root (np.unique per row)."""
    rows, roots = [], []
    for n in np.unique(top[~skip]).tolist():
        if n < 1:
            continue  # a nonzero constant: no equilibrium
        g = np.flatnonzero((top == n) & ~skip)
        r = polyroots_many(C[g, : n + 1])
        real = np.abs(r.imag) <= imag_tol * np.maximum(1.0, np.abs(r))
        for i, gi in enumerate(g.tolist()):
            u = np.unique(r[i][real[i]].real)
            rows.append(np.full(u.shape[0], gi)), roots.append(u)
    if not rows:
        return np.zeros(0, dtype=np.intp), np.zeros(0)
    row, y = np.concatenate(rows), np.concatenate(roots)
    order = np.argsort(row, kind="stable")
    return row[order], y[order]


def _merged(eqs: list[Equilibrium]) -> list[Equilibrium]:
    """``eqs`` sorted by ȳ, roots that polishing made coincide (within 1e-12 relative) merged."""
    eqs = sorted(eqs, key=lambda e: e.y)
    merged: list[Equilibrium] = []
    for e in eqs:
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
    One point of :func:`fixed_points_many`.
    """
    return fixed_points_many(
        lambda y, _: step(y),
        bracket,
        np.asarray(u, dtype=float).reshape(1, -1),
        lag_gradients=lambda r, _: np.array([lag_gradient(float(v)) for v in r]).reshape(r.shape[0], -1),
        n_grid=n_grid,
        xtol=xtol,
    )[0]


def fixed_points_many(
    step: Callable[[np.ndarray, np.ndarray], np.ndarray],
    bracket: tuple[float, float],
    U: np.ndarray,
    *,
    lag_gradients: Callable[[np.ndarray, np.ndarray], np.ndarray],
    n_grid: int = 2001,
    xtol: float = 1e-12,
) -> list[list[Equilibrium]]:
    """:func:`fixed_points` at every row of ``U`` (G, n_inputs) together (docs/design.md, "Batched equilibria").

    ``step(ybar, rows)`` maps candidates ȳ (M,) at the points ``rows`` (M,) (indices into ``U``) to the next
    output (M,): the grids of all points are one call, and each iteration of Brent's method one call over
    every bracket still open (:func:`brentq_many`, scipy's brentq step by step); ``lag_gradients(ȳ, rows)``
    gives ∂y(k)/∂y(k-i) (R, n_y) at the roots. One list of equilibria per row, in grid order.
    """
    lo, hi = float(bracket[0]), float(bracket[1])
    if not (np.isfinite(lo) and np.isfinite(hi)) or not lo < hi:
        raise ValueError(f"bracket must be finite with lo < hi, got {bracket}")
    if n_grid < 3:
        raise ValueError(f"n_grid must be >= 3, got {n_grid}")
    U = np.asarray(U, dtype=float).reshape(len(U), -1)
    G = U.shape[0]
    grid = np.linspace(lo, hi, n_grid)
    yg = np.tile(grid, G)
    h = (np.asarray(step(yg, np.repeat(np.arange(G), n_grid)), dtype=float) - yg).reshape(G, n_grid)
    a, b = h[:, :-1], h[:, 1:]
    finite = np.isfinite(a) & np.isfinite(b)
    exact = finite & (a == 0.0)
    crossing = finite & (a * b < 0.0)
    g, i = np.nonzero(crossing)  # row-major: per point in grid order
    h_at = lambda x, lane: np.asarray(step(x, g[lane]), dtype=float) - x
    refined = brentq_many(h_at, grid[i], grid[i + 1], a[g, i], b[g, i], xtol=xtol)
    roots = np.where(exact, grid[:-1], np.nan)
    roots[g, i] = refined
    roots = np.concatenate([roots, np.where(h[:, -1:] == 0.0, grid[-1], np.nan)], axis=1)
    row, col = np.nonzero(np.isfinite(roots))
    r = roots[row, col]
    grads = np.asarray(lag_gradients(r, row), dtype=float).reshape(r.shape[0], -1) if r.size else np.zeros((0, 0))
    eig = companion_eigenvalues_many(grads)
    stable = np.all(np.abs(eig) < 1.0, axis=1)
    out: list[list[Equilibrium]] = [[] for _ in range(G)]
    for k, (p, y) in enumerate(zip(row.tolist(), r.tolist())):
        out[p].append(Equilibrium(y, bool(stable[k]), eig[k], tuple(U[p].tolist())))
    return out


#: scipy.optimize.brentq's default (and smallest) relative tolerance, 4 ε
BRENT_RTOL = 4 * np.finfo(float).eps


def brentq_many(
    f: Callable[[np.ndarray, np.ndarray], np.ndarray],
    a: np.ndarray,
    b: np.ndarray,
    fa: np.ndarray,
    fb: np.ndarray,
    *,
    xtol: float = 2e-12,
    rtol: float = BRENT_RTOL,
    maxiter: int = 100,
) -> np.ndarray:
    """Roots (K,) of K bracketed scalar equations by Brent's method, every bracket [a, b] (K,) with f(a) = ``fa``,
    f(b) = ``fb`` (K,) of opposite signs; ``f(x, lanes)`` evaluates x (M,) for the equations ``lanes`` (M,), one
    call per iteration over the brackets not yet converged. The iteration of scipy's brentq
    (scipy/optimize/Zeros/brentq.c) lane by lane: the same roots where f gives the same values."""
    x = _BrentLanes(np.asarray(a, dtype=float), np.asarray(b, dtype=float), fa, fb)
    if np.any((np.signbit(x.fpre) == np.signbit(x.fcur)) & (x.fpre != 0) & (x.fcur != 0)):
        raise ValueError("f(a) and f(b) must have different signs")
    x.finish((x.fpre == 0) | (x.fcur == 0), np.where(x.fpre == 0, x.xpre, x.xcur))
    for _ in range(maxiter):
        lanes = x.step(xtol, rtol)
        if lanes.size == 0:
            return x.root
        fx = np.asarray(f(x.xcur[lanes], lanes), dtype=float)
        if np.any(np.isnan(fx)):
            raise ValueError(
                f"The function value at x={x.xcur[lanes][np.isnan(fx)][0]:f} is NaN; solver cannot continue."
            )
        x.fcur[lanes] = fx
    if x.open.any():
        raise RuntimeError(f"Failed to converge after {maxiter} iterations, value is {x.xcur[x.open][0]}")
    return x.root


class _BrentLanes:
    """The state of :func:`brentq_many`: per lane brentq.c's xpre, xcur, xblk, fpre, fcur, fblk, spre, scur."""

    def __init__(self, a: np.ndarray, b: np.ndarray, fa: np.ndarray, fb: np.ndarray) -> None:
        self.xpre, self.xcur = a.copy(), b.copy()
        self.fpre, self.fcur = np.array(fa, dtype=float), np.array(fb, dtype=float)
        self.xblk, self.fblk = np.zeros_like(a), np.zeros_like(a)
        self.spre, self.scur = np.zeros_like(a), np.zeros_like(a)
        self.root = np.full(a.shape, np.nan)
        self.open = np.ones(a.shape, dtype=bool)

    def finish(self, done: np.ndarray, at: np.ndarray) -> None:
        """Lanes ``done`` (K,) converged to ``at`` (K,)."""
        done = done & self.open
        self.root[done] = at[done]
        self.open &= ~done

    def step(self, xtol: float, rtol: float) -> np.ndarray:
        """One iteration on the open lanes (the evaluation left to the caller): the lanes needing f(xcur)."""
        k = np.flatnonzero(self.open)
        xpre, xcur, xblk = self.xpre[k], self.xcur[k], self.xblk[k]
        fpre, fcur, fblk = self.fpre[k], self.fcur[k], self.fblk[k]
        spre, scur = self.spre[k], self.scur[k]
        new = (fpre != 0) & (fcur != 0) & (np.signbit(fpre) != np.signbit(fcur))
        xblk, fblk = np.where(new, xpre, xblk), np.where(new, fpre, fblk)
        spre, scur = np.where(new, xcur - xpre, spre), np.where(new, xcur - xpre, scur)
        swap = np.abs(fblk) < np.abs(fcur)
        xpre, xcur, xblk = np.where(swap, xcur, xpre), np.where(swap, xblk, xcur), np.where(swap, xcur, xblk)
        fpre, fcur, fblk = np.where(swap, fcur, fpre), np.where(swap, fblk, fcur), np.where(swap, fcur, fblk)
        delta = (xtol + rtol * np.abs(xcur)) / 2
        sbis = (xblk - xcur) / 2
        conv = (fcur == 0) | (np.abs(sbis) < delta)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            interp = -fcur * (xcur - xpre) / (fcur - fpre)
            dpre = (fpre - fcur) / (xpre - xcur)
            dblk = (fblk - fcur) / (xblk - xcur)
            extrap = -fcur * (fblk * dblk - fpre * dpre) / (dblk * dpre * (fblk - fpre))
        stry = np.where(xpre == xblk, interp, extrap)
        tried = (np.abs(spre) > delta) & (np.abs(fcur) < np.abs(fpre))
        bound = np.abs(spre)
        bound = np.where(bound < 3 * np.abs(sbis) - delta, bound, 3 * np.abs(sbis) - delta)
        good = tried & (2 * np.abs(stry) < bound)
        spre, scur = np.where(good, scur, sbis), np.where(good, stry, sbis)
        xnext = np.where(np.abs(scur) > delta, xcur + scur, xcur + np.where(sbis > 0, delta, -delta))
        self.root[k[conv]] = xcur[conv]
        self.open[k[conv]] = False
        self.xpre[k], self.fpre[k] = xcur, fcur  # (converged lanes are closed: their state no longer matters)
        self.xcur[k], self.xblk[k], self.fblk[k] = xnext, xblk, fblk
        self.spre[k], self.scur[k] = spre, scur
        return k[~conv]


def stability_domain(model: PolynomialNARX, points: np.ndarray) -> np.ndarray:
    """For each constant-input point (G, n_inputs): does the model have a stable equilibrium there? (G,) bool.

    Comparing the domains of two models on the same points says whether a change of parameters
    (e.g. simulation-error refinement) moved the region where the model has a stable steady state.
    A degenerate static model at a point (no isolated equilibrium) counts as not stable there.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, len(model.inputs))
    rows = _equilibria_rows(model, pts, 1e-8, 0.0)
    return np.array([not isinstance(e, ValueError) and any(q.stable for q in e) for e in rows], dtype=bool)
