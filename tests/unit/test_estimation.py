import logging

import numpy as np
import pytest
import scipy.linalg

from workbench.narx import Term, fit_narx, least_squares
from workbench.narx.estimation import column_scales
from workbench.narx.regressors import regressor_matrix
from workbench.systems.examples import narmax_coloured_noise

TERMS = [Term.parse("y(k-1)"), Term.parse("x1(k-1)")]


def test_els_removes_the_bias_of_ls_on_coloured_noise():
    ds = narmax_coloured_noise(3000, seed=0)
    sig = {"y": ds.output, "x1": ds.inputs["x1"]}
    ls, _ = fit_narx(TERMS, sig, "y", ["x1"], estimator="ls")
    els, res = fit_narx(TERMS, sig, "y", ["x1"], estimator="els", n_noise_terms=2, max_iter=50)
    # truth: a = 0.5 (y(k-1)), b = 1.0; noise 0.8 e(k-1)
    assert ls.theta[0] - 0.5 > 0.07  # LS bias: 0.598 on this record
    assert abs(els.theta[0] - 0.5) < 0.02  # ELS: 0.51
    assert res.noise_terms[0] == Term.parse("e(k-1)")
    assert res.noise_theta[0] == pytest.approx(0.8, abs=0.06)
    assert els.noise_terms and not ls.noise_terms
    # the noise part is dropped in simulation: simulate equals the process-only recursion
    sim = els.simulate(ds.input_matrix, ds.output[:1]).y
    y = np.zeros(len(ds))
    y[0] = ds.output[0]
    for k in range(1, len(ds)):
        y[k] = els.theta[0] * y[k - 1] + els.theta[1] * ds.inputs["x1"][k - 1]
    np.testing.assert_allclose(sim, y, rtol=1e-12, atol=1e-12)


def test_least_squares_rank_deficient_names_column():
    x = np.arange(10.0)
    with pytest.raises(ValueError, match=r"rank-deficient regressor matrix \(rank 1 of 2\): dependent b"):
        least_squares(np.column_stack([x, 2 * x]), x, terms=["a", "b"])  # equal after equilibration: a kept


def test_least_squares_exact():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((50, 3))
    th = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(least_squares(A, A @ th), th, rtol=1e-12)
    with pytest.raises(ValueError, match="too few samples"):
        least_squares(A[:2], (A @ th)[:2])


def _physical_narx(n: int, seed: int, noise: float = 0.0) -> dict[str, np.ndarray]:
    """y(k) = 1.6 y(k-1) - 0.8 y(k-2) + 2e-6 u(k-1) - 3e3 y(k-1)^3 + 1e-12 u(k-1)^3 + e(k) + 0.5 e(k-1),
    u ~ N(0, 50²) [N], e ~ N(0, noise²): y ≈ 1e-3 [m], so the columns y(k-1)^3 ≈ 1e-9 and
    u(k-1)^3 ≈ 1e5..1e6."""
    rng = np.random.default_rng(seed)
    u = 50.0 * rng.standard_normal(n)
    e = noise * rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = (
            1.6 * y[k - 1]
            - 0.8 * y[k - 2]
            + 2e-6 * u[k - 1]
            - 3e3 * y[k - 1] ** 3
            + 1e-12 * u[k - 1] ** 3
            + e[k]
            + 0.5 * e[k - 1]
        )
    return {"y": y, "u": u}


PHYS_TERMS = [Term.parse(t) for t in ["y(k-1)", "y(k-2)", "u(k-1)", "y(k-1)^3", "u(k-1)^3"]]
PHYS_THETA = np.array([1.6, -0.8, 2e-6, -3e3, 1e-12])


def test_least_squares_equilibrates_columns_spanning_1e_minus_9_to_1e6():
    sig = _physical_narx(4000, seed=1)
    P = regressor_matrix(PHYS_TERMS, sig, start=2)
    sizes = np.sqrt(np.mean(P**2, axis=0))
    assert sizes[3] < 1e-8 and sizes[4] > 1e5  # y^3 and u^3: 14 orders of magnitude apart
    # the unequilibrated pivoted QR sees |R_ii|/|R_00| far below rcond=1e-12: the old rank test failed
    R = scipy.linalg.qr(P, mode="r", pivoting=True)[0]
    assert np.abs(R[-1, -1]) / np.abs(R[0, 0]) < 1e-12
    theta = least_squares(P, sig["y"][2:], PHYS_TERMS)
    np.testing.assert_allclose(theta, PHYS_THETA, rtol=1e-7)
    # scaling a column by 2^k or 10^k rescales only its parameter
    P2 = P * np.array([1.0, 1.0, 1e3, 1.0, 1e-6])
    np.testing.assert_allclose(least_squares(P2, sig["y"][2:]) * np.array([1.0, 1.0, 1e3, 1.0, 1e-6]), theta, rtol=1e-9)


def test_fit_narx_on_unscaled_physical_data_ls_and_els():
    sig = _physical_narx(4000, seed=2)
    ls, res = fit_narx(PHYS_TERMS, sig, "y", ["u"], estimator="ls")
    np.testing.assert_allclose(ls.theta, PHYS_THETA, rtol=1e-7)
    assert res.converged and res.n_noise_terms_used == 0
    noisy = _physical_narx(4000, seed=2, noise=2e-6)
    els, res = fit_narx(PHYS_TERMS, noisy, "y", ["u"], estimator="els", n_noise_terms=2, noise_lag=2, max_iter=50)
    assert res.converged and res.n_noise_terms_used == 2 and "converged" in res.message
    assert res.noise_terms[0] == Term.parse("e(k-1)") and res.noise_theta[0] == pytest.approx(0.5, abs=0.05)
    np.testing.assert_allclose(els.theta[:3], PHYS_THETA[:3], rtol=0.01)


def test_els_reports_and_logs_non_convergence(caplog):
    ds = narmax_coloured_noise(2000, seed=1)
    sig = {"y": ds.output, "x1": ds.inputs["x1"]}
    with caplog.at_level(logging.WARNING, logger="workbench.narx.estimation"):
        _, res = fit_narx(TERMS, sig, "y", ["x1"], estimator="els", n_noise_terms=1, max_iter=1, tol=1e-12)
    assert not res.converged and res.iterations == 1
    assert "not converged after max_iter=1" in res.message
    assert any("not converged" in r.getMessage() for r in caplog.records)


def test_els_reports_fewer_noise_terms_than_requested(caplog):
    ds = narmax_coloured_noise(2000, seed=1)
    sig = {"y": ds.output, "x1": ds.inputs["x1"]}
    with caplog.at_level(logging.WARNING, logger="workbench.narx.estimation"):
        _, res = fit_narx(TERMS, sig, "y", ["x1"], estimator="els", n_noise_terms=6, noise_lag=2, max_iter=50)
    # noise_degree=1, noise_lag=2: only e(k-1), e(k-2) exist
    assert res.n_noise_terms_requested == 6 and res.n_noise_terms_used == 2 == len(res.noise_terms)
    assert res.converged and "2 of 6 requested noise terms used (2 distinct candidates" in res.message
    assert any("2 of 6 requested" in r.getMessage() for r in caplog.records)
    with pytest.raises(ValueError, match="n_noise_terms must be an integer >= 0"):
        fit_narx(TERMS, sig, "y", ["x1"], n_noise_terms=-1)


def test_column_scales_are_exact_powers_of_two_to_unit_norm():
    P = np.column_stack([np.full(16, 3e-9), np.linspace(-1e6, 2e6, 16), np.zeros(16)])
    e = column_scales(P)
    norms = np.linalg.norm(np.ldexp(P, -e), axis=0)
    assert np.all((norms[:2] >= 0.5) & (norms[:2] < 1.0)) and e[2] == 0
    np.testing.assert_array_equal(np.ldexp(np.ldexp(P, -e), e), P)  # exact round trip


def test_els_is_invariant_to_the_units_of_the_signals():
    """y in mm -> m and x in N -> cN: same noise terms, same iterations, parameters rescaled."""
    ds = narmax_coloured_noise(2000, seed=3)
    sig = {"y": ds.output, "x1": ds.inputs["x1"]}
    sy, sx = 1e-3, 1e2
    _, a = fit_narx(TERMS, sig, "y", ["x1"], n_noise_terms=2, max_iter=50)
    _, b = fit_narx(TERMS, {"y": sy * sig["y"], "x1": sx * sig["x1"]}, "y", ["x1"], n_noise_terms=2, max_iter=50)
    assert a.noise_terms == b.noise_terms and a.iterations == b.iterations and a.converged and b.converged
    np.testing.assert_allclose(b.theta, a.theta * np.array([1.0, sy / sx]), rtol=1e-9)
    np.testing.assert_allclose(b.noise_theta, a.noise_theta, rtol=1e-9)


def test_direct_feedthrough_structure_is_recovered_from_a_lag_zero_pool():
    """y(k) = 0.5 y(k-1) + 2 u(k) - 0.3 u(k) u(k-1): FROLS on the xlag=[[0, 1]] pool picks exactly
    these terms and least squares recovers the parameters."""
    from workbench.narx import candidate_terms, frols

    rng = np.random.default_rng(7)
    u = rng.uniform(-1, 1, 600)
    y = np.zeros(600)
    for k in range(1, 600):
        y[k] = 0.5 * y[k - 1] + 2.0 * u[k] - 0.3 * u[k] * u[k - 1]
    sig = {"y": y, "u": u}
    pool = candidate_terms("y", ["u"], 1, [[0, 1]], 2)
    P = regressor_matrix(pool, sig, start=1)
    sel = frols(P, y[1:], pool, n_terms=3)
    assert set(sel.terms) == {Term.parse(t) for t in ("y(k-1)", "u(k)", "u(k)*u(k-1)")}
    model, res = fit_narx(list(sel.terms), sig, "y", ["u"], estimator="ls")
    truth = {"y(k-1)": 0.5, "u(k)": 2.0, "u(k)*u(k-1)": -0.3}
    np.testing.assert_allclose(model.theta, [truth[str(t)] for t in model.terms], rtol=1e-10)
    np.testing.assert_allclose(model.simulate(u, y[:1]).y, y, rtol=1e-9, atol=1e-12)
