"""A polynomial model's steady-state algebra as arrays, for many operating points at once.

docs/design.md, "Batched equilibria". What the equilibria of a polynomial model read of it and what does not
depend on the operating point (ȳ, ū) is gathered once into :class:`EquilibriumTables` (cached on the
read-only model, as its cluster coefficients are): per cluster its coefficient, output power and input
powers; per term with an output-side factor its input powers and the entries (lag, coefficient, power of ȳ)
of its lag gradient on each branch. Evaluating the static polynomial, the lag gradients and the companion
eigenvalues at G points is then a few NumPy operations on (G, ·) arrays instead of Python loops over
terms and factors per point. The per-point functions of :mod:`workbench.narx.equilibria` use them too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from workbench.narx.output_functions import Entry, names_of, output_key
from workbench.narx.terms import Cluster, Term


class _Model(Protocol):
    output: str
    inputs: tuple[str, ...]
    terms: tuple[Term, ...]
    theta: np.ndarray

    @property
    def ylag(self) -> int: ...

    def clusters(self) -> dict[Cluster, float]: ...


@dataclass(frozen=True)
class GradientEntries:
    """The lag gradient on one branch: Σ_e θ-weighted input part of term ``term[e]`` · ``coef[e]`` ·
    ȳ^``ypow[e]`` added to ∂y(k)/∂y(k-``lag[e]``); arrays (E,), in term then factor order."""

    term: np.ndarray
    lag: np.ndarray
    coef: np.ndarray
    ypow: np.ndarray


@dataclass(frozen=True)
class EquilibriumTables:
    """What the equilibria of a polynomial model need, independent of the operating point.

    Static polynomial: ``sigma`` (m,) cluster coefficients, ``cl_ypow`` (m,) their output powers, ``cl_index``
    / ``cl_power`` (J, m) the input factors in the cluster's order (index into the inputs, ``n_inputs`` a
    padding column of ones), ``cl_sign`` / ``cl_abs`` (m,) the powers of sign(Δy) and |Δy| (0: none).
    Lag gradient: ``grad_terms`` (t,) the terms with an output-side factor, ``theta`` (t,) their parameters,
    ``t_index`` / ``t_power`` (Jt, t) their input factors (padding as above), ``keys`` their output keys.
    """

    n_inputs: int
    ylag: int
    degree: int
    sigma: np.ndarray
    cl_ypow: np.ndarray
    cl_index: np.ndarray
    cl_power: np.ndarray
    cl_sign: np.ndarray
    cl_abs: np.ndarray
    theta: np.ndarray
    t_index: np.ndarray
    t_power: np.ndarray
    keys: tuple[tuple[Entry, ...], ...]
    _entries: dict[float, GradientEntries] = field(default_factory=dict, repr=False, compare=False)

    def entries(self, direction: float) -> GradientEntries:
        """The lag-gradient entries on the branch ``direction`` (built once per branch)."""
        if direction not in self._entries:
            self._entries[direction] = _gradient_entries(self.keys, direction)
        return self._entries[direction]


def _factor_table(rows: list[list[tuple[int, int]]], n_inputs: int) -> tuple[np.ndarray, np.ndarray]:
    """Per item its (input index, power) factors as (J, m) index and power arrays, padded with (n_inputs, 1)."""
    J = max([0] + [len(r) for r in rows])
    index = np.full((J, len(rows)), n_inputs, dtype=np.intp)
    power = np.ones((J, len(rows)))
    for c, r in enumerate(rows):
        for j, (i, p) in enumerate(r):
            index[j, c], power[j, c] = i, p
    return index, power


def equilibrium_tables(model: _Model) -> EquilibriumTables:
    """The tables of ``model`` (see :class:`EquilibriumTables`); ``model.equilibrium_tables()`` caches them."""
    pos = {s: i for i, s in enumerate(model.inputs)}
    sd, ad = names_of(model.output)
    clusters = model.clusters()
    cl_rows, sign, abs_ = [], [], []
    for cl in clusters:
        cl_rows.append([(pos[s], p) for s, p in cl.powers if s in pos])
        sign.append(cl.power_of(sd))
        abs_.append(cl.power_of(ad))
    ypow = np.array([cl.power_of(model.output) for cl in clusters], dtype=np.intp)
    grad = [i for i, t in enumerate(model.terms) if output_key(t.factors, model.output)]
    t_rows = [[(pos[f.signal], f.power) for f in model.terms[i].factors if f.signal in pos] for i in grad]
    cl_index, cl_power = _factor_table(cl_rows, len(model.inputs))
    t_index, t_power = _factor_table(t_rows, len(model.inputs))
    return EquilibriumTables(
        n_inputs=len(model.inputs),
        ylag=model.ylag,
        degree=int(max([0, *ypow.tolist()])),
        sigma=np.array(list(clusters.values()), dtype=float),
        cl_ypow=ypow,
        cl_index=cl_index,
        cl_power=cl_power,
        cl_sign=np.array(sign, dtype=np.intp),
        cl_abs=np.array(abs_, dtype=np.intp),
        theta=np.asarray(model.theta, dtype=float)[grad],
        t_index=t_index,
        t_power=t_power,
        keys=tuple(output_key(model.terms[i].factors, model.output) for i in grad),
    )


def _gradient_entries(keys: tuple[tuple[Entry, ...], ...], direction: float) -> GradientEntries:
    """Entries of the quasi-static lag gradient (:func:`workbench.narx.output_functions.static_gradient`) of
    each output key: per entry j of a key, the other entries' value at the state (ȳ^p, direction^p for
    sign(Δy), 0 for |Δy|) times entry j's partial."""
    term, lag, coef, ypow = [], [], [], []
    for t, key in enumerate(keys):
        if all(len(e) == 2 for e in key):  # a plain monomial: p ȳ^(py - 1) at each lag, as lag_gradient
            py = sum(e[1] for e in key)
            for e in key:
                term.append(t), lag.append(e[0]), coef.append(float(e[1])), ypow.append(py - 1)
            continue
        for j, e in enumerate(key):
            rest, q = 1.0, 0
            for x in key[:j] + key[j + 1 :]:
                if len(x) == 2:
                    q += x[1]
                else:  # the quasi-static values sign(Δy)^p = direction^p, |Δy|^p = 0
                    rest *= float(direction ** x[1]) if x[2] == "sign" else 0.0
            if rest == 0.0:
                continue
            if len(e) == 2:
                parts = [(e[0], rest * e[1], q + e[1] - 1)]
            elif e[2] == "abs" and e[1] == 1:  # ∂|Δy(k-i)| = direction at lag i, -direction at i + 1
                parts = [(e[0], rest * direction, q), (e[0] + 1, rest * -direction, q)]
            else:  # sign(Δy): piecewise constant; |Δy|^p, p > 1: zero slope at Δy = 0
                parts = []
            for lg, c, p in parts:
                term.append(t), lag.append(lg), coef.append(c), ypow.append(p)
    return GradientEntries(
        np.array(term, dtype=np.intp), np.array(lag, dtype=np.intp), np.array(coef, dtype=float), np.array(ypow)
    )


def _with_ones(U: np.ndarray) -> np.ndarray:
    """``U`` (G, n_inputs) with a column of ones appended (the factor tables' padding), (G, n_inputs + 1)."""
    return np.concatenate([U, np.ones((U.shape[0], 1))], axis=1)


def _products(V: np.ndarray, index: np.ndarray, power: np.ndarray, first: np.ndarray) -> np.ndarray:
    """``first`` (m,) times Π_j V[:, index[j]] ** power[j] per column, in factor order, (G, m)."""
    out = np.broadcast_to(first, (V.shape[0], first.shape[0])).copy()
    for j in range(index.shape[0]):
        out *= V[:, index[j]] ** power[j]
    return out


def static_coefficients(tables: EquilibriumTables, U: np.ndarray, direction: float) -> np.ndarray:
    """Coefficients (G, degree + 1), low to high, of the static polynomial F(ȳ) at each row of ``U``
    (G, n_inputs): Σ over clusters of Σ_Ω · Π ū_i^p (sign(Δy)^p = direction^p, |Δy|^p = 0) at ȳ^{p_y(Ω)}."""
    d = float(direction)
    derived = np.array(
        [(d**s if s else 1.0) * (0.0 if a else 1.0) for s, a in zip(tables.cl_sign.tolist(), tables.cl_abs.tolist())]
    )
    v = _products(_with_ones(U), tables.cl_index, tables.cl_power, tables.sigma * derived)
    coef = np.zeros((U.shape[0], tables.degree + 1))
    for c, p in enumerate(tables.cl_ypow.tolist()):  # cluster order, as the per-point sum
        coef[:, p] += v[:, c]
    return coef


def lag_gradients(tables: EquilibriumTables, y: np.ndarray, U: np.ndarray, direction: float) -> np.ndarray:
    """∂y(k)/∂y(k-i), i = 1..n_y, at the steady states (y[r], U[r]): ``y`` (R,), ``U`` (R, n_inputs) -> (R, n_y)."""
    e = tables.entries(float(direction))
    grad = np.zeros((y.shape[0], tables.ylag))
    if e.term.size == 0:
        return grad
    x = _products(_with_ones(U), tables.t_index, tables.t_power, tables.theta)
    contrib = x[:, e.term] * e.coef * y[:, None] ** e.ypow
    for j, lag in enumerate(e.lag.tolist()):
        grad[:, lag - 1] += contrib[:, j]
    return grad


def companion_eigenvalues_many(A: np.ndarray) -> np.ndarray:
    """Eigenvalues (R, n) of the companion matrices whose first rows are ``A`` (R, n); complex."""
    R, n = A.shape
    if n == 0:
        return np.zeros((R, 0), dtype=complex)
    C = np.zeros((R, n, n))
    C[:, 0] = A
    C[:, 1:, :-1] = np.eye(n - 1)
    return np.linalg.eigvals(C).astype(complex)


def polyroots_many(C: np.ndarray) -> np.ndarray:
    """Roots (B, n) of the polynomials with coefficients ``C`` (B, n + 1), low to high, each with a nonzero
    leading one: :func:`numpy.polynomial.polynomial.polyroots` (the same companion matrix and sort) for a
    stack of equal degree."""
    B, n1 = C.shape
    n = n1 - 1
    if n < 1:
        return np.zeros((B, 0))
    if n == 1:
        return -C[:, :1] / C[:, 1:]
    M = np.zeros((B, n, n))
    M[:, np.arange(1, n), np.arange(n - 1)] = 1.0
    M[:, :, -1] -= C[:, :-1] / C[:, -1:]
    r = np.linalg.eigvals(M[:, ::-1, ::-1])
    r.sort(axis=-1)
    return r


def horner(C: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Σ_p C[r, p] x[r]^p (R,) by Horner's scheme as :func:`numpy.polynomial.polynomial.polyval`; ``C`` (R, P)
    may be padded with zeros at the high degrees."""
    v = C[:, -1] + x * 0
    for p in range(C.shape[1] - 2, -1, -1):
        v = C[:, p] + v * x
    return v


def newton_polish(C: np.ndarray, x: np.ndarray, steps: int = 3) -> np.ndarray:
    """``steps`` Newton steps on the roots ``x`` (R,) of the polynomials ``C`` (R, P); a root whose derivative
    vanishes keeps its last value (as the per-point loop's break)."""
    dC = C[:, 1:] * np.arange(1, C.shape[1])
    x = x.copy()
    active = np.ones(x.shape[0], dtype=bool)
    for _ in range(steps):
        d = horner(dC, x)
        active &= d != 0
        with np.errstate(divide="ignore", invalid="ignore"):
            x = np.where(active, x - horner(C, x) / np.where(active, d, 1.0), x)
    return x
