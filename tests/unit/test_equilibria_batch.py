"""The batched equilibria (docs/design.md, "Batched equilibria") against the per-point implementation they
replace, kept here as the reference: static polynomials, lag gradients, equilibria (same lists, order and
stability, values to rounding), bounding structures, operating ranges and the RBF's fixed points; on models
with inputs only, with sign(Δy)/|Δy| factors, and on the degenerate cases (no real root, a nonzero constant,
F(ȳ) ≡ ȳ)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
from scipy.optimize import brentq

from workbench.analysis.hysteresis import (
    bounding_structure,
    equilibrium_table,
    operating_range,
    output_bounding_structure,
)
from workbench.narx import PolynomialNARX, polynomial_equilibria, static_polynomial
from workbench.narx.equilibria import (
    Equilibrium,
    brentq_many,
    companion_eigenvalues,
    lag_gradient,
    polynomial_equilibria_many,
    stability_domain,
)
from workbench.narx.output_functions import names_of, output_key, static_factor, static_gradient

# -- the per-point implementation (workbench/narx/equilibria.py before the batched evaluation) ---------------


def ref_static_polynomial(model: PolynomialNARX, u: np.ndarray, d: float) -> np.ndarray:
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


def ref_lag_gradient(model: PolynomialNARX, y_bar: float, u: np.ndarray, d: float) -> np.ndarray:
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
            grad += xpart * static_gradient(output_key(t.factors, model.output), y_bar, d, model.ylag)
            continue
        py = sum(f.power for f in ys)
        for f in ys:
            grad[f.lag - 1] += xpart * f.power * y_bar ** (py - 1)
    return grad


def ref_equilibria(model: PolynomialNARX, u: Sequence[float], d: float = 0.0) -> list[Equilibrium]:
    u = np.asarray(u, dtype=float)
    coef = ref_static_polynomial(model, u, d).copy()
    if coef.shape[0] < 2:
        coef = np.append(coef, 0.0)
    coef[1] -= 1.0
    scale = np.max(np.abs(coef))
    nz = np.flatnonzero(np.abs(coef) > 1e-14 * max(scale, 1e-300))
    if scale == 0.0 or nz.size == 0:
        raise ValueError(f"degenerate static model at u={u.tolist()}: every ȳ is an equilibrium")
    coef = coef[: nz[-1] + 1]
    if coef.shape[0] == 1:
        return []
    roots = np.polynomial.polynomial.polyroots(coef)
    real = roots[np.abs(roots.imag) <= 1e-8 * np.maximum(1.0, np.abs(roots))].real
    dcoef = np.polynomial.polynomial.polyder(coef)
    out = []
    for r in np.unique(real):
        for _ in range(3):
            dv = np.polynomial.polynomial.polyval(r, dcoef)
            if dv == 0:
                break
            r = r - np.polynomial.polynomial.polyval(r, coef) / dv
        eig = companion_eigenvalues(ref_lag_gradient(model, float(r), u, d))
        out.append(Equilibrium(float(r), bool(np.all(np.abs(eig) < 1.0)), eig, tuple(u.tolist())))
    out.sort(key=lambda e: e.y)
    merged: list[Equilibrium] = []
    for e in out:
        if merged and abs(e.y - merged[-1].y) <= 1e-12 * max(1.0, abs(e.y)):
            continue
        merged.append(e)
    return merged


def assert_same(got: Sequence[Equilibrium], ref: Sequence[Equilibrium], rtol: float = 1e-12) -> None:
    """The same equilibria: count, order, stability, inputs; ȳ and |λ| to rounding."""
    assert len(got) == len(ref)
    for g, r in zip(got, ref):
        assert g.stable == r.stable and g.u == r.u
        assert g.y == pytest.approx(r.y, rel=rtol, abs=rtol)
        np.testing.assert_allclose(
            np.sort_complex(g.eigenvalues), np.sort_complex(r.eigenvalues), rtol=1e-9, atol=1e-12
        )


# -- models ------------------------------------------------------------------------------------------------

MODEL_19 = PolynomialNARX(
    "y",
    ["x1", "x2", "x3"],
    ["y(k-1)", "x3(k-1)", "x2(k-1)*x1(k-1)", "x3(k-1)*x2(k-1)*y(k-1)"],
    [0.8536, 0.0388, 0.6143, -0.4407],
)
#: two lags, cubic in y, products of inputs with y: up to three real roots, some unstable
CUBIC = PolynomialNARX(
    "y",
    ["x1", "x2"],
    ["1", "y(k-1)", "y(k-2)", "y(k-1)^2", "y(k-1)*y(k-2)^2", "x1(k-1)", "x1(k-2)^2*y(k-1)", "x2(k-1)*y(k-2)"],
    [0.01, 1.3, 0.25, 0.05, -0.6, 0.3, -0.2, 0.15],
)
#: sign(Δy)/|Δy| factors alone and with y and inputs (the Bouc–Wen models' kind)
DRIVEN = PolynomialNARX(
    "y",
    ["x1"],
    [
        "y(k-1)",
        "y(k-2)",
        "x1(k-1)",
        "sign_dy(k-1)",
        "y(k-1)*sign_dy(k-1)",
        "abs_dy(k-1)*y(k-1)",
        "abs_dy(k-1)*x1(k-1)^2",
        "abs_dy(k-1)^2*y(k-2)",
        "sign_dy(k-1)^2*y(k-1)^2",
        "y(k-1)*y(k-2)*abs_dy(k-1)",
    ],
    [0.9, -0.2, 0.5, 0.05, 0.1, -0.4, 0.3, 0.2, -0.03, 0.07],
)
MODELS = {"model_19": MODEL_19, "cubic": CUBIC, "driven": DRIVEN}
RNG = np.random.default_rng(7)


def _points(model: PolynomialNARX, n: int = 60) -> np.ndarray:
    P = RNG.uniform(-1.5, 1.5, size=(n, len(model.inputs)))
    P[: n // 4] = np.round(P[: n // 4])  # exact zeros and ±1 (sign inputs)
    return P


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("d", [1.0, -1.0, 0.0])
def test_static_polynomial_and_lag_gradient_match_the_per_point_loops(name: str, d: float) -> None:
    m = MODELS[name]
    for u in _points(m, 20):
        np.testing.assert_allclose(static_polynomial(m, u, d), ref_static_polynomial(m, u, d), rtol=1e-14, atol=1e-15)
        for y in (0.0, -0.7, 1.3):
            got, ref = lag_gradient(m, y, u, d), ref_lag_gradient(m, y, u, d)
            np.testing.assert_allclose(got, ref, rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("name", sorted(MODELS))
@pytest.mark.parametrize("d", [1.0, -1.0, 0.0])
def test_batched_equilibria_match_the_per_point_implementation(name: str, d: float) -> None:
    m = MODELS[name]
    P = _points(m)
    many = polynomial_equilibria_many(m, P, direction=d)
    assert len(many) == P.shape[0]
    n_roots = 0
    for u, got in zip(P, many):
        ref = ref_equilibria(m, u, d)
        assert_same(got, ref)
        assert_same(polynomial_equilibria(m, u, direction=d), ref)
        n_roots += len(ref)
    assert n_roots > 0
    if name == "cubic":  # several roots at a point, stable and unstable ones
        assert max(len(e) for e in many) >= 2 and any(not q.stable for e in many for q in e)


def test_degenerate_cases_as_the_per_point_implementation() -> None:
    none = PolynomialNARX("y", ["x1"], ["1", "y(k-1)^2"], [1.0, 1.0])  # ȳ² - ȳ + 1: no real root
    const = PolynomialNARX("y", ["x1"], ["x1(k-1)", "y(k-1)"], [0.5, 1.0])  # F(ȳ) - ȳ = 0.5 x̄1
    assert polynomial_equilibria_many(none, [[0.0], [2.0]]) == [[], []]
    assert ref_equilibria(const, [1.0]) == [] and polynomial_equilibria_many(const, [[1.0], [3.0]]) == [[], []]
    with pytest.raises(ValueError, match=r"degenerate static model at u=\[0.0\]"):
        polynomial_equilibria_many(const, [[1.0], [0.0], [2.0]])  # F(ȳ) ≡ ȳ at x̄1 = 0
    with pytest.raises(ValueError, match="degenerate"):
        polynomial_equilibria(const, [0.0])
    with pytest.raises(ValueError, match="finite"):
        polynomial_equilibria_many(const, [[1.0], [np.nan]])
    np.testing.assert_array_equal(stability_domain(const, np.array([[1.0], [0.0], [np.inf]])), [False] * 3)
    lin = PolynomialNARX("y", ["x1"], ["x1(k-1)", "y(k-1)"], [0.5, 0.5])
    np.testing.assert_array_equal(stability_domain(lin, np.array([[1.0], [0.0]])), [True, True])
    assert polynomial_equilibria_many(lin, np.zeros((0, 1))) == []
    no_y = PolynomialNARX("y", ["x1"], ["x1(k-1)"], [2.0])  # ylag 0: no eigenvalues, stable
    (e,) = polynomial_equilibria_many(no_y, [[1.5]])[0]
    assert e.y == pytest.approx(3.0) and e.stable and e.eigenvalues.shape == (0,)


def test_bounding_structures_and_operating_range_match_point_by_point() -> None:
    x = np.linspace(-1.0, 1.0, 41)
    H = bounding_structure(MODEL_19, {"x1": 0.5, "x2": x}, "x3")
    for br in H.branches.values():
        Y, S = equilibrium_table([ref_equilibria(MODEL_19, row) for row in br.points])
        np.testing.assert_allclose(br.y, Y, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(br.stable, S)
    H = output_bounding_structure(DRIVEN, {"x1": x})
    for br in H.branches.values():
        Y, S = equilibrium_table([ref_equilibria(DRIVEN, row, br.phi) for row in br.points])
        np.testing.assert_allclose(br.y, Y, rtol=1e-12, atol=1e-14)
        np.testing.assert_array_equal(br.stable, S)
    U = np.repeat(_points(CUBIC, 30), 3, axis=0)[RNG.permutation(90)]
    ref = [any(e.stable for e in ref_equilibria(CUBIC, row)) for row in U]
    np.testing.assert_array_equal(operating_range(CUBIC, U), ref)
    assert operating_range(CUBIC, np.zeros((0, 2))).shape == (0,)


def test_a_model_without_a_batch_is_evaluated_point_by_point() -> None:
    class PerPoint:  # exposes only equilibria(u_bar): the hysteresis analyses' duck type
        input_names = MODEL_19.inputs

        def equilibria(self, u_bar):
            return MODEL_19.equilibria(u_bar)

    U = _points(MODEL_19, 20)
    np.testing.assert_array_equal(operating_range(PerPoint(), U), operating_range(MODEL_19, U))


# -- Brent's method for many brackets ---------------------------------------------------------------------


def test_brentq_many_follows_scipy_brentq_step_by_step() -> None:
    c = np.linspace(-0.9, 0.9, 25)

    def f(x: np.ndarray, lane: np.ndarray) -> np.ndarray:  # IEEE operations only: the same bits in any batch
        return x * x * x + 0.5 * x - c[lane] + 0.1 / (1.0 + x * x)

    a, b = np.full(c.shape, -2.0), np.full(c.shape, 1.5)
    got = brentq_many(f, a, b, f(a, np.arange(25)), f(b, np.arange(25)), xtol=1e-13)
    ref = [brentq(lambda s, i=i: float(f(np.array([s]), np.array([i]))[0]), -2.0, 1.5, xtol=1e-13) for i in range(25)]
    np.testing.assert_array_equal(got, ref)


# -- the RBF's fixed points ----------------------------------------------------------------------------------


def ref_fixed_points(step, bracket, *, lag_gradient, n_grid, xtol, u) -> list[Equilibrium]:
    """workbench.narx.equilibria.fixed_points before the batched evaluation (scipy's brentq per bracket)."""
    lo, hi = bracket
    grid = np.linspace(lo, hi, n_grid)
    h = np.asarray(step(grid), dtype=float) - grid
    a, b = h[:-1], h[1:]
    finite = np.isfinite(a) & np.isfinite(b)
    exact, crossing = finite & (a == 0.0), finite & (a * b < 0.0)
    f = lambda s: float(np.asarray(step(np.array([s])), dtype=float)[0] - s)
    roots = [
        float(grid[i]) if exact[i] else float(brentq(f, grid[i], grid[i + 1], xtol=xtol))
        for i in np.flatnonzero(exact | crossing)
    ]
    if h[-1] == 0.0:
        roots.append(float(grid[-1]))
    out = []
    for r in roots:
        eig = companion_eigenvalues(lag_gradient(r))
        out.append(Equilibrium(r, bool(np.all(np.abs(eig) < 1.0)), eig, tuple(u)))
    return out


@pytest.fixture(scope="module")
def rbf():
    from workbench.pipelines.rbf import RBFPipeline

    from .test_rbf import SMALL, dynamic_dataset

    return RBFPipeline(ylag=2, xlag=2, seed=3).set_params(**SMALL).fit(dynamic_dataset())


def test_rbf_equilibria_many_match_the_per_point_search(rbf) -> None:
    from workbench.rbf.fitted import BRACKET_MARGIN

    lo, hi = rbf.y_range
    span = max(hi - lo, 1e-12)
    bracket = (lo - BRACKET_MARGIN * span, hi + BRACKET_MARGIN * span)
    U = np.column_stack([np.linspace(-1.0, 1.0, 15), np.tile([1.0, -1.0, 0.0], 5)])
    many = rbf.equilibria_many(U)
    assert sum(len(e) for e in many) >= 15
    for u, got in zip(U, many):
        ref = ref_fixed_points(
            lambda g, u=u: rbf._static(np.asarray(g, dtype=float), u),
            bracket,
            lag_gradient=lambda r, u=u: rbf._grad(float(r), u),
            n_grid=401,
            xtol=1e-13,
            u=tuple(u.tolist()),
        )
        assert_same(got, ref, rtol=1e-11)
        assert_same(rbf.equilibria(u), ref, rtol=1e-11)
    H = bounding_structure(rbf, {"u": U[:, 0]}, "s")
    for br in H.branches.values():
        Y, S = equilibrium_table([rbf.equilibria(row) for row in br.points])
        np.testing.assert_allclose(br.y, Y, rtol=1e-11, atol=1e-12)
        np.testing.assert_array_equal(br.stable, S)
    assert rbf.equilibria_many(U[:2], bracket=(50.0, 60.0)) == [[], []]
    with pytest.raises(ValueError, match="finite"):
        rbf.equilibria_many([[0.1, np.nan]])
