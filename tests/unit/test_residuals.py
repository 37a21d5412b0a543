"""Billings–Voon correlation tests (docs/design.md, "Model validation: residual correlation tests"): the
normalised correlation against numpy, and the verdict rule's rates on a known NARX system (fixed seeds)."""

import numpy as np
import pytest

from workbench.analysis.residuals import correlation, correlation_tests, residual_analysis, verdict_limits
from workbench.narx import Term, fit_narx

TRUE = ["y(k-1)", "x1(k-1)", "x1(k-2)", "y(k-1)*x1(k-1)"]


def narx_record(seed: int, n: int = 1000, sigma: float = 0.2) -> dict[str, np.ndarray]:
    """y(k) = 0.5 y(k-1) + u(k-1) + 0.4 u(k-2) - 0.2 y(k-1) u(k-1) + e(k), u and e white."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    e = sigma * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.5 * y[k - 1] + u[k - 1] + 0.4 * u[k - 2] - 0.2 * y[k - 1] * u[k - 1] + e[k]
    return {"y": y, "x1": u}


def verdicts(terms: list[str], seeds=range(50)):
    out = []
    for seed in seeds:
        sig = narx_record(seed)
        model, _ = fit_narx([Term.parse(t) for t in terms], sig, "y", ["x1"], estimator="ls")
        xi = (sig["y"] - model.predict_one_step(sig["x1"], sig["y"]))[2:]
        out.append(residual_analysis("NARX", "identification", xi, {"x1": sig["x1"][2:]}))
    return out


def test_correlation_is_the_lagged_normalised_cross_product():
    rng = np.random.default_rng(0)
    a, b = rng.standard_normal(500), rng.standard_normal(500)
    b[3:] += 0.8 * a[:-3]  # a leads b by 3
    phi = correlation(a, b, 5)
    ac, bc = a - a.mean(), b - b.mean()
    expect = (ac[:-3] @ bc[3:]) / np.sqrt((ac @ ac) * (bc @ bc))
    assert phi[5 + 3] == pytest.approx(expect, rel=1e-12)
    assert np.argmax(np.abs(phi)) == 5 + 3
    assert correlation(a, a, 4)[4] == pytest.approx(1.0)
    assert np.all(np.isnan(correlation(np.ones(50), b[:50], 3)))


def test_the_true_structure_passes_all_five_in_at_least_90_percent_of_50_seeds():
    runs = verdicts(TRUE)
    assert all(len(r.tests) == 5 for r in runs)
    assert np.mean([r.passed for r in runs]) >= 0.9  # 47 of 50 with these seeds


def test_a_missing_linear_term_fails_phi_xi_xi_or_phi_u_xi_in_at_least_90_percent():
    runs = verdicts(["y(k-1)", "x1(k-1)", "y(k-1)*x1(k-1)"])  # without x1(k-2)
    fails = [r.by_function()["xi_xi"] is False or r.by_function()["u_xi"] is False for r in runs]
    assert np.mean(fails) >= 0.9  # 50 of 50
    # the strong lag is where the missing term sits: u leads ξ by 2
    u_xi = next(t for t in runs[0].tests if t.function == "u_xi")
    assert int(u_xi.lags[np.argmax(np.abs(u_xi.values))]) == 2


def test_a_missing_nonlinear_term_is_caught_by_the_nonlinear_functions():
    """Without y(k-1)·u(k-1) the residuals stay white and uncorrelated with u (the linear tests pass often):
    the higher-order functions are what detect it."""
    runs = verdicts(["y(k-1)", "x1(k-1)", "x1(k-2)"], range(20))
    assert np.mean([r.passed is False for r in runs]) >= 0.9
    assert np.mean([r.by_function()["u2_xi2"] is False for r in runs]) >= 0.9


def test_verdict_limits_equal_the_binomial_and_normal_quantiles_of_scipy_stats():
    """q: the smallest count with P(X > q) <= 0.5 % for X ~ B(m, 0.05); z: the normal's upper 0.25 %/m quantile
    (computed with scipy.special, whose import is ~1 s cheaper; the reference is scipy.stats)."""
    stats = pytest.importorskip("scipy.stats")
    for m in range(1, 250):
        q, z = verdict_limits(m)
        assert stats.binom.sf(q, m, 0.05) <= 0.005 < stats.binom.sf(q - 1, m, 0.05)
        assert z == pytest.approx(stats.norm.isf(0.005 / (2 * m)), rel=1e-13)


def test_verdict_limits_and_not_applicable_inputs():
    q, z = verdict_limits(41)
    assert (q, round(z, 2)) == (6, 3.84)
    rng = np.random.default_rng(2)
    xi = rng.standard_normal(400)
    tests = correlation_tests(xi, {"s": np.sign(rng.standard_normal(400)), "v": rng.standard_normal(400)}, 10, ["s"])
    na = [t for t in tests if t.passed is None]
    assert {(t.function, t.input) for t in na} == {("u2_xi", "s"), ("u2_xi2", "s")}
    assert "multi-valued" in na[0].reason
    with pytest.raises(ValueError, match="input 'v' has 399 samples"):
        correlation_tests(xi, {"v": xi[:-1]}, 10)
    with pytest.raises(ValueError, match="max_lag"):
        correlation_tests(xi, {}, 0)
