"""Numerical edge cases: constant/zero channels, collinear candidates, sign(0), a one-sample
swing, extreme signal scales and very long records."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from workbench.data import Dataset, MRDamperData, Scaling, Simulation, derive_channel
from workbench.narx import PolynomialNARX, candidate_terms, dedupe, frols, regressor_matrix
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.parts import ClusterSelection, Estimator, FROLSSelection


def _hysteretic_dataset(n=600, seed=0, e_const=None, e_zero=False, scale=1.0):
    """Example 3.2-like system with a voltage-like input E, velocity v and φ = sign(v)."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * 0.01
    x = np.sin(2 * np.pi * 0.7 * t) + 0.3 * np.sin(2 * np.pi * 1.9 * t + 1.0)
    v = np.gradient(x, 0.01)
    phi = np.sign(v)
    E = np.zeros(n) if e_zero else (np.full(n, e_const) if e_const is not None else 1 + 0.3 * rng.standard_normal(n))
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.8 * y[k - 1] + 0.3 * phi[k - 1] + 0.2 * v[k - 1] * E[k - 1] + 0.01 * rng.standard_normal()
    return Dataset("id", t, {"E": E * scale, "v": v * scale, "sign(v)": phi}, y * scale, "F")


PIPES = [
    ClassicalPipeline(
        ylag=2, xlag=2, degree=2, selection=FROLSSelection(n_terms=8), estimator=Estimator(n_noise_terms=1)
    ),
    ClusterPipeline(
        ylag=2, xlag=2, degree=2, selection=ClusterSelection(n_order=10), estimator=Estimator(n_noise_terms=1)
    ),
]


def _check_fitted(fitted, ds):
    m = fitted.model
    assert np.all(np.isfinite(m.theta)) and len(set(m.terms)) == len(m.terms)
    sim = fitted.simulate(ds)
    assert sim.diverged or np.all(np.isfinite(sim.y))
    return m


# -- constant / all-zero input channels -----------------------------------------------------


@pytest.mark.parametrize("pipe", PIPES, ids=lambda p: p.name)
def test_constant_input_channel_scaled_to_one_is_deduplicated(pipe):
    """maxabs scaling turns a constant channel into exactly 1.0: its terms duplicate the
    constant (and y·E duplicates y); dedupe removes them, the fit has no NaN."""
    raw = _hysteretic_dataset(e_const=1.1)
    ds = Scaling.fit(raw).apply(raw)
    fitted = pipe.fit(ds)
    _check_fitted(fitted, ds)
    removed = {str(a) for a, _ in fitted.steps.pool.dedupe.removed}
    assert "x1(k-1)" in removed and "y(k-1)*x1(k-1)" in removed


@pytest.mark.parametrize("pipe", PIPES, ids=lambda p: p.name)
def test_all_zero_input_channel_is_never_selected(pipe):
    ds = _hysteretic_dataset(e_zero=True)  # unscaled: Scaling.fit would refuse (next test)
    fitted = pipe.fit(ds)
    m = _check_fitted(fitted, ds)
    assert not any("x1" in t.signals for t in m.terms), m.equation()


def test_zero_channel_scaling_is_a_clear_error_and_none_is_identity():
    ds = _hysteretic_dataset(e_zero=True)
    with pytest.raises(ValueError, match=r"channel 'E' of dataset 'id' has max \|value\| = 0.0"):
        Scaling.fit(ds)
    assert Scaling.fit(ds, "none").apply(ds).inputs["E"].tolist() == ds.inputs["E"].tolist()


def test_damper_recipe_with_a_zero_or_constant_channel():
    with pytest.raises(ValueError, match="channel 'v'.*max \\|value\\| = 0.0"):
        MRDamperData(
            n_samples=300, n_identification=200, validation=["random"], simulation=Simulation(x_std=0.0)
        ).build(0)
    b = MRDamperData(
        n_samples=300, n_identification=200, validation=["random"], simulation=Simulation(e_std=0.0)
    ).build(0)
    assert np.all(b.identification.inputs["E"] == 1.0)  # constant E, scaled to exactly 1


def test_frols_with_constant_collinear_column_and_no_scaling():
    """Unscaled constant E = 1.1: x1(k-1) = 1.1·1 is collinear (not identical) with the
    constant; FROLS never selects both, parameters stay finite."""
    ds = _hysteretic_dataset(e_const=1.1)
    sig = {"y": ds.output, "x1": ds.inputs["E"], "x2": ds.inputs["v"]}
    terms = candidate_terms("y", ["x1", "x2"], 2, 2, 2)
    P = regressor_matrix(terms, sig)
    kept = list(dedupe(terms, P).kept)  # x1(k-1) == x1(k-2) exactly: identical, removed
    sel = frols(P[:, kept], ds.output[2:], [terms[i] for i in kept], n_terms=len(kept))
    chosen = {str(t) for t in sel.terms}
    assert not {"1", "x1(k-1)"} <= chosen and not {"1", "x1(k-2)"} <= chosen
    assert np.all(np.isfinite(sel.theta)) and np.all((sel.err >= 0) & (sel.err <= 1))


# -- collinear candidates: sign² ≡ 1, and sign(0) ---------------------------------------------


def test_sign_squared_duplicates_are_detected_and_refused():
    ds = _hysteretic_dataset()
    assert not np.any(ds.inputs["sign(v)"] == 0)
    sig = {"y": ds.output, "x3": ds.inputs["sign(v)"]}
    terms = candidate_terms("y", ["x3"], 1, 2, 3)
    P = regressor_matrix(terms, sig)
    rep = dedupe(terms, P)
    pairs = {(str(a), str(b)) for a, b in rep.removed}
    assert ("x3(k-1)^2", "1") in pairs and ("x3(k-1)^3", "x3(k-1)") in pairs
    with pytest.raises(ValueError, match="rank-deficient candidate matrix.*identical columns"):
        frols(P, ds.output[2:], terms)
    kept = list(rep.kept)
    sel = frols(P[:, kept], ds.output[2:], [terms[i] for i in kept], n_terms=len(kept))
    assert len(set(sel.terms)) == len(sel.terms)


def test_sign_of_zero_is_zero_and_keeps_sign_squared_distinct():
    """φ = sign(Δx) with flat steps: sign(0) = 0, so sign² is no longer ≡ 1 (not deduplicated),
    and the model has a third equilibrium for φ = 0 (Example 3.1: ȳ = 0)."""
    x = np.repeat(np.sin(np.linspace(0, 6 * np.pi, 200)), 2)  # every other step is flat
    phi = derive_channel("sign(diff(x))", {"x": x}, 0.01)
    assert set(np.unique(phi)) == {-1.0, 0.0, 1.0}
    m = PolynomialNARX("y", ["x"], ["y(k-1)", "x(k-1)"], [0.9, 0.5])
    sim = m.simulate(phi[:, None], [0.0])
    assert not sim.diverged
    assert [e.y for e in m.equilibria([0.0])] == [0.0]
    assert m.equilibria([1.0])[0].y == pytest.approx(5.0) and m.equilibria([-1.0])[0].y == pytest.approx(-5.0)
    terms = candidate_terms("y", ["x"], 1, 1, 2)
    P = regressor_matrix(terms, {"y": sim.y, "x": phi})
    assert not any(str(a) == "x(k-1)^2" for a, _ in dedupe(terms, P).removed)
    sel = frols(P, sim.y[1:], terms, n_terms=len(terms))
    assert [str(t) for t in sel.terms[:2]] in (["y(k-1)", "x(k-1)"], ["x(k-1)", "y(k-1)"])
    np.testing.assert_allclose(
        sel.nested_parameters(2)[np.argsort([str(t) for t in sel.terms[:2]])], [0.5, 0.9], atol=1e-9
    )


def test_single_sample_swing_in_the_input():
    """A one-sample reversal inside a loading branch: the free run reacts for that sample and
    relaxes back to the loading equilibrium; selection on such data stays valid."""
    n = 400
    x = np.linspace(0, 4, n)
    x[200] = x[199] - 0.01  # one-sample swing
    phi = np.sign(np.diff(x, prepend=x[0]))
    m = PolynomialNARX("y", ["x"], ["y(k-1)", "x(k-1)"], [0.9, 0.5])
    sim = m.simulate(phi[:, None], [5.0])
    assert not sim.diverged
    assert sim.y[201] == pytest.approx(0.9 * 5.0 - 0.5)  # the swing
    assert abs(sim.y[-1] - 5.0) < 1e-9  # back on the loading branch
    terms = candidate_terms("y", ["x"], 2, 2, 2)
    P = regressor_matrix(terms, {"y": sim.y, "x": phi})
    rep = dedupe(terms, P)
    kept = list(rep.kept)
    sel = frols(P[:, kept], sim.y[2:], [terms[i] for i in kept], n_terms=6)
    assert np.all((sel.err >= 0) & (sel.err <= 1)) and np.all(np.isfinite(sel.theta))


# -- extreme scales ---------------------------------------------------------------------


@pytest.mark.parametrize("scale", [1e-12, 1e12, 1e-100, 1e100])
def test_frols_selects_the_same_terms_at_extreme_scales(scale):
    ds = _hysteretic_dataset(n=800, seed=3)
    terms = candidate_terms("y", ["x1", "x2", "x3"], 2, 2, 3)

    def select(s):
        sig = {"y": ds.output * s, "x1": ds.inputs["E"] * s, "x2": ds.inputs["v"] * s, "x3": ds.inputs["sign(v)"]}
        P = regressor_matrix(terms, sig)
        rep = dedupe(terms, P)
        kept = list(rep.kept)
        return frols(P[:, kept], ds.output[2:] * s, [terms[i] for i in kept], n_terms=12)

    ref, sel = select(1.0), select(scale)
    assert sel.terms == ref.terms and sel.chosen_size == ref.chosen_size
    np.testing.assert_allclose(sel.err, ref.err, rtol=1e-7, atol=1e-12)
    assert np.all(np.isfinite(sel.theta))


@pytest.mark.parametrize("scale", [1e-12, 1e12])
def test_pipeline_result_is_scale_free_after_maxabs_scaling(scale):
    raw1, raws = _hysteretic_dataset(), _hysteretic_dataset(scale=scale)
    a = PIPES[0].fit(Scaling.fit(raw1).apply(raw1)).model
    b = PIPES[0].fit(Scaling.fit(raws).apply(raws)).model
    assert a.terms == b.terms
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-6, atol=1e-9)


# -- very long records ------------------------------------------------------------------


def _peak_bytes(model, U, y0):
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        sim = model.simulate(U, y0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return sim, peak


def test_million_sample_free_run_memory_is_linear():
    """Example 3.2 over 10^6 samples: bounded, and peak traced memory per sample stays within the 8 B
    output array plus at most 24 B of working memory (the free run keeps its input coefficients in
    blocks and Python floats for 1024 samples at a time), at 10^5 and at 10^6 samples (no hidden
    O(N) list of Python objects: that would cost >= 32 B/sample)."""
    m = PolynomialNARX("y", ["x", "phi"], ["y(k-1)", "phi(k-1)", "x(k-1)^3", "1"], [0.9, 0.5, 0.25, 0.75])
    per_sample = {}
    for N in (10**5, 10**6):
        k = np.arange(N)
        U = np.column_stack([np.sin(2e-4 * k), np.sign(np.cos(2e-4 * k))])
        sim, peak = _peak_bytes(m, U, [0.0])
        assert not sim.diverged and np.all(np.isfinite(sim.y))
        per_sample[N] = peak / N
    assert per_sample[10**6] <= 8 + 24, per_sample
    assert per_sample[10**5] <= 8 + 24 + 2, per_sample  # a fixed overhead weighs more at 10^5
