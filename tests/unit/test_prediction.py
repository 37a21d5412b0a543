"""k-step-ahead prediction (docs/design.md, "Model validation: k-step-ahead prediction"): the vectorised
recursion over all start points against N separate free runs, and its two ends (one-step, free run)."""

import numpy as np
import pytest

from workbench.narx import PolynomialNARX
from workbench.narx.prediction import check_steps, k_step_ahead

TERMS = ["y(k-1)", "y(k-2)", "x1(k-1)", "y(k-1)*x2(k-2)", "1", "x1(k-3)^2*y(k-2)", "y(k-1)^3", "x2(k)"]
THETA = [0.5, -0.2, 1.0, 0.3, 0.1, -0.05, -0.02, 0.4]


@pytest.fixture(scope="module")
def record():
    m = PolynomialNARX("y", ["x1", "x2"], TERMS, THETA)
    rng = np.random.default_rng(0)
    U = 0.5 * rng.standard_normal((240, 2))
    y = m.simulate(U, [0.0, 0.0, 0.0]).y + 0.05 * rng.standard_normal(240)
    return m, U, y


def reference(m: PolynomialNARX, U: np.ndarray, y: np.ndarray, k: int) -> np.ndarray:
    """One free run per start point s = t - k + 1 from the measured y(s-L..s-1), read at t."""
    L, N = m.max_lag, len(y)
    out = y.copy()
    for t in range(L, N):
        s = max(L, t - k + 1)
        run = m.simulate(U[s - L : t + 1], y[s - L : s]).y
        out[t] = run[-1]
    return out


@pytest.mark.parametrize("k", [2, 3, 5, 20, 100])
def test_k_step_equals_one_free_run_per_start_point(record, k):
    m, U, y = record
    np.testing.assert_allclose(m.predict(U, y, steps=k), reference(m, U, y, k), rtol=1e-12, atol=1e-12)


def test_horizons_from_one_recursion_equal_the_free_runs_per_start_point(record):
    m, U, y = record
    ks = (2, 3, 5, 20, 100)
    got = m.predict_horizons(U, y, ks)
    assert sorted(got) == list(ks)
    for k in ks:
        np.testing.assert_allclose(got[k], reference(m, U, y, k), rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError, match="horizon 500 exceeds"):
        m.predict_horizons(U, y, (2, 500))
    with pytest.raises(ValueError, match="positive integers"):
        m.predict_horizons(U, y, (0, 2))


def test_rbf_horizons_equal_one_horizon_at_a_time():
    from workbench.data import Dataset
    from workbench.pipelines import RBFPipeline
    from workbench.rbf.parts import FreeRun, Network, OneStep

    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 400)
    y = np.zeros(400)
    for t in range(2, 400):
        y[t] = 0.6 * y[t - 1] - 0.1 * y[t - 2] + 0.8 * np.tanh(u[t - 1])
    ds = Dataset.from_arrays(u, y, dt=1.0, inputs=["u"])
    fitted = RBFPipeline(
        ylag=2, xlag=2, network=Network(n_centers=6), one_step=OneStep(epochs=3), free_run=FreeRun(epochs=0), seed=0
    ).fit(ds)
    got = fitted.predict_horizons(ds, (2, 7, 30))
    for k in (2, 7, 30):
        np.testing.assert_allclose(got[k], fitted.predict(ds, steps=k), rtol=1e-6, atol=1e-9)
    # and k steps ahead is k - 1 network evaluations after the one-step map, from the measured outputs
    one = fitted.predict(ds, steps=1)
    assert not np.allclose(got[2], one)


def test_the_ends_are_one_step_and_free_run_exactly(record):
    m, U, y = record
    N, L = len(y), m.max_lag
    np.testing.assert_array_equal(m.predict(U, y, steps=1), m.predict_one_step(U, y))
    free = m.simulate(U, y[:L]).y
    for k in (N - L, N, 10 * N, None, float("inf")):
        np.testing.assert_array_equal(m.predict(U, y, steps=k), free)
    # the vectorised recursion itself agrees with both ends (not only the dispatch)
    step_one = k_step_ahead(_step(m, U), y, L, m.ylag, 1, 1e9)
    np.testing.assert_allclose(step_one, m.predict_one_step(U, y), rtol=1e-12, atol=1e-12)
    last = k_step_ahead(_step(m, U), y, L, m.ylag, N - L, 1e9)
    np.testing.assert_allclose(last, free, rtol=1e-11, atol=1e-12)


def _step(m, U):
    groups = [key for key, _ in m._y_groups()]
    coeffs = m._input_coefficients(U, m.max_lag)

    def step(j, lagged):
        v = np.zeros(U.shape[0] - m.max_lag - j)
        for key, c in zip(groups, coeffs):
            term = np.array(c[j:]) if isinstance(c, np.ndarray) else np.full(v.shape, c)
            for lag, p in key:
                term = term * lagged[lag - 1] ** p
            v += term
        return v

    return step


def test_which_horizon_is_best_depends_on_where_the_noise_enters(record):
    """Output error (noise on the measured output): the true model's free run errs by the noise alone and
    feeding noisy outputs back (one-step) is worse; equation error: the one-step predictor is the best."""
    m, U, y = record

    def rms(pred, ref):
        return np.sqrt(np.mean((pred - ref)[3:] ** 2))

    oe = [rms(m.predict(U, y, steps=k), y) for k in (1, 5, None)]
    assert oe[2] == pytest.approx(0.05, rel=0.15) and oe[0] > oe[2]
    rng = np.random.default_rng(1)
    ye = np.zeros(len(y))
    for t in range(3, len(y)):  # equation error: y(k) = F(y(k-1), ..., u) + e(k)
        ye[t] = m.predict_one_step(U[t - 3 : t + 1], np.r_[ye[t - 3 : t], 0.0])[-1] + 0.05 * rng.standard_normal()
    ee = [rms(m.predict(U, ye, steps=k), ye) for k in (1, 5, None)]
    assert ee[0] == pytest.approx(0.05, rel=0.15) and ee[0] < ee[1] <= ee[2] * 1.05


def test_bad_steps_are_refused_by_name():
    for bad in (0, -1, 2.5, "3", True):
        with pytest.raises(ValueError, match="steps must be a positive integer"):
            check_steps(bad, 100, 3)
    assert check_steps(97, 100, 3) is None and check_steps(96, 100, 3) == 96


def test_narmax_one_step_equals_the_sample_by_sample_recursion():
    """The noise part (vectorised factors, scalar recursion in e) against a per-sample evaluation."""
    from workbench.narx.regressors import regressor_matrix

    m = PolynomialNARX(
        "y",
        ["x1"],
        ["y(k-1)", "x1(k-1)", "y(k-2)"],
        [0.5, 1.0, 0.1],
        ["e(k-1)", "e(k-2)*x1(k-1)", "e(k-1)^2"],
        [0.6, -0.2, 0.1],
    )
    rng = np.random.default_rng(0)
    u, y = rng.standard_normal(400), 0.1 * np.cumsum(rng.standard_normal(400))
    expect = m.predict_one_step(u, y)
    e = np.zeros(400)
    sig = {"x1": u, "y": y, "e": e}
    for k in range(2, 400):
        row = regressor_matrix(m.noise_terms, {n: s[: k + 1] for n, s in sig.items()}, start=k, validate=False)
        expect[k] += float(row[0] @ m.noise_theta)
        e[k] = y[k] - expect[k]
    np.testing.assert_allclose(m.predict_one_step(u, y, with_noise=True), expect, rtol=1e-12, atol=1e-13)


def test_narmax_residuals_are_white_where_the_narx_part_is_not():
    """ELS on y(k) = 0.5 y(k-1) + u(k-1) + e(k) + 0.8 e(k-1): the full predictor's residuals pass φ_ξξ,
    the process part's (coloured by 0.8 e(k-1)) fail it."""
    from workbench.analysis.residuals import correlation_tests
    from workbench.narx import Term, fit_narx
    from workbench.systems.examples import narmax_coloured_noise

    ds = narmax_coloured_noise(2000, seed=4)
    sig = {"y": ds.output, "x1": ds.inputs["x1"]}
    m, _ = fit_narx([Term.parse("y(k-1)"), Term.parse("x1(k-1)")], sig, "y", ["x1"], n_noise_terms=2, max_iter=50)
    u, y = ds.inputs["x1"], ds.output
    full = (y - m.predict_one_step(u, y, with_noise=True))[1:]
    narx = (y - m.predict_one_step(u, y))[1:]
    xi_full = correlation_tests(full, {"x1": u[1:]}, 20)[0]
    xi_narx = correlation_tests(narx, {"x1": u[1:]}, 20)[0]
    assert xi_full.function == "xi_xi" and xi_full.passed and not xi_narx.passed
    assert xi_narx.values[20 + 1] > 0.3  # the MA(1) shows at lag 1
