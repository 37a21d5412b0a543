"""Uncertainty of the paper's analysis (docs/design.md, "Model validation: uncertainty"): delta-method
intervals of model (19)'s stability bounds, equilibria and cluster coefficients against a parametric
bootstrap of 200 re-identifications."""

import numpy as np
import pytest
from scipy.signal import lfilter

from workbench.analysis.hysteresis import bounding_structure, stability_interval
from workbench.analysis.paper import MODEL_19_TERMS, MODEL_19_THETA, model_19
from workbench.analysis.uncertainty import (
    cluster_uncertainty,
    equilibrium_gradient,
    equilibrium_standard_errors,
    stability_bounds,
)
from workbench.narx import PolynomialNARX, Term, fit_narx
from workbench.narx.uncertainty import Z95

INPUTS = ["x1", "x2", "x3"]


def damper_like_inputs(n: int = 1500, seed: int = 0) -> np.ndarray:
    """Normalised (E, v, sign v) as in the paper's recipe: low-pass filtered white noise."""
    rng = np.random.default_rng(seed)
    b = np.ones(12) / 12
    E = lfilter(b, 1, rng.standard_normal(n + 50))[50:]
    v = lfilter(b, 1, rng.standard_normal(n + 50))[50:]
    E = np.clip(0.5 + 0.5 * E / np.std(E) * 0.35, 0, 1)
    v = v / np.max(np.abs(v))
    return np.column_stack([E, v, np.sign(v)])


def equation_error_data(theta, U: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """y(k) = F(y(k-1), u(k-1); θ) + e(k), e white: model (19) driven by e as a direct input x4(k)."""
    m = PolynomialNARX("y", [*INPUTS, "x4"], [*MODEL_19_TERMS, "x4(k)"], [*theta, 1.0])
    e = sigma * rng.standard_normal(U.shape[0])
    return m.simulate(np.column_stack([U, e]), [0.0]).y


def fit19(U: np.ndarray, y: np.ndarray) -> PolynomialNARX:
    sig = {"y": y, **{n: U[:, i] for i, n in enumerate(INPUTS)}}
    model, _ = fit_narx([Term.parse(t) for t in MODEL_19_TERMS], sig, "y", INPUTS, estimator="ls")
    return model


@pytest.fixture(scope="module")
def identified():
    U = damper_like_inputs()
    rng = np.random.default_rng(7)
    y = equation_error_data(MODEL_19_THETA, U, 0.02, rng)
    model = fit19(U, y)
    sigma = float(np.sqrt(np.sum((y - model.predict_one_step(U, y))[1:] ** 2) / (len(y) - 1 - 4)))
    boot = []
    for _ in range(200):  # parametric bootstrap: re-identify on data simulated from the estimate
        boot.append(fit19(U, equation_error_data(model.theta, U, sigma, rng)))
    return model, boot


def test_model_19_bounds_are_the_paper_values():
    lo, hi = stability_interval(model_19(), ["x2", "x3"])
    assert (round(lo, 4), round(hi, 4)) == (-0.3322, 4.2060)
    sb = stability_bounds(model_19().with_covariance(np.eye(4) * 1e-6), ["x2", "x3"])
    assert (sb.lower, sb.upper) == pytest.approx((lo, hi), rel=1e-12)
    a, b = MODEL_19_THETA[0], MODEL_19_THETA[3]  # closed form: d end/da = -1/b, d end/db = -(±1 - a)/b²
    var_hi = 1e-6 * ((1 / b) ** 2 + ((-1 - a) / b**2) ** 2)
    var_lo = 1e-6 * ((1 / b) ** 2 + ((1 - a) / b**2) ** 2)
    np.testing.assert_allclose(np.diag(sb.covariance), [var_lo, var_hi], rtol=1e-12)
    assert sb.statement() == "stable for -0.33 ± 0.00 < x̄2x̄3 < 4.21 ± 0.02 (95 %)"


def test_delta_method_stability_bounds_agree_with_the_bootstrap(identified):
    model, boot = identified
    sb = stability_bounds(model, ["x2", "x3"])
    ends = np.array([stability_interval(m, ["x2", "x3"]) for m in boot])
    for j, end in enumerate(("lower", "upper")):
        delta = np.array(sb.interval(end))
        pct = np.percentile(ends[:, j], [2.5, 97.5])
        width = delta[1] - delta[0]
        assert np.all(np.abs(delta - pct) <= 0.2 * width), (end, delta, pct)


def test_equilibrium_and_cluster_standard_errors_agree_with_the_bootstrap(identified):
    model, boot = identified
    H = bounding_structure(model, {"x1": 0.5, "x2": np.array([-0.5, 0.2, 0.8])}, "x3")
    se = equilibrium_standard_errors(model, H)
    for name, br in H.branches.items():
        ys = np.array(
            [bounding_structure(m, {"x1": 0.5, "x2": br.points[:, 1]}, "x3").branches[name].y[:, 0] for m in boot]
        )
        np.testing.assert_allclose(se[name][:, 0], np.std(ys, axis=0, ddof=1), rtol=0.2)
    cu = cluster_uncertainty(model)
    vals = np.array([cluster_uncertainty(m).values for m in boot])
    np.testing.assert_allclose(cu.standard_errors, np.std(vals, axis=0, ddof=1), rtol=0.2)


def test_equilibrium_gradient_matches_finite_differences():
    m = PolynomialNARX("y", ["x"], ["y(k-1)", "x(k-1)", "y(k-1)^2*x(k-2)", "1"], [0.4, 1.2, -0.1, 0.3])
    u = np.array([0.7])
    (eq,) = [e for e in m.equilibria(u) if e.stable]
    g = equilibrium_gradient(m, eq.y, u)
    for i in range(4):
        th = np.array(m.theta)
        th[i] += 1e-7
        m2 = PolynomialNARX("y", ["x"], m.terms, th)
        y2 = min((e.y for e in m2.equilibria(u)), key=lambda v: abs(v - eq.y))
        assert g[i] == pytest.approx((y2 - eq.y) / 1e-7, rel=1e-5)
    assert Z95 == pytest.approx(1.959964, abs=1e-6)
