"""Stability near the data (docs/design.md, "Stability as a verdict"): the k-step excursion flags a model that
is stable in free run but blows up from a perturbed measured start and passes a genuinely stable one; the lag
part's spectral radius equals the companion matrix's closed form."""

import numpy as np
import pytest

from workbench.narx import PolynomialNARX
from workbench.narx.stability import amplification, edge_amplification, excursion, k_step_profile, lag_part
from workbench.runs.settings import AnalysisSettings

H = 100


def _record(model: PolynomialNARX, n: int = 600, outlier: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """Inputs (n, 1) and the model's own free run, one measured sample replaced by ``outlier`` (a glitch)."""
    rng = np.random.default_rng(3)
    U = 0.3 * rng.uniform(-1, 1, (n, 1))
    y = model.simulate(U, [0.0]).y.copy()
    y[300] = outlier
    return U, y


def _profile(model: PolynomialNARX, U: np.ndarray, y: np.ndarray):
    pred = model.predict_horizons(U, y, range(2, H + 1), bound=1e6)
    pred[1] = model.predict_one_step(U, y)
    return k_step_profile(pred, y, model.max_lag, AnalysisSettings().kstep_excursion_limit)


def test_verdict_flags_a_model_stable_in_free_run_that_blows_up_from_a_measured_start():
    # y(k) = 0.5 y(k-1) + 0.3 y(k-1)^3 + u(k-1): equilibria 0 (stable) and ±sqrt(5/3) = ±1.29 (unstable);
    # its own free run stays near 0, but a start from the measured y = 2 runs away
    fragile = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-1)^3", "x1(k-1)"], [0.5, 0.3, 1.0])
    U, y = _record(fragile)
    assert not fragile.simulate(U, y[:1], bound=1e6).diverged
    assert np.max(np.abs(fragile.simulate(U, y[:1]).y)) < 1.0
    prof = _profile(fragile, U, y)
    assert not prof.bounded and prof.excursion == np.inf and prof.max_rrse == np.inf


def test_verdict_passes_a_genuinely_stable_model_from_the_same_start():
    stable = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-1)^3", "x1(k-1)"], [0.5, -0.05, 1.0])
    U, y = _record(stable)
    prof = _profile(stable, U, y)
    # the glitch itself sets the measured span; predictions started from it decay back: no excursion beyond it
    assert prof.bounded and prof.excursion <= 1.0 + 1e-12
    assert prof.horizon == H and prof.rrse.shape == (H,)
    assert 1 <= prof.worst_k <= H and prof.max_rrse == pytest.approx(np.max(prof.rrse))


def test_excursion_is_the_span_of_the_predictions_over_the_measured_span():
    y = np.array([0.0, -1.0, 1.0, 0.5])
    preds = {1: np.array([0.0, -1.0, 3.0, 0.0]), 2: np.array([0.0, -2.0, 0.0, 0.0])}
    assert excursion(preds, y, 1) == pytest.approx((3.0 - -2.0) / 2.0)
    assert excursion({1: np.array([0.0, np.nan, 0.0, 0.0])}, y, 1) == np.inf
    with pytest.raises(ValueError, match="every horizon"):
        k_step_profile({1: y, 3: y}, y, 1, 2.0)
    with pytest.raises(ValueError, match="limit"):
        k_step_profile({1: y}, y, 1, 0.5)


def test_lag_part_equals_the_companion_closed_form_and_is_reported_unstable():
    # lag part 1.2 y(k-1) + 0.5 y(k-2): roots of z^2 - 1.2 z - 0.5 = 0, (1.2 ± sqrt(1.44 + 2)) / 2;
    # held by -0.9 y(k-1) sign(v)^2: with sign(v) = ±1 the free run obeys z^2 - 0.3 z - 0.5 (stable)
    terms = ["y(k-1)", "y(k-2)", "y(k-1)*x3(k-1)^2", "x1(k-1)"]
    model = PolynomialNARX("y", ["x1", "x3"], terms, [1.2, 0.5, -0.9, 1.0])
    lag = lag_part(model.output, model.terms, model.theta)
    np.testing.assert_allclose(lag.coefficients, [1.2, 0.5])
    closed = np.array([(1.2 + np.sqrt(3.44)) / 2, (1.2 - np.sqrt(3.44)) / 2])
    np.testing.assert_allclose(np.sort(lag.eigenvalues.real), np.sort(closed), rtol=1e-12)
    assert lag.spectral_radius == pytest.approx((1.2 + np.sqrt(3.44)) / 2, rel=1e-12) and not lag.stable
    assert lag.to_dict()["sum"] == pytest.approx(1.7)
    rng = np.random.default_rng(0)
    U = np.column_stack([rng.uniform(-1, 1, 500), np.where(rng.uniform(size=500) < 0.5, -1.0, 1.0)])
    assert not model.simulate(U, [0.0, 0.0], bound=1e3).diverged


def test_lag_part_of_a_complex_pair_and_of_a_model_without_one():
    # y(k) = 1.0 y(k-1) - 0.8 y(k-3): companion eigenvalues = roots of z^3 - z^2 + 0.8
    model = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-3)", "y(k-2)*x1(k-1)", "x1(k-1)"], [1.0, -0.8, 0.3, 1.0])
    lag = lag_part(model.output, model.terms, model.theta)
    np.testing.assert_allclose(lag.coefficients, [1.0, 0.0, -0.8])
    roots = np.roots([1.0, -1.0, 0.0, 0.8])
    assert lag.spectral_radius == pytest.approx(np.max(np.abs(roots)), rel=1e-12)
    none = lag_part("y", PolynomialNARX("y", ["x1"], ["x1(k-1)"], [1.0]).terms, np.array([1.0]))
    assert none.coefficients.size == 0 and none.stable and none.spectral_radius == 0.0


def test_analysis_settings_refuse_a_bad_horizon_or_limit():
    with pytest.raises(ValueError, match="analysis.kstep_horizon"):
        AnalysisSettings(kstep_horizon=0)
    with pytest.raises(ValueError, match="analysis.kstep_excursion_limit"):
        AnalysisSettings(kstep_excursion_limit=0.5)


# -- amplification near the data's edge --------------------------------------------------------------------


def _edge_model(b: float) -> PolynomialNARX:
    """y(k) = 0.5 y(k-1) - b y(k-1)·|v(k-1)| + v(k-1): ∂y(k)/∂y(k-1) = 0.5 - b|v(k-1)|, the damper's F·|v| term."""
    return PolynomialNARX("y", ["v", "a"], ["y(k-1)", "y(k-1)*a(k-1)", "v(k-1)"], [0.5, -b, 1.0])


def _edge_inputs(v: float, n: int = 40) -> np.ndarray:
    """(n, 2): v alternating ±v (so |v| = v at every sample) and its absolute value a = |v|."""
    s = np.where(np.arange(n) % 2 == 0, v, -v)
    return np.column_stack([s, np.abs(s)])


def test_amplification_is_the_closed_form_growth_of_a_constant_multiplier():
    # at |v| = 1 the multiplier is 0.5 - 1.2 = -0.7 (contracting: a perturbation never exceeds its own size);
    # at |v| = 1.5 it is 0.5 - 1.8 = -1.3: after h + 1 steps |δy| = 1.3^(h+1), the largest at h = H - 1 (the
    # free run itself grows like 1.3^k over the 40 samples: bounded below 1e9)
    model = _edge_model(1.2)
    assert amplification(model, _edge_inputs(1.0), np.zeros(1), horizon=20) == pytest.approx(1.0)
    assert amplification(model, _edge_inputs(1.5), np.zeros(1), 20, 1e9) == pytest.approx(1.3**20, rel=1e-12)
    edge = edge_amplification(model, _edge_inputs(1.0), np.zeros(1), _edge_inputs(1.5), 20, 1e9)
    assert edge == pytest.approx(1.3**20, rel=1e-12)
    # a model without output lags cannot amplify; a run past the bound is inf
    assert amplification(PolynomialNARX("y", ["v"], ["v(k-1)"], [1.0]), _edge_inputs(1.0)[:, :1], np.zeros(1)) == 1.0
    assert amplification(model, _edge_inputs(3.0), np.zeros(1), horizon=20, bound=1e3) == np.inf


def test_amplification_equals_finite_differences_of_perturbed_predictions():
    # an independent check of the tangent-linear recursion on a second-order model with a cubic term: the
    # prediction from a start whose latest output is perturbed by ε, minus the unperturbed one, over ε
    model = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-2)", "y(k-1)^3", "x1(k-1)"], [1.2, -0.5, -0.2, 1.0])
    rng = np.random.default_rng(4)
    U = 0.5 * rng.uniform(-1, 1, (80, 1))
    H = 15
    base = model.simulate(U, [0.0, 0.0]).y
    eps, worst = 1e-7, 1.0
    for t0 in range(2, 80 - H):
        for d in (1, 2):  # perturb y(t0 - d)
            y0 = base[t0 - 2 : t0].copy()
            y0[2 - d] += eps
            pert = model.simulate(U[t0 - 2 :], y0).y[2 : 2 + H]
            worst = max(worst, float(np.max(np.abs(pert - base[t0 : t0 + H]))) / eps)
    assert amplification(model, U, base[:2], horizon=H) == pytest.approx(worst, rel=1e-5)
