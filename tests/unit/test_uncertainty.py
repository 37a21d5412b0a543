"""Parameter covariance (docs/design.md, "Model validation: uncertainty"): the equilibrated-QR covariance
equals σ̂²(PᵀP)⁻¹, and the reported standard errors match the spread of estimates over many noise seeds."""

import numpy as np
import pytest

from workbench.core.dataset import Dataset
from workbench.narx import PolynomialNARX, Term, fit_narx
from workbench.narx.estimation import least_squares_fit
from workbench.narx.refine import refine_simulation, simulation_error_covariance
from workbench.narx.uncertainty import delta_method, jacobian_covariance, standard_errors

ARX = [Term.parse("y(k-1)"), Term.parse("x1(k-1)"), Term.parse("x1(k-2)*y(k-1)")]
ARX_THETA = np.array([0.6, 1.0, -0.3])


def test_covariance_equals_the_normal_equations_form_and_ignores_column_scaling():
    rng = np.random.default_rng(1)
    P = rng.standard_normal((200, 3))
    y = P @ [1.0, -0.5, 2.0] + 0.1 * rng.standard_normal(200)
    fit = least_squares_fit(P, y)
    s2 = float(np.sum((y - P @ fit.theta) ** 2)) / (200 - 3)
    np.testing.assert_allclose(fit.sigma2, s2, rtol=1e-12)
    np.testing.assert_allclose(fit.covariance, s2 * np.linalg.inv(P.T @ P), rtol=1e-10)
    D = np.array([1e-9, 1.0, 1e7])  # columns of wildly different size: covariance scales as D⁻¹ Σ D⁻¹
    scaled = least_squares_fit(P * D, y)
    np.testing.assert_allclose(scaled.covariance, fit.covariance / np.outer(D, D), rtol=1e-9)
    np.testing.assert_allclose(jacobian_covariance(P, y - P @ fit.theta), fit.covariance, rtol=1e-12)


def test_jacobian_covariance_names_the_dependent_column():
    x = np.arange(20.0)
    with pytest.raises(ValueError, match="rank-deficient Jacobian .*dependent b"):
        jacobian_covariance(np.column_stack([x, 3 * x]), np.ones(20), ["a", "b"])


def test_delta_method_of_a_linear_map_is_exact():
    C = np.array([[2.0, 0.3], [0.3, 1.0]])
    A = np.array([[1.0, 1.0], [2.0, -1.0]])
    np.testing.assert_allclose(delta_method(A, C), A @ C @ A.T)


def _arx_record(seed: int, n: int = 400, sigma: float = 0.2) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    e = sigma * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = ARX_THETA[0] * y[k - 1] + ARX_THETA[1] * u[k - 1] + ARX_THETA[2] * u[k - 2] * y[k - 1] + e[k]
    return {"y": y, "x1": u}


def test_standard_errors_match_the_spread_over_200_seeds():
    """Linear in the parameters, white equation error: std of θ̂ over 200 records vs the mean reported s.e."""
    est, se = [], []
    for seed in range(200):
        model, _ = fit_narx(ARX, _arx_record(seed), "y", ["x1"], estimator="ls")
        est.append(model.theta)
        se.append(model.standard_errors)
    spread = np.std(est, axis=0, ddof=1)
    reported = np.mean(se, axis=0)
    assert np.all(np.abs(reported / spread - 1) < 0.15), (reported, spread)
    np.testing.assert_allclose(np.mean(est, axis=0), ARX_THETA, atol=3 * spread.max())


def test_els_covariance_is_the_final_joint_iteration():
    sig = _arx_record(3)
    model, res = fit_narx(ARX, sig, "y", ["x1"], estimator="els", n_noise_terms=2)
    assert res.covariance.shape == (3 + len(res.noise_terms),) * 2
    np.testing.assert_allclose(model.covariance, res.covariance[:3, :3])
    restored = PolynomialNARX.from_dict(model.to_dict())
    np.testing.assert_array_equal(restored.covariance, model.covariance)


def _output_error_record(seed: int, n: int = 300, sigma: float = 0.05) -> Dataset:
    """x(k) = 0.7 x(k-1) + 0.5 u(k-1), measured y = x + w (output error: white noise on the output)."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    x = np.zeros(n)
    for k in range(1, n):
        x[k] = 0.7 * x[k - 1] + 0.5 * u[k - 1]
    y = x + sigma * rng.standard_normal(n)
    return Dataset("oe", np.arange(n, dtype=float), {"x1": u}, y, "y")


def test_gauss_newton_standard_errors_match_the_spread_of_simulation_error_fits():
    start = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.6, 0.45])
    est, se = [], []
    for seed in range(200):
        ds = _output_error_record(seed)
        res = refine_simulation(start, ds.input_matrix, ds.output)
        est.append(res.model.theta)
        se.append(standard_errors(simulation_error_covariance(res.model, ds.input_matrix, ds.output)))
    spread = np.std(est, axis=0, ddof=1)
    reported = np.mean(se, axis=0)
    assert np.all(np.abs(reported / spread - 1) < 0.15), (reported, spread)
