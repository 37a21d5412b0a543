"""Regressors of the output's own increments, sign(Δy) and |Δy| (docs/design.md, "Output-driven hysteresis"):
structure recovery, the free run against a hand-written recursion, the sensitivity Jacobian against finite
differences, equilibria per quasi-static branch against the closed form, persistence and printing."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.dataset import Dataset
from workbench.narx import Term, dedupe, frols, regressor_matrix
from workbench.narx.candidates import candidate_terms, output_function_terms
from workbench.narx.model import PolynomialNARX
from workbench.narx.output_functions import derived_signal, reach
from workbench.narx.sensitivity import free_run_sensitivity
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.parts import ClusterSelection, Estimator, FROLSSelection, OutputFunctions, Refinement

TRUE_TERMS = ["y(k-1)", "y(k-2)", "x1(k-1)", "sign_dy(k-1)", "abs_dy(k-1)*y(k-1)"]
TRUE_THETA = [1.1, -0.3, 0.4, 0.05, -0.5]


def _drive(n: int, seed: int) -> np.ndarray:
    """A smooth random input (moving average of white noise), (n,)."""
    rng = np.random.default_rng(seed)
    w = rng.standard_normal(n + 20)
    return np.convolve(w, np.ones(20) / 20, mode="valid")[:n] * 3.0


def _hand_recursion(u: np.ndarray, y0: list[float]) -> np.ndarray:
    """TRUE_TERMS written out by hand from y(0), y(1), sign(0) = 0."""
    y = np.zeros(u.shape[0])
    y[:2] = y0
    for k in range(2, u.shape[0]):
        d1 = y[k - 1] - y[k - 2]
        s1 = 1.0 if d1 > 0 else (-1.0 if d1 < 0 else 0.0)
        y[k] = 1.1 * y[k - 1] - 0.3 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * s1 - 0.5 * abs(d1) * y[k - 1]
    return y


@pytest.fixture(scope="module")
def truth():
    return PolynomialNARX("y", ["x1"], TRUE_TERMS, TRUE_THETA)


def test_reach_and_max_lag_count_the_extra_sample():
    assert reach("sign_dy", 1) == 2 and reach("y", 1) == 1
    assert Term.parse("sign_dy(k-2)*x1(k-1)").max_lag == 3
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "abs_dy(k-1)"], [0.5, 0.1])
    assert (m.max_lag, m.ylag) == (2, 2)
    with pytest.raises(ValueError, match="current output"):
        PolynomialNARX("y", ["x1"], ["sign_dy(k)"], [0.1])
    with pytest.raises(ValueError, match="unknown signal"):
        PolynomialNARX("y", ["x1"], ["sign_dx1(k-1)"], [0.1])


def test_derived_signal_sign_of_zero_is_zero():
    b = np.array([0.0, 1.0, 1.0, 0.5])
    assert derived_signal("sign", b).tolist() == [0.0, 1.0, 0.0, -1.0]
    assert derived_signal("abs", b).tolist() == [0.0, 1.0, 0.0, 0.5]


def test_free_run_matches_a_hand_written_recursion(truth):
    u = _drive(3000, 1)
    y0 = [0.0, 0.01]
    ref = _hand_recursion(u, y0)
    sim = truth.simulate(u[:, None], y0)
    assert not sim.diverged
    np.testing.assert_allclose(sim.y, ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    batch, div = truth.simulate_batch(np.stack([u[:, None], u[:, None]]), np.array([y0, y0]))
    assert div.tolist() == [-1, -1]
    np.testing.assert_allclose(batch[0], ref, rtol=0, atol=1e-12 * np.max(np.abs(ref)))
    fr = free_run_sensitivity(truth, u[:, None], y0)
    np.testing.assert_array_equal(fr.y, sim.y)  # the same compiled recursion (docs/design.md)


def test_one_step_prediction_reads_the_measured_output(truth):
    u = _drive(500, 2)
    y = _hand_recursion(u, [0.0, 0.01]) + np.random.default_rng(3).normal(0, 1e-3, 500)
    yhat = truth.predict_one_step(u[:, None], y)
    k = np.arange(2, 500)
    d1 = y[k - 1] - y[k - 2]
    ref = 1.1 * y[k - 1] - 0.3 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * np.sign(d1) - 0.5 * np.abs(d1) * y[k - 1]
    np.testing.assert_allclose(yhat[2:], ref, rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(yhat[:2], y[:2])  # max_lag = 2: sign_dy(k-1) reads y(k-2)


def test_exact_structure_recovery_by_err(truth):
    u = _drive(3000, 4)
    y = truth.simulate(u[:, None], [0.0, 0.0]).y
    sig = {"y": y, "x1": u}
    pool = candidate_terms("y", ["x1"], 2, 2, 2) + output_function_terms(
        "y", ["x1"], 2, 2, ["sign_dy", "abs_dy"], lags=2, degree=2
    )
    P = regressor_matrix(pool, sig)
    rep = dedupe(pool, P)
    terms = [pool[i] for i in rep.kept]
    start = max(t.max_lag for t in pool)
    res = frols(P[:, list(rep.kept)], y[start:], terms, n_terms=5, criterion="aic")
    assert set(res.terms[:5]) == {Term.parse(t) for t in TRUE_TERMS}
    assert 1.0 - float(np.sum(res.err[:5])) < 1e-12  # the five terms explain the noise-free output
    fit = np.linalg.lstsq(regressor_matrix(list(res.terms[:5]), sig, start=start), y[start:], rcond=None)[0]
    true = dict(zip(map(Term.parse, TRUE_TERMS), TRUE_THETA))
    for t, v in zip(res.terms[:5], fit):
        assert v == pytest.approx(true[t], rel=1e-8)


def test_classical_pipeline_recovers_the_structure_with_the_pool_declared():
    u = _drive(2000, 5)
    truth = PolynomialNARX("y", ["x1"], TRUE_TERMS, TRUE_THETA)
    y = truth.simulate(u[:, None], [0.0, 0.0]).y + np.random.default_rng(6).normal(0, 1e-6, 2000)
    ds = Dataset("synthetic", np.arange(2000.0), {"u": u}, y, "y")
    pipe = ClassicalPipeline(
        ylag=2,
        xlag=2,
        degree=2,
        selection=FROLSSelection(n_terms=8, criterion="bic"),
        estimator=Estimator(method="ls"),
        output_functions=OutputFunctions(["sign_dy", "abs_dy"], lags=2, degree=2),
    )
    fitted = pipe.fit(ds)
    assert set(fitted.model.terms) == {Term.parse(t) for t in TRUE_TERMS}
    est = dict(zip(fitted.model.terms, fitted.model.theta))
    for t, v in zip(TRUE_TERMS, TRUE_THETA):
        assert est[Term.parse(t)] == pytest.approx(v, rel=1e-3)
    back = type(fitted).from_dict(fitted.to_dict())
    np.testing.assert_array_equal(back.simulate(ds).y, fitted.simulate(ds).y)


def test_unknown_output_function_is_named():
    with pytest.raises(ValueError, match="functions: unknown output function 'sign_y'.*allowed"):
        OutputFunctions(["sign_y"])
    with pytest.raises(ValueError, match="lags"):
        OutputFunctions(["sign_dy"], lags=0)
    assert OutputFunctions(["abs_dy"], lags=2).lag_list == [1, 2]


def test_cluster_pipeline_keeps_the_sign_cluster_as_genuine(truth):
    u = _drive(3000, 7)
    y = truth.simulate(u[:, None], [0.0, 0.0]).y + np.random.default_rng(8).normal(0, 1e-5, 3000)
    ds = Dataset("synthetic", np.arange(3000.0), {"u": u}, y, "y")
    pipe = ClusterPipeline(
        ylag=2,
        xlag=2,
        degree=2,
        selection=ClusterSelection(n_order=10, lags="all"),
        estimator=Estimator(method="ls"),
        refinement=Refinement(),
        output_functions=OutputFunctions(["sign_dy", "abs_dy"], lags=2),
    )
    fitted = pipe.fit(ds)
    genuine = {str(c) for c in fitted.steps.evolution.genuine}
    assert {"sign_dy", "y*abs_dy"} <= genuine


def test_sensitivity_jacobian_matches_finite_differences_away_from_sign_changes(truth):
    u = _drive(800, 9)
    y0 = [0.0, 0.01]
    fr = free_run_sensitivity(truth, u[:, None], y0)
    theta = np.array(TRUE_THETA)
    h = 1e-7
    for j in range(theta.size):
        hi, lo = theta.copy(), theta.copy()
        hi[j] += h
        lo[j] -= h
        y_hi = PolynomialNARX("y", ["x1"], TRUE_TERMS, hi).simulate(u[:, None], y0).y
        y_lo = PolynomialNARX("y", ["x1"], TRUE_TERMS, lo).simulate(u[:, None], y0).y
        assert np.array_equal(np.sign(np.diff(y_hi)), np.sign(np.diff(y_lo)))  # no sign change in between
        fd = (y_hi - y_lo) / (2 * h)
        scale = np.max(np.abs(fr.S[:, j]))
        assert scale > 0
        np.testing.assert_allclose(fr.S[:, j], fd, rtol=0, atol=1e-6 * scale)


def test_equilibria_per_branch_match_the_closed_form():
    # y(k) = a y(k-1) + b u(k-1) + c sign(Δy(k-1)) + d y(k-1) sign(Δy(k-1)) + g |Δy(k-1)| y(k-1):
    # ȳ± = (b ū ± c) / (1 - a ∓ d); |Δy| vanishes from ȳ but enters the Jacobian along the branch
    a, b, c, d, g = 0.6, 0.5, 0.2, 0.1, -0.4
    m = PolynomialNARX(
        "y",
        ["x1"],
        ["y(k-1)", "x1(k-1)", "sign_dy(k-1)", "y(k-1)*sign_dy(k-1)", "abs_dy(k-1)*y(k-1)"],
        [a, b, c, d, g],
    )
    for u_bar in (-1.0, 0.0, 0.7):
        for s in (1.0, -1.0):
            (eq,) = m.equilibria([u_bar], direction=s)
            y_bar = (b * u_bar + s * c) / (1 - a - s * d)
            assert eq.y == pytest.approx(y_bar, rel=1e-12, abs=1e-12)
            # companion matrix of (y(k-1), y(k-2)): first row (a + d s + g ȳ s, -g ȳ s)
            first = np.array([a + d * s + g * y_bar * s, -g * y_bar * s])
            ref = np.linalg.eigvals(np.array([first, [1.0, 0.0]]))
            np.testing.assert_allclose(np.sort_complex(eq.eigenvalues), np.sort_complex(ref), atol=1e-12)
            assert eq.stable == bool(np.all(np.abs(ref) < 1))
        (rest,) = m.equilibria([u_bar], direction=0.0)  # at rest sign(0) = 0
        assert rest.y == pytest.approx(b * u_bar / (1 - a), abs=1e-12)
    with pytest.raises(ValueError, match="direction"):
        m.equilibria([0.0], direction=0.5)


def test_save_load_and_printing_keep_the_derived_factors(truth):
    back = PolynomialNARX.from_dict(truth.to_dict())
    assert back.terms == truth.terms
    np.testing.assert_array_equal(back.theta, truth.theta)
    assert "sign_dy(k-1)" in truth.equation()
    tex = truth.equation(latex=True)
    assert r"\operatorname{sign}(\Delta y_{k-1})" in tex and r"|\Delta y_{k-1}|" in tex


# -- the damper with the new pools off: bit-identical to the tree before them ---------------------------------
#: the pools-off fits of the damper's default data (900 samples, 500 for identification, seed 0): terms exactly,
#: θ (model units) to 12 significant digits and the free-run RRSE on the "random" set, recorded on one machine.
#: Compared within a tolerance, never bit for bit: BLAS and numba kernels differ by CPU in the last bits
#: (docs/reliability.md, "Tests that hold on any CPU"); the bit-for-bit check compares two paths of this process.
DAMPER_REFERENCE = {
    "classical": {
        "terms": [
            "y(k-1)",
            "x1(k-1)*x3(k-1)",
            "x2(k-1)*x3(k-1)*x3(k-3)",
            "x2(k-3)*x3(k-1)*x3(k-3)",
            "y(k-2)",
            "x1(k-3)*x3(k-1)",
            "x2(k-1)^2*x3(k-3)",
            "x1(k-3)*x2(k-1)",
            "y(k-1)*x2(k-1)*x3(k-1)",
            "x2(k-1)^2*x2(k-2)",
            "y(k-2)*x2(k-1)^2",
            "y(k-1)*x3(k-1)*x3(k-3)",
            "y(k-1)*x2(k-3)^2",
            "y(k-3)*x2(k-1)*x2(k-2)",
            "y(k-3)",
            "x2(k-1)*x3(k-2)*x3(k-3)",
            "y(k-3)^2*x3(k-2)",
            "y(k-1)*y(k-3)*x3(k-2)",
            "y(k-1)*x2(k-2)*x3(k-3)",
            "y(k-2)*x2(k-3)*x3(k-2)",
            "y(k-2)*x2(k-1)*x2(k-3)",
            "x2(k-3)^3",
            "y(k-3)*x1(k-3)",
            "y(k-3)*x1(k-2)",
            "x1(k-1)^3",
            "y(k-3)^3",
            "y(k-1)*y(k-3)^2",
            "x2(k-3)^2",
            "y(k-1)*x2(k-1)",
            "y(k-2)*x2(k-1)",
            "x3(k-2)",
            "x1(k-1)^2*x1(k-3)",
            "y(k-1)*x2(k-1)*x2(k-3)",
        ],
        "theta": [
            0.467033846282,
            -0.148494898553,
            1.65099421335,
            -0.510136496186,
            0.289059395991,
            0.138653663367,
            0.0604459410018,
            2.06108745973,
            -5.92737971951,
            0.853946294532,
            -5.29112071326,
            0.103555692803,
            -4.45987530349,
            -0.425053103576,
            0.119027655473,
            -0.803179831372,
            -0.38392731885,
            0.490799220304,
            5.06807891671,
            -1.63211393392,
            6.59270204416,
            -0.666689114652,
            -2.62841525071,
            2.49449791699,
            -0.448791237369,
            0.322350572549,
            -0.301129447397,
            -0.143370681428,
            0.272103641051,
            -0.165865123264,
            -0.015154499884,
            0.424784805056,
            4.04115545106,
        ],
        "rrse": 0.09269980610952619,
    },
    "cluster": {
        "terms": [
            "y(k-1)",
            "x1(k-1)*x2(k-1)",
            "y(k-1)*x2(k-1)*x3(k-1)",
            "x2(k-1)",
            "x2(k-1)^3",
            "x2(k-1)^2",
            "y(k-1)*x2(k-1)",
        ],
        "theta": [
            0.885877013284,
            1.81606028875,
            -1.75642473667,
            0.237928335335,
            0.323726726606,
            -0.109609546179,
            0.0651846589155,
        ],
        "rrse": 0.06341753714464934,
    },
}


def _rrse(y: np.ndarray, ref: np.ndarray) -> float:
    return float(np.sqrt(np.sum((y - ref) ** 2) / np.sum((ref - ref.mean()) ** 2)))


def test_damper_results_with_the_pools_off_match_the_reference():
    """The paper's pipelines with no output-derived candidates select the recorded terms, and θ and the free-run
    RRSE agree with the recorded values to 1e-8 and 1e-6 (relative): a change of selection or estimation fails,
    the last-bit differences of another CPU's kernels do not."""
    from workbench.data import MRDamperData

    b = MRDamperData(n_samples=900, n_identification=500, validation=["random"]).build(0)
    ds = b.validation["random"]
    # the reference was recorded with the size chosen by the criterion, the free-run refinement objective and no
    # edge test in the refinement's safeguard (issue 31 made the held-out choice, the multi-step objective and
    # the edge test the defaults): this test holds the pools-off selection and estimation to it, so it keeps
    # those settings
    criterion = {"selection__choice": "criterion", "refinement__shooting": 0, "refinement__edge_limit": 0.0}
    for pipe in (ClassicalPipeline().set_params(**criterion), ClusterPipeline().set_params(**criterion)):
        f = pipe.fit(b.identification)
        ref = DAMPER_REFERENCE[pipe.name]
        assert [str(t) for t in f.model.terms] == ref["terms"], pipe.name
        np.testing.assert_allclose(np.asarray(f.model.theta), ref["theta"], rtol=1e-8, atol=1e-12, err_msg=pipe.name)
        assert _rrse(f.simulate(ds).y, ds.output) == pytest.approx(ref["rrse"], rel=1e-6), pipe.name


def test_an_output_functions_part_without_functions_is_bit_identical_to_the_default():
    """Two paths in one process: the default pipeline and one given an explicit output-functions part with no
    functions (other lags and degree) select the same terms with the same θ and free run, bit for bit."""
    from workbench.data import MRDamperData

    b = MRDamperData(n_samples=900, n_identification=500, validation=["random"]).build(0)
    ds = b.validation["random"]
    default = ClassicalPipeline().fit(b.identification)
    off = ClassicalPipeline(output_functions=OutputFunctions(functions=[], lags=2, degree=3)).fit(b.identification)
    assert [str(t) for t in off.model.terms] == [str(t) for t in default.model.terms]
    np.testing.assert_array_equal(np.asarray(off.model.theta), np.asarray(default.model.theta))
    np.testing.assert_array_equal(off.simulate(ds).y, default.simulate(ds).y)


# -- Property 3.1 with an output-driven ϕ ----------------------------------------------------------------


def _sine(w: float) -> np.ndarray:
    return np.sin(w * np.arange(int(3 * 2 * np.pi / w)))[:, None]


def test_output_driven_loop_converges_to_its_bounding_structure():
    # y(k) = a y(k-1) + b u(k-1) + c sign(Δy(k-1)) + g |Δy(k-1)|: H = two lines ȳ± = (b ū ± c)/(1 - a)
    from workbench.analysis.hysteresis import output_bounding_structure, output_rih_check

    a, b, c, g = 0.8, 0.2, 0.05, 0.3
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)", "sign_dy(k-1)", "abs_dy(k-1)"], [a, b, c, g])
    grid = np.linspace(-1, 1, 9)
    H = output_bounding_structure(m, {"x1": grid})
    np.testing.assert_allclose(H.branches["loading"].y[:, 0], (b * grid + c) / (1 - a), atol=1e-12)
    np.testing.assert_allclose(H.branches["unloading"].y[:, 0], (b * grid - c) / (1 - a), atol=1e-12)
    assert H.phi_input == "sign_dy"
    r = output_rih_check(m, [0.03, 0.01, 0.003], _sine, x="x1")
    assert r.converges and r.distances[-1] < 0.02
    # the enclosed area tends to H's: branches 2c/(1-a) apart over ū in [-1, 1]
    assert r.areas[-1] == pytest.approx(2 * 2 * c / (1 - a), rel=0.1)


def test_an_overshooting_approach_breaks_the_branch_consistency():
    # g < 0 accelerates a descent: ŷ overshoots the unloading branch, sign(Δŷ) flips, and the free run chatters
    # between the branches instead of following them (a stable equilibrium is not enough, docs/design.md)
    from workbench.analysis.hysteresis import output_rih_check

    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)", "sign_dy(k-1)", "abs_dy(k-1)"], [0.8, 0.2, 0.05, -0.5])
    assert all(e.stable for s in (1.0, -1.0) for e in m.equilibria([0.3], direction=s))
    r = output_rih_check(m, [0.01, 0.003], _sine, x="x1")
    assert not r.converges and r.distances[-1] > 0.05
    y = m.simulate(_sine(0.003), [0.0, 0.0]).y
    s = np.sign(np.diff(y))
    assert np.sum(s[1:] != s[:-1]) > 50  # 6 reversals of the input, far more of the output


def test_k_step_prediction_runs_the_derived_factors_from_its_own_outputs(truth):
    u = _drive(300, 11)
    y = _hand_recursion(u, [0.0, 0.01]) + np.random.default_rng(12).normal(0, 1e-3, 300)
    k, L = 3, truth.max_lag
    pred = truth.predict(u[:, None], y, steps=k)
    for t in (L + k - 1, 50, 123, 299):  # the free run started at t - k + 1 from the measured outputs before it
        s = t - k + 1
        ref = truth.simulate(u[s - L : t + 1, None], y[s - L : s]).y[-1]
        assert pred[t] == pytest.approx(ref, rel=1e-12, abs=1e-14)
