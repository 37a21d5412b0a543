"""The reduced least-squares problem of refinement's LM solve (workbench.narx.reduction): the same normal
equations, gradient and residual norm as the tall problem, the same factor as Householder QR, and the same
refinement as the full problem within rounding."""

import numpy as np
import pytest

from workbench.narx import refine as refine_module
from workbench.narx.model import PolynomialNARX
from workbench.narx.reduction import _householder, augmented_factor, reduced_problem


def _tall(seed: int, m: int = 9000, n: int = 12, spread: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """A tall Jacobian with correlated, differently scaled columns (scaled condition ~10^spread) and residuals."""
    rng = np.random.default_rng(seed)
    base = rng.standard_normal((m, n))
    J = base @ np.triu(rng.standard_normal((n, n))) * np.logspace(0, -spread, n)
    return np.ascontiguousarray(J), rng.standard_normal(m) + J @ rng.standard_normal(n)


@pytest.mark.parametrize("seed", [0, 1])
def test_reduced_problem_keeps_normal_equations_gradient_and_norm(seed):
    J, r = _tall(seed)
    J_red, r_red = reduced_problem(J, r)
    n = J.shape[1]
    assert J_red.shape == (n + 1, n) and r_red.shape == (n + 1,) and np.all(J_red[n] == 0.0)
    G = J.T @ J
    np.testing.assert_allclose(J_red.T @ J_red, G, rtol=0, atol=1e-13 * np.max(np.abs(G)))
    np.testing.assert_allclose(J_red.T @ r_red, J.T @ r, rtol=0, atol=1e-12 * np.max(np.abs(J.T @ r)))
    assert np.linalg.norm(r_red) == pytest.approx(np.linalg.norm(r), rel=1e-14)
    # the least-squares solution of the tall problem, from the reduced one, within its conditioning
    x = np.linalg.lstsq(J, r, rcond=None)[0]
    tol = 100 * np.finfo(float).eps * np.linalg.cond(J) * np.max(np.abs(x))
    np.testing.assert_allclose(np.linalg.lstsq(J_red, r_red, rcond=None)[0], x, rtol=0, atol=tol)


def test_cholesky_qr2_equals_householder_and_zero_rows_add_nothing():
    J, r = _tall(2)
    R_h = _householder(J, r)
    R = augmented_factor(J, r)
    np.testing.assert_allclose(R, R_h, rtol=0, atol=1e-13 * np.max(np.abs(R_h)))
    padded_J = np.zeros((J.shape[0] + 500, J.shape[1]))
    padded_r = np.zeros(J.shape[0] + 500)
    padded_J[250:-250], padded_r[250:-250] = J, r
    np.testing.assert_allclose(augmented_factor(padded_J, padded_r), R, rtol=0, atol=1e-13 * np.max(np.abs(R)))


def test_ill_conditioned_and_rank_deficient_columns_fall_back_to_householder():
    J, r = _tall(3)
    J[:, 5] = J[:, 4] + 1e-9 * np.random.default_rng(6).standard_normal(J.shape[0])  # scaled condition ~1e9
    R = augmented_factor(J, r)
    np.testing.assert_array_equal(R, _householder(J, r))  # the fallback, not CholeskyQR2
    A = np.column_stack([J, r])
    G = A.T @ A  # a backward-stable factor: RᵀR = AᵀA to rounding of ‖A‖²
    np.testing.assert_allclose(R.T @ R, G, rtol=0, atol=1e-13 * np.max(np.abs(G)))
    J[:, 3] = 0.0  # a parameter without sensitivity: singular Gram matrix
    J_red, r_red = reduced_problem(J, r)
    assert np.all(np.isfinite(J_red)) and np.all(J_red[:, 3] == 0.0)
    assert np.linalg.norm(r_red) == pytest.approx(np.linalg.norm(r), rel=1e-13)


@pytest.mark.parametrize("ridge", [0.0, 1e-3])
def test_refinement_on_the_reduced_problem_equals_the_full_one(monkeypatch, ridge):
    """The LM refinement with the multi-step objective reaches the same parameters, evaluations and history
    on the reduced problem as on the tall one (the reference path, REDUCED_LM off), within rounding."""
    rng = np.random.default_rng(5)
    n = 1200
    U = rng.uniform(-1, 1, (n, 1))
    truth = PolynomialNARX(
        "y",
        ["x1"],
        ["y(k-1)", "y(k-2)", "x1(k-1)", "y(k-1)^2*x1(k-1)", "y(k-2)*sign_dy(k-1)"],
        [1.2, -0.5, 0.4, -0.3, 0.02],
    )
    y = truth.simulate(U, [0.0, 0.0, 0.0]).y + 0.02 * rng.standard_normal(n)
    start = PolynomialNARX("y", ["x1"], truth.terms, np.asarray(truth.theta) * [1.05, 0.9, 1.1, 0.8, 1.3])
    monkeypatch.setattr(refine_module, "REDUCED_MIN_WORK", 0)  # the reduced problem whatever the size
    fast = refine_module.refine_simulation(start, U, y, shooting=60, max_nfev=30, ridge=ridge)
    monkeypatch.setattr(refine_module, "REDUCED_LM", False)
    full = refine_module.refine_simulation(start, U, y, shooting=60, max_nfev=30, ridge=ridge)
    assert fast.improved and (fast.nfev, fast.njev) == (full.nfev, full.njev)
    np.testing.assert_allclose(fast.model.theta, full.model.theta, rtol=1e-9)
    np.testing.assert_allclose(fast.history, full.history, rtol=1e-9)
    assert fast.free_run_rrse_after == pytest.approx(full.free_run_rrse_after, rel=1e-9)
