"""Free-run sensitivities (against simulate, a hand recursion and finite differences) and
simulation-error refinement (output-error bias, monotonicity, divergence guard, multiple shooting)."""

import logging

import numpy as np
import pytest

from workbench.narx.estimation import fit_narx
from workbench.narx.model import PolynomialNARX
from workbench.narx.refine import refine_simulation, segment_bounds
from workbench.narx.sensitivity import SensitivityKernel, free_run_sensitivity
from workbench.narx.terms import parse_terms

# lags up to 3 in y and inputs, powers up to 3, products of lagged outputs, a constant
RICH_TERMS = [
    "y(k-1)",
    "y(k-2)",
    "x1(k-1)",
    "x2(k-2)",
    "y(k-1)^2",
    "y(k-1)*y(k-2)*x1(k-1)",
    "1",
    "x1(k-3)^2",
    "y(k-3)*x2(k-1)",
    "y(k-2)^3",
]
RICH_THETA = [0.5, 0.2, 0.8, 0.1, -0.05, 0.1, 0.05, 0.2, -0.1, -0.02]


@pytest.fixture(scope="module")
def rich():
    rng = np.random.default_rng(0)
    n = 1500
    U = np.column_stack([rng.uniform(-1, 1, n), np.sign(rng.standard_normal(n))])
    return PolynomialNARX("y", ["x1", "x2"], RICH_TERMS, RICH_THETA), U, np.array([0.1, 0.0, -0.1])


def test_free_run_matches_simulate(rich):
    m, U, y0 = rich
    sim = m.simulate(U, y0)
    fr = free_run_sensitivity(m, U, y0)
    assert not sim.diverged and not fr.diverged
    np.testing.assert_allclose(fr.y, sim.y, rtol=0, atol=1e-12 * np.max(np.abs(sim.y)))
    assert np.all(fr.S[: m.max_lag] == 0.0)


def test_jacobian_against_finite_differences(rich):
    m, U, y0 = rich
    k = SensitivityKernel.from_model(m)
    X = k.input_parts(U)
    th = np.array(RICH_THETA)
    S = k.run(th, X, y0).S
    for j in range(th.size):
        h = 1e-6 * max(1.0, abs(th[j]))
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        fd = (k.run(tp, X, y0, jacobian=False).y - k.run(tm, X, y0, jacobian=False).y) / (2 * h)
        rel = np.max(np.abs(fd - S[:, j])) / np.max(np.abs(S[:, j]))
        assert rel <= 1e-6, (RICH_TERMS[j], rel)


def test_jacobian_against_hand_written_recursion():
    """y(k) = a y(k-1) + b u(k-1) + c y(k-2) u(k-1): s_a(k) = y(k-1) + (a) s_a(k-1) + (c u(k-1)) s_a(k-2), ..."""
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 300)
    a, b, c = 0.6, 0.7, -0.3
    m = PolynomialNARX("y", ["u"], ["y(k-1)", "u(k-1)", "y(k-2)*u(k-1)"], [a, b, c])
    y0 = [0.2, -0.1]
    fr = free_run_sensitivity(m, u[:, None], y0)
    y = np.zeros(300)
    y[:2] = y0
    s = np.zeros((300, 3))
    for k in range(2, 300):
        y[k] = a * y[k - 1] + b * u[k - 1] + c * y[k - 2] * u[k - 1]
        phi = np.array([y[k - 1], u[k - 1], y[k - 2] * u[k - 1]])
        s[k] = phi + a * s[k - 1] + c * u[k - 1] * s[k - 2]
    np.testing.assert_allclose(fr.y, y, rtol=1e-13, atol=1e-14)
    np.testing.assert_allclose(fr.S, s, rtol=1e-11, atol=1e-13)


def test_divergence_reported_like_simulate():
    u = np.ones((200, 1))
    m = PolynomialNARX("y", ["u"], ["y(k-1)", "u(k-1)"], [1.2, 1.0])
    sim = m.simulate(u, [0.0], bound=50.0)
    fr = free_run_sensitivity(m, u, [0.0], bound=50.0)
    assert fr.diverged and fr.diverged_at == sim.diverged_at and fr.S is None
    assert np.all(np.isnan(fr.y[fr.diverged_at :]))
    np.testing.assert_array_equal(fr.y[: fr.diverged_at], sim.y[: sim.diverged_at])


# -- refinement ------------------------------------------------------------------------------

OE_TERMS = ["y(k-1)", "y(k-2)", "x1(k-1)", "y(k-1)*x1(k-1)", "x1(k-2)^2"]
OE_THETA = np.array([0.6, -0.2, 0.8, -0.3, 0.2])


def _output_error_record(seed: int, n: int = 5000, noise: float = 0.2):
    """Noise-free simulation of the true NARX system, white noise added to the measured output only."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, n)
    yt = PolynomialNARX("y", ["x1"], OE_TERMS, OE_THETA).simulate(u[:, None], [0.0, 0.0]).y
    return u, yt + noise * np.std(yt) * rng.standard_normal(n)


@pytest.mark.parametrize("seed", range(5))
def test_output_error_noise_ls_biased_refinement_recovers_truth(seed):
    """Under output-error noise (std 20 % of the output's) LS on the true structure is biased (11-15 %
    max relative error on seeds 0-7); simulation-error refinement is consistent: max relative error
    <= 3 % (1.7-2.5 % on seeds 0-4, 3.1 % on seed 5 from its variance with N = 5000)."""
    u, y = _output_error_record(seed)
    ls, _ = fit_narx(parse_terms(OE_TERMS), {"y": y, "x1": u}, "y", ["x1"], estimator="ls")
    res = refine_simulation(ls, u[:, None], y)
    ls_err = np.max(np.abs(ls.theta - OE_THETA) / np.abs(OE_THETA))
    ref_err = np.max(np.abs(res.model.theta - OE_THETA) / np.abs(OE_THETA))
    assert ls_err > 0.10
    assert ref_err <= 0.03
    assert res.success and res.improved and res.diverged_evaluations == 0
    assert res.free_run_rrse_after < res.free_run_rrse_before
    assert res.one_step_rrse_after >= res.one_step_rrse_before  # LS is the one-step optimum


def test_refinement_never_worse_than_start():
    u, y = _output_error_record(0, n=1500)
    rng = np.random.default_rng(3)
    for _ in range(6):
        start = PolynomialNARX("y", ["x1"], OE_TERMS, OE_THETA * (1 + 0.3 * rng.standard_normal(5)))
        for kw in ({}, {"max_nfev": 2}, {"segments": 3}):
            r = refine_simulation(start, u[:, None], y, **kw)
            if np.isfinite(r.free_run_rrse_before):
                assert r.free_run_rrse_after <= r.free_run_rrse_before
            assert np.isfinite(r.free_run_rrse_after) or r.start_diverged


CUBIC_TERMS = ["y(k-1)", "x1(k-1)", "y(k-1)^3"]


def _cubic_record():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, 1000)
    true = PolynomialNARX("y", ["x1"], CUBIC_TERMS, [0.9, 0.5, -0.02])
    return u, true.simulate(u[:, None], [0.0]).y + 0.05 * rng.standard_normal(1000)


def test_divergence_guard_near_unstable_start():
    """Start (0.9, 0.2, 0): bounded free run, but the first step's iterate diverges; the guard
    penalises it, the trust region shrinks and the fit converges to the truth (0.9, 0.5)."""
    u, y = _cubic_record()
    start = PolynomialNARX("y", ["x1"], CUBIC_TERMS, [0.9, 0.2, 0.0])
    r = refine_simulation(start, u[:, None], y)
    assert not r.start_diverged and r.diverged_evaluations >= 1
    assert "diverged iterate" in r.message
    assert np.isnan(r.history).sum() == r.diverged_evaluations  # penalised evaluations recorded as NaN
    assert np.isfinite(r.free_run_rrse_after) and r.free_run_rrse_after < r.free_run_rrse_before
    np.testing.assert_allclose(r.model.theta[:2], [0.9, 0.5], rtol=0.02)
    sim = r.model.simulate(u[:, None], y[:1], bound=100 * np.max(np.abs(y)))
    assert not sim.diverged


def test_diverging_start_kept_unless_multiple_shooting():
    """A start that diverges over the record is returned unchanged (success False); with 20
    segments restarting from measured outputs each run stays bounded and the fit recovers (0.9, 0.5)."""
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, 1000)
    y = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.9, 0.5]).simulate(u[:, None], [0.0]).y
    y = y + 0.05 * rng.standard_normal(1000)
    start = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [1.03, 0.5])
    plain = refine_simulation(start, u[:, None], y)
    assert plain.start_diverged and not plain.success and not plain.improved
    np.testing.assert_array_equal(plain.model.theta, start.theta)
    assert "diverges" in plain.message
    shot = refine_simulation(start, u[:, None], y, segments=20)
    assert shot.start_diverged and shot.success and shot.segments == 20
    assert np.isfinite(shot.free_run_rrse_after)
    np.testing.assert_allclose(shot.model.theta, [0.9, 0.5], rtol=0.02)


def test_noise_terms_are_dropped_and_summary_is_plain():
    u, y = _cubic_record()
    start = PolynomialNARX("y", ["x1"], CUBIC_TERMS, [0.88, 0.5, -0.02], ["e(k-1)"], [0.3])
    r = refine_simulation(start, u[:, None], y)
    assert r.model.noise_terms == () and r.start.noise_terms == ()
    d = r.summary()
    assert set(d) >= {
        "free_run_rrse_before",
        "free_run_rrse_after",
        "one_step_rrse_before",
        "one_step_rrse_after",
        "nfev",
        "refine_seconds",
        "success",
        "start_diverged",
    }
    assert all(isinstance(v, (bool, int, float, str)) for v in d.values())


def test_ridge_pulls_towards_the_start():
    u, y = _output_error_record(1, n=1500)
    start = PolynomialNARX("y", ["x1"], OE_TERMS, OE_THETA * 1.2)
    free = refine_simulation(start, u[:, None], y)
    tied = refine_simulation(start, u[:, None], y, ridge=1.0)
    assert np.linalg.norm(tied.model.theta - start.theta) < np.linalg.norm(free.model.theta - start.theta)
    assert free.free_run_rrse_after <= tied.free_run_rrse_after <= tied.free_run_rrse_before


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"method": "newton"}, "unknown method 'newton'"),
        ({"max_nfev": 0}, "max_nfev must be a positive integer"),
        ({"bound_factor": 0.5}, "bound_factor must be"),
        ({"ridge": -1.0}, "ridge must be"),
        ({"skip": 0}, "skip must be in"),
        ({"segments": 0}, "segments must be >= 1"),
        ({"segments": 400}, "fewer than"),
        ({"segments": [(0, 2000)]}, "outside the record"),
    ],
)
def test_bad_options_raise(kw, match):
    u, y = _cubic_record()
    start = PolynomialNARX("y", ["x1"], CUBIC_TERMS, [0.9, 0.5, -0.02])
    with pytest.raises(ValueError, match=match):
        refine_simulation(start, u[:, None], y, **kw)


def test_mismatched_output_raises():
    u, y = _cubic_record()
    start = PolynomialNARX("y", ["x1"], CUBIC_TERMS, [0.9, 0.5, -0.02])
    with pytest.raises(ValueError, match="mismatched lengths"):
        refine_simulation(start, u[:, None], y[:-1])


def test_segment_bounds():
    assert segment_bounds(10, None, 2) == [(0, 10)]
    assert segment_bounds(10, 2, 2) == [(0, 5), (5, 10)]
    assert segment_bounds(10, [(0, 4), (6, 10)], 2) == [(0, 4), (6, 10)]


def test_one_stress_mechanism():
    """Robustness beyond the identification range has one mechanism, the safeguard after the fit
    (narx.refine.safeguarded_refinement); the core refinement takes no stress records of its own."""
    import inspect

    assert "stress" not in inspect.signature(refine_simulation).parameters
    u, y = _cubic_record()
    start = PolynomialNARX("y", ["x1"], CUBIC_TERMS, [0.9, 0.2, 0.0])
    with pytest.raises(TypeError, match="stress"):
        refine_simulation(start, u[:, None], y, stress=[(3.0 * u[:, None], [0.0])])


def _per_segment_reference(obj, theta):
    """Residuals and Jacobian of multiple shooting, one kernel run per segment (the stitched path's reference)."""
    r, J = [], []
    for X, y0, a, b, off in obj.plan:
        fr = obj.kernel.run(theta, X, y0, bound=obj.bound, jacobian=True)
        r.append(fr.y[off:] - obj.y[a + off : b])
        J.append(fr.S[off:])
    return np.concatenate(r), np.vstack(J)


@pytest.mark.parametrize("segments", [3, 7, [(0, 400), (300, 900), (1000, 1500)]])
def test_stitched_segments_equal_one_run_per_segment_bit_for_bit(rich, segments):
    """The segments' Jacobian assembled once over the stitched record (restart rows at each later segment's
    initial conditions) equals the per-segment runs exactly, overlapping and gapped segments included."""
    from workbench.core.progress import Progress
    from workbench.narx.refine import _Objective

    m, U, y0 = rich
    y = m.simulate(U, y0).y + 0.01 * np.random.default_rng(3).standard_normal(U.shape[0])
    kernel = SensitivityKernel.from_model(m)
    segs = segment_bounds(U.shape[0], segments, kernel.max_lag + len(m.terms) + 1)
    obj = _Objective(kernel, U, y, kernel.max_lag, 1e3, segs, Progress("t", 1, logging.getLogger("t")))
    theta = np.asarray(m.theta) * 1.01
    r, J = obj._segments(theta)
    r_ref, J_ref = _per_segment_reference(obj, theta)
    assert r.shape == (obj.n_res,) and J.shape == (obj.n_res, len(m.terms)) and len(segs) > 1
    np.testing.assert_array_equal(r, r_ref)
    np.testing.assert_array_equal(J, J_ref)


# -- the multi-step objective (docs/design.md, "Stability as a verdict") -------------------------------------


def _shooting_objective(rich, length: int):
    from workbench.core.progress import Progress
    from workbench.narx.refine import _Objective, shooting_segments

    m, U, y0 = rich
    y = m.simulate(U, y0).y + 0.01 * np.random.default_rng(4).standard_normal(U.shape[0])
    kernel = SensitivityKernel.from_model(m)
    segs = shooting_segments(U.shape[0], length, kernel.max_lag + len(m.terms) + 1)
    obj = _Objective(kernel, U, y, kernel.max_lag, 1e3, segs, Progress("t", 1, logging.getLogger("t")))
    return m, obj, segs


def test_shooting_plan_is_the_record_and_overlapping_segments_from_measured_outputs(rich):
    m, obj, segs = _shooting_objective(rich, 100)
    assert segs[0] == (0, 1500) and segs[1:4] == [(0, 100), (25, 125), (50, 150)] and segs[-1] == (1400, 1500)
    # residuals: the whole free run from max_lag plus each segment's from its own initial conditions
    L = m.max_lag
    assert obj.n_res == (1500 - L) + (len(segs) - 1) * (100 - L)
    r, _ = obj._segments(np.asarray(m.theta))
    r_ref, _ = _per_segment_reference(obj, np.asarray(m.theta))
    np.testing.assert_array_equal(r, r_ref)


def test_multi_step_objective_gradient_equals_finite_differences(rich):
    """The Jacobian of the stitched multi-step residuals against central differences of the residuals."""
    m, obj, _ = _shooting_objective(rich, 60)
    th = np.asarray(m.theta) * 1.02
    _, J = obj._segments(th)
    for j in range(th.size):
        h = 1e-6 * max(1.0, abs(th[j]))
        tp, tm = th.copy(), th.copy()
        tp[j] += h
        tm[j] -= h
        fd = (obj._segments(tp)[0] - obj._segments(tm)[0]) / (2 * h)
        rel = np.max(np.abs(fd - J[:, j])) / np.max(np.abs(J[:, j]))
        assert rel <= 1e-6, (RICH_TERMS[j], rel)


def test_objective_is_half_the_squared_residuals_without_building_a_jacobian(rich, monkeypatch):
    """The judge of the candidates (``_Objective.objective``) runs the free runs only: the same value as half the
    squared residuals of the full evaluation, and no Jacobian built, with one segment or the shooting plan."""
    from workbench.narx.refine import _Objective

    m, obj, _ = _shooting_objective(rich, 100)
    th = np.asarray(m.theta) * 1.01
    single = _Objective(obj.kernel, obj.U, obj.y, obj.skip, obj.bound, [(0, obj.U.shape[0])], obj.progress)
    for o in (obj, single):
        r, _ = o._segments(th)
        calls: list = []
        monkeypatch.setattr(o.kernel, "jacobian", lambda *a, c=calls, **k: c.append("jacobian"))
        monkeypatch.setattr(
            o.kernel, "run", lambda *a, c=calls, f=o.kernel.run, **k: c.append(k["jacobian"]) or f(*a, **k)
        )
        assert o.objective(th) == pytest.approx(0.5 * float(r @ r), rel=1e-12)
        assert "jacobian" not in calls and True not in calls
        monkeypatch.undo()


def test_refinement_with_shooting_never_worse_on_its_objective_and_bad_lengths_named(rich):
    m, obj, _ = _shooting_objective(rich, 100)
    start = PolynomialNARX("y", ["x1", "x2"], RICH_TERMS, np.asarray(RICH_THETA) * 1.05)
    res = refine_simulation(start, obj.U, obj.y, shooting=100, max_nfev=20)
    assert res.shooting == 100 and res.segments == 1 + (1500 - 100) // 25 + 1
    assert obj.objective(np.asarray(res.model.theta)) <= obj.objective(np.asarray(start.theta))
    assert res.improved and res.free_run_rrse_after < res.free_run_rrse_before
    with pytest.raises(ValueError, match="shooting=5: a segment needs"):
        refine_simulation(start, obj.U, obj.y, shooting=5)
    with pytest.raises(ValueError, match="segments or shooting"):
        refine_simulation(start, obj.U, obj.y, shooting=100, segments=3)
