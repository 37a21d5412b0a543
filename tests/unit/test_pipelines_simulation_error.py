"""The simulation-error methods wired into the pipelines (issue 13): the sem pipeline, ``refine``,
cluster ``lags``, and the sign² ≡ 1 reduction of clusters."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.dataset import Dataset
from workbench.core.metrics import rrse
from workbench.data import MRDamperData
from workbench.narx import Term
from workbench.narx import refine as refinement
from workbench.narx.model import PolynomialNARX
from workbench.narx.refine import refine_simulation, safeguarded_refinement, stress_inputs, stress_peak
from workbench.narx.stability import edge_amplification
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.parts import ClusterSelection, Estimator, FROLSSelection, Refinement, SEMSelection
from workbench.pipelines.polynomial import multi_valued_channels
from workbench.pipelines.sem import SEMPipeline
from workbench.systems.examples import KNOWN_TERMS, known_structure_data


def _output_error_system(n: int = 1200, seed: int = 0, noise: float = 0.05) -> tuple[Dataset, dict[str, float]]:
    """y_true(k) = 0.7 y_true(k-1) + 0.5 u(k-1) - 0.2 y_true(k-1) u(k-1)²; measured y = y_true + white noise.

    Output-error noise makes least squares on lagged *measured* outputs biased (errors in variables);
    the simulation-error estimate is consistent.
    """
    rng = np.random.default_rng(seed)
    u = np.clip(rng.standard_normal(n), -2, 2)
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.7 * y[k - 1] + 0.5 * u[k - 1] - 0.2 * y[k - 1] * u[k - 1] ** 2
    meas = y + noise * np.std(y) / 0.05 * 0.05 * rng.standard_normal(n)
    truth = {"y(k-1)": 0.7, "x1(k-1)": 0.5, "y(k-1)*x1(k-1)^2": -0.2}
    return Dataset("oe", np.arange(n, dtype=float), {"u": u}, meas, output_name="y"), truth


def test_sem_pipeline_recovers_the_known_structure():
    ds = known_structure_data(1500, seed=0)
    f = SEMPipeline(ylag=1, xlag=1, degree=3, selection=SEMSelection(n_max=8, srr_tol=1e-3)).fit(ds)
    assert set(f.model.terms) == {Term.parse(t) for t in KNOWN_TERMS}
    hist = f.steps.sem.history
    assert [h.action for h in hist][0] == "start" and all(h.action in ("added", "pruned") for h in hist[1:])
    mses = [h.mse for h in hist if h.action == "added"]
    assert all(b < a for a, b in zip(mses, mses[1:]))  # every accepted addition lowers the simulation error


@pytest.mark.parametrize(
    "pipeline",
    [
        ClassicalPipeline(
            ylag=1, xlag=1, selection=FROLSSelection(n_terms=6), estimator=Estimator("ls", n_noise_terms=0)
        ),
        SEMPipeline(selection=SEMSelection(n_max=6, srr_tol=1e-3)),
    ],
    ids=["classical", "sem"],
)
def test_refinement_removes_the_output_error_bias(pipeline):
    ds, truth = _output_error_system(noise=0.3)
    base = pipeline.set_params(refinement__mode="none").fit(ds)
    refined = pipeline.set_params(refinement__mode="simulation").fit(ds)
    assert {str(t) for t in base.model.terms} >= set(truth)  # the structure is found in both
    coef = lambda f: dict(zip(map(str, f.model.terms), f.model.theta))
    err_ls = max(abs(coef(base)[t] - v) / abs(v) for t, v in truth.items())
    err_se = max(abs(coef(refined)[t] - v) / abs(v) for t, v in truth.items())
    assert err_ls > 0.08 and err_se < 0.5 * err_ls, (err_ls, err_se)
    rec = refined.steps.refinement
    assert rec is not None and rec.result.free_run_rrse_after <= rec.result.free_run_rrse_before
    assert base.steps.refinement is None


def test_refinement_is_never_worse_on_the_identification_record_and_reports_the_stability_domain():
    b = MRDamperData(n_samples=2000, validation=["random"]).build(1)
    f = ClusterPipeline(refinement=Refinement("simulation")).fit(b.identification)
    rec = f.steps.refinement
    y = b.identification.output
    before = rrse(y, rec.result.start.simulate(b.identification.input_matrix, y[:3]).y, f.max_lag)
    after = rrse(y, f.model.simulate(b.identification.input_matrix, y[:3]).y, f.max_lag)
    assert after <= before + 1e-12
    s = rec.summary()
    assert s["stability_points"] == rec.points.shape[0] > 0
    assert s["stability_domain_changed"] == bool(np.any(rec.stable_before != rec.stable_after))
    assert set(np.unique(rec.points[:, 2])) == {-1.0, 1.0}  # sign(v) at each of its values


def test_cluster_lags_all_expresses_second_order_dynamics():
    """y(k) = 1.2 y(k-1) - 0.5 y(k-2) + 0.3 u(k-2): the unit-delayed pool cannot hold y(k-2) or u(k-2)."""
    rng = np.random.default_rng(3)
    n = 1500
    u = rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 1.2 * y[k - 1] - 0.5 * y[k - 2] + 0.3 * u[k - 2] + 0.001 * rng.standard_normal()
    ds = Dataset("second_order", np.arange(n, dtype=float), {"u": u}, y, output_name="y")
    ls = Estimator("ls", n_noise_terms=0)
    unit = ClusterPipeline(ylag=2, xlag=2, degree=1, selection=ClusterSelection(n_order=6), estimator=ls).fit(ds)
    full = ClusterPipeline(ylag=2, xlag=2, degree=1, selection=ClusterSelection(n_order=6, lags="all"), estimator=ls)
    full = full.fit(ds)
    assert all(t.unit_delayed for t in unit.model.terms)
    assert {Term.parse("y(k-2)"), Term.parse("x1(k-2)")} <= set(full.model.terms)
    val = ds.slice(0, 600)
    assert rrse(val.output, full.simulate(val).y, 2) < 0.05 < rrse(val.output, unit.simulate(val).y, 2)
    with pytest.raises(ValueError, match=r"lags must be one of \['unit', 'all'\], got 'some'"):
        ClusterSelection(lags="some")


def test_sign_squared_clusters_merge_into_the_simplest_representative():
    b = MRDamperData(validation=["random"]).build(0)
    f = ClusterPipeline().fit(b.identification)
    red = f.steps.sign_reduction
    assert red is not None and red.pm1 == ("x3",)
    assert ["x2*x3^2", "x2"] in red.to_dict()["mapping"]
    for c in f.steps.evolution.clusters:  # no cluster with an even power of sign(v) is judged
        assert c.power_of("x3") in (0, 1)
    assert all(t.power_of("x3") <= 1 for t in f.model.terms)
    assert Term.parse("x2(k-1)") in f.model.terms  # was x2(k-1)*x3(k-1)^2 before the reduction


def test_bad_refine_settings_name_the_key():
    ds = known_structure_data(300)
    with pytest.raises(ValueError, match=r"mode must be one of \['none', 'simulation'\], got 'yes'"):
        Refinement(mode="yes")
    with pytest.raises(ValueError, match="ridge must be a finite number >= 0"):
        Refinement(mode="simulation", ridge=-1.0)
    with pytest.raises(ValueError, match="refinement__max_nfev must be an integer >= 1, got 0"):
        SEMPipeline().set_params(refinement__max_nfev=0)
    with pytest.raises(ValueError, match=r"classical: refinement must be a workbench.pipelines.parts.Refinement"):
        ClassicalPipeline(refinement="simulation").fit(ds)  # checked before anything is computed


def test_stress_record_and_peak_by_hand():
    """y(k) = 0.5 y(k-1) + x1(k-1) with x1 = 1 + 0.1 sin, x2 = sign: stress scales x1 only; hand recursion."""
    n = 60
    k = np.arange(n)
    u = 1.0 + 0.1 * np.sin(0.3 * k)
    s = np.where(k % 7 < 3, -1.0, 1.0)
    y = np.zeros(n)
    for i in range(1, n):
        y[i] = 0.5 * y[i - 1] + u[i - 1]
    ds = Dataset("lin", k.astype(float), {"u": u, "s": s}, y, output_name="y")
    multi = multi_valued_channels(ds)
    assert multi == ("s",)
    U_s = stress_inputs(ds.input_matrix, _flags(ds, multi))
    np.testing.assert_array_equal(U_s[:, 0], 1.5 * u)
    np.testing.assert_array_equal(U_s[:, 1], s)  # a multi-valued input is never scaled
    model = PolynomialNARX("y", ("x1", "x2"), [Term.parse("y(k-1)"), Term.parse("x1(k-1)")], [0.5, 1.0])
    ys = np.zeros(n)
    for i in range(1, n):
        ys[i] = 0.5 * ys[i - 1] + 1.5 * u[i - 1]
    peak = stress_peak(model, U_s, y, float(np.max(np.abs(y))), bound=10.0)
    assert peak == pytest.approx(np.max(np.abs(ys)) / np.max(np.abs(y)), rel=1e-12)
    assert peak == pytest.approx(1.5, rel=1e-3)  # a linear model scales with its input
    assert stress_peak(model, U_s, y, float(np.max(np.abs(y))), bound=1.2) == float("inf")


def _flags(ds: Dataset, multi: tuple[str, ...]) -> list[bool]:
    """(n_inputs,) flags: which of ``ds``'s input channels are among ``multi``."""
    return [name in multi for name in ds.input_names]


def _record(ds: Dataset) -> tuple[np.ndarray, np.ndarray, list[bool]]:
    """The arrays the refinement reads: inputs (N, n_inputs), output (N,), multi-valued flags (n_inputs,)."""
    return ds.input_matrix, ds.output, _flags(ds, multi_valued_channels(ds))


@pytest.fixture(scope="module")
def damper_cluster():
    ident = MRDamperData(validation=["random"]).build(0).identification
    # the scenario was recorded on the criterion-sized model (issue 31 made the held-out choice the default)
    pipe = ClusterPipeline(refinement=Refinement("none")).set_params(selection__choice="criterion")
    return ident, pipe.fit(ident).model


def test_safeguard_rejects_the_refinement_that_diverges_at_wider_inputs(damper_cluster):
    """Seed 0: the unconstrained refinement of the cluster model diverges when the continuous inputs are 1.5x
    their identification values; the safeguard raises the ridge until the refined model stays bounded."""
    ident, start = damper_cluster
    multi = multi_valued_channels(ident)
    U, y = ident.input_matrix, ident.output
    U_s, y_max = stress_inputs(U, _flags(ident, multi)), float(np.max(np.abs(y)))
    raw = refine_simulation(start, U, y)
    assert raw.improved and stress_peak(raw.model, U_s, y, y_max) == float("inf")
    assert np.isfinite(stress_peak(start, U_s, y, y_max))
    # the stress peak alone (edge_limit=0: the edge amplification is the next test's)
    safe = safeguarded_refinement(start, U, y, _flags(ident, multi), max_nfev=100, ridge=0.0, edge_limit=0.0)
    assert safe.improved and "-> accepted" in safe.message and "ridge 0: stress peak inf" in safe.message
    assert np.isfinite(stress_peak(safe.model, U_s, y, y_max))
    assert raw.free_run_rrse_after <= safe.free_run_rrse_after < safe.free_run_rrse_before


def test_safeguard_refuses_refinements_that_amplify_perturbations_more_at_the_edge(damper_cluster):
    """The same start: the refinement the stress peak alone accepts makes a perturbation of the
    outputs a prediction starts from grow far more within 100 steps on the stress record than the start does
    (its F·|v| coefficient grows); with the edge test no rung passes and the start is kept."""
    ident, start = damper_cluster
    U, y, flags = _record(ident)
    U_s = stress_inputs(U, flags)
    y_max = float(np.max(np.abs(y)))
    start_edge = edge_amplification(start, U, y, U_s, bound=10.0 * y_max)
    peak_only = safeguarded_refinement(start, U, y, flags, max_nfev=100, ridge=0.0, edge_limit=0.0)
    assert peak_only.improved
    assert edge_amplification(peak_only.model, U, y, U_s, bound=10.0 * y_max) > 100.0 * start_edge
    safe = safeguarded_refinement(start, U, y, flags, max_nfev=100, ridge=0.0)
    assert not safe.improved and "no refinement passes, start kept" in safe.message
    assert np.array_equal(safe.model.theta, safe.start.theta)
    assert f"edge amplification ≤ {start_edge:.3g}" in safe.message
    with pytest.raises(ValueError, match="edge_limit must be 0"):
        Refinement("simulation", edge_limit=0.5)


def test_safeguard_keeps_the_start_when_no_refinement_passes(damper_cluster, monkeypatch):
    ident, start = damper_cluster
    monkeypatch.setattr(refinement, "STRESS_BOUND", 1.0)  # no model stays within max|y| at 1.5x inputs
    res = safeguarded_refinement(start, *_record(ident), max_nfev=20, ridge=0.0)
    assert not res.improved and not res.success and "start kept" in res.message
    assert res.message.count("stress peak inf") == 1 + len(refinement.RIDGE_LADDER)
    assert res.nfev >= 1 + len(refinement.RIDGE_LADDER)  # the evaluations of every rung tried
    np.testing.assert_array_equal(res.model.theta, start.theta)
    assert res.free_run_rrse_after == res.free_run_rrse_before


def test_safeguard_off_is_the_plain_refinement(damper_cluster):
    ident, start = damper_cluster
    off = safeguarded_refinement(start, *_record(ident), max_nfev=100, ridge=0.0, stress=0)
    raw = refine_simulation(start, ident.input_matrix, ident.output)
    np.testing.assert_array_equal(off.model.theta, raw.model.theta)
    assert "safeguard" not in off.message
    with pytest.raises(ValueError, match="stress must be a finite number >= 0, got -1"):
        safeguarded_refinement(start, *_record(ident), max_nfev=10, ridge=0.0, stress=-1)
