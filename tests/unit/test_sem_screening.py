"""The fast simulation-error search selects what the exhaustive one does: the first-order screen (exact for
a model linear in its parameters), free runs stopped once they cannot win (an exact lower bound), and the
screened search's whole history against the exhaustive search (``screen=0``) on the damper's default data
and the known system; the oscillator's selection against the one recorded before the speed-up (slow)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.data import BoucWenData, MRDamperData
from workbench.narx import PolynomialNARX, Term, candidate_terms
from workbench.narx.screening import FirstOrderScreen
from workbench.narx.sem import sem_select
from workbench.narx.sensitivity import SensitivityKernel
from workbench.pipelines.polynomial import narx_signals
from workbench.systems.examples import known_structure_data

#: the oscillator's sem selection (ylag 6, xlag 0..6, degree 3, prerank 60, n_max 30) before the screen
#: and the stopped free runs, recorded by the exhaustive search on data=bouc_wen seed 0
OSCILLATOR_TERMS = json.loads((Path(__file__).parents[1] / "data" / "oscillator_sem_selection.json").read_text())[
    "terms"
]


def _history(res):
    return [(s.action, s.term, s.terms) for s in res.history]


def test_screened_search_equals_the_exhaustive_one_on_the_damper_default() -> None:
    sig = narx_signals(MRDamperData().build(0).identification)
    inputs = ["x1", "x2", "x3"]
    pool = candidate_terms("y", inputs, 1, 1, 3)
    full = sem_select(pool, sig, "y", inputs, screen=0)
    fast = sem_select(pool, sig, "y", inputs)
    assert _history(fast) == _history(full)
    np.testing.assert_array_equal(fast.model.theta, full.model.theta)
    assert [s.mse for s in fast.history] == [s.mse for s in full.history]
    assert fast.n_evaluations < 0.6 * full.n_evaluations


@pytest.mark.parametrize("seed", [0, 1])
def test_screened_search_equals_the_exhaustive_one_on_the_known_system(seed) -> None:
    ds = known_structure_data(1500, seed=seed)
    sig = {"y": ds.output, **ds.inputs}
    inputs = ["x1", "x2", "x3"]
    pool = candidate_terms("y", inputs, 3, 3, 3)
    full = sem_select(pool, sig, "y", inputs, prerank=30, n_max=8, screen=0)
    fast = sem_select(pool, sig, "y", inputs, prerank=30, n_max=8, screen=3)
    assert _history(fast) == _history(full)


def test_first_order_estimate_is_exact_for_a_model_linear_in_its_parameters() -> None:
    """Without output terms (an FIR model) the free run is linear in θ: the estimate is the exact error."""
    rng = np.random.default_rng(0)
    u = rng.standard_normal(400)
    y = np.convolve(u, [0.0, 0.8, -0.3, 0.1])[:400] + 0.01 * rng.standard_normal(400)
    ranked = [Term.parse(t) for t in ("x1(k-1)", "x1(k-2)", "x1(k-3)", "x1(k-1)^2")]
    start = 3
    screen = FirstOrderScreen(ranked, "y", ["x1"], u[:, None], y, start)
    cur, theta = (0,), np.array([0.7])
    k = SensitivityKernel([ranked[0]], "y", ["x1"])
    y_free = k.run(theta, k.input_parts(u[:, None]), y[:1]).y
    screen.linearise(cur, theta, y_free)
    models = [((0, 1), np.array([0.8, -0.3])), ((0, 2), np.array([0.75, 0.05])), ((0, 3), np.array([0.7, 0.2]))]
    est, step = screen.predict(models)
    for (idx, th), e in zip(models, est):
        m = PolynomialNARX("y", ["x1"], [ranked[i] for i in idx], th)
        sim = m.simulate(u[:, None], y[: m.max_lag]).y
        assert e == pytest.approx(float(np.sum((sim[start:] - y[start:]) ** 2)), rel=1e-10)
    assert np.all(step > 0)


def test_an_expansion_point_met_before_is_not_linearised_again_and_gives_the_same_estimates() -> None:
    """The search expands at the same model after every pruning attempt that removes nothing: the second
    call takes S'S and S'r from the points met (no Jacobian), and they equal a fresh screen's bit for bit;
    another θ at the same structure is a new point."""
    rng = np.random.default_rng(1)
    u = rng.standard_normal(300)
    y = np.zeros(300)
    for k in range(1, 300):
        y[k] = 0.6 * y[k - 1] + 0.5 * u[k - 1] - 0.1 * y[k - 1] ** 2 + 0.01 * rng.standard_normal()
    ranked = [Term.parse(t) for t in ("y(k-1)", "x1(k-1)", "y(k-1)^2", "x1(k-2)")]
    k = SensitivityKernel(ranked[:2], "y", ["x1"])
    runs = {}
    for theta in (np.array([0.6, 0.5]), np.array([0.55, 0.5])):
        runs[theta.tobytes()] = (theta, k.run(theta, k.input_parts(u[:, None]), y[:1]).y)
    screen, fresh = (FirstOrderScreen(ranked, "y", ["x1"], u[:, None], y, 2) for _ in range(2))
    calls = []
    jacobian = screen.kernel.jacobian
    screen.kernel.jacobian = lambda *a, **kw: calls.append(1) or jacobian(*a, **kw)
    models = [((0, 1, 2), np.array([0.6, 0.5, -0.1])), ((0, 1, 3), np.array([0.6, 0.5, 0.01]))]
    (theta, y_free), (theta2, y_free2) = runs.values()
    screen.linearise((0, 1), theta, y_free)
    screen.linearise((0, 1), theta2, y_free2)
    screen.linearise((0, 1), theta.copy(), y_free.copy())
    assert len(calls) == 2 and len(screen.points) == 2
    fresh.linearise((0, 1), theta, y_free)
    for a, b in zip(screen.predict(models), fresh.predict(models)):
        np.testing.assert_array_equal(a, b)


def test_a_stopped_free_run_is_a_lower_bound_and_an_unstopped_one_exact() -> None:
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 3000)
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)", "y(k-2)*x1(k-1)"], [0.6, 1.0, 0.1])
    y = m.simulate(u[:, None], [0.0, 0.0]).y + 0.05 * rng.standard_normal(3000)
    k = SensitivityKernel(m.terms, "y", ["x1"])
    X = k.input_parts(u[:, None])
    theta = np.array([0.5, 1.1, 0.0])
    exact = float(np.sum((k.run(theta, X, y[:2]).y[2:] - y[2:]) ** 2))
    sse, y_free = k.free_run_error(theta, X, y, 2, 1e6, chunk=256)
    assert sse == pytest.approx(exact, rel=1e-12) and y_free is not None
    sse, y_free = k.free_run_error(theta, X, y, 2, 1e6, limit=0.3 * exact, chunk=256)
    assert y_free is None and 0.3 * exact < sse < exact  # stopped after the chunk that crossed the limit
    sse, y_free = k.free_run_error(np.array([1.5, 1.0, 0.0]), X, y, 2, 1e3)
    assert sse == float("inf") and y_free is None  # diverged


@pytest.mark.slow
def test_oscillator_selection_is_the_one_recorded_before_the_speed_up() -> None:
    ident = BoucWenData().build(0).identification
    sig = {"y": ident.output, "x1": ident.inputs["u"]}
    pool = candidate_terms("y", ["x1"], 6, {"min": 0, "max": 6}, 3)
    res = sem_select(pool, sig, "y", ["x1"], n_max=30, prerank=60)
    assert [str(t) for t in res.terms] == OSCILLATOR_TERMS
