"""Simulation-error selection (Piroddi & Spinelli 2003): structure recovery on the known system of
the paper's eq. (19) form, a history that agrees with independent free runs, the criterion."""

import numpy as np
import pytest

from workbench.narx import (
    PolynomialNARX,
    Term,
    candidate_terms,
    least_squares,
    regressor_matrix,
)
from workbench.narx.pool import build_pool
from workbench.narx.refine import refine_simulation
from workbench.narx.sem import SEM_CRITERIA, sem_select, sim_criterion
from workbench.systems.examples import KNOWN_TERMS, KNOWN_THETA, known_structure_data

POOL = candidate_terms("y", ["x1", "x2", "x3"], 3, 3, 3)
TRUTH = {Term.parse(t) for t in KNOWN_TERMS}


def _signals(seed: int):
    ds = known_structure_data(1500, seed=seed)
    return {"y": ds.output, **ds.inputs}


@pytest.mark.parametrize("seed", range(4))
def test_recovers_the_known_structure(seed):
    """Equation-error noise (std 0.005): the greedy simulation-error search adds the four true terms
    first (SRR 0.13-0.82 each), the best fifth term has SRR < 1e-4, so srr_tol = 1e-3 stops at
    the truth (seeds 0-5 checked; 1e-4 gives the same). The chosen model refined afterwards (as a pipeline's
    ``refinement`` part does): parameters within 2 %."""
    sig = _signals(seed)
    res = sem_select(POOL, sig, "y", ["x1", "x2", "x3"], prerank=30, srr_tol=1e-3)
    assert set(res.terms) == TRUTH
    assert "SRR" in res.message
    U = np.column_stack([sig["x1"], sig["x2"], sig["x3"]])
    refined = refine_simulation(res.model, U, sig["y"], skip=3)
    est = dict(zip(refined.model.terms, refined.model.theta))
    for t, v in zip(KNOWN_TERMS, KNOWN_THETA):
        assert est[Term.parse(t)] == pytest.approx(v, rel=0.02)
    assert refined.free_run_rrse_after <= refined.free_run_rrse_before
    assert res.seconds < 30


def test_criterion_alone_overfits_coloured_simulation_error():
    """Documented limitation: with equation-error noise the simulation error is coloured and
    N ln σ²_sim keeps falling faster than the AIC penalty, so AIC alone grows past the truth."""
    res = sem_select(POOL, _signals(0), "y", ["x1", "x2", "x3"], prerank=30, criterion="aic")
    assert TRUTH <= set(res.terms) and len(res.terms) > 4


def test_history_agrees_with_independent_free_runs():
    sig = _signals(1)
    res = sem_select(POOL, sig, "y", ["x1", "x2", "x3"], prerank=20, n_max=6)
    start = 3  # the pool's largest lag
    y = sig["y"]
    U = np.column_stack([sig["x1"], sig["x2"], sig["x3"]])
    assert res.history[0].action == "start" and res.history[0].terms == ()
    assert res.history[0].mse == pytest.approx(np.mean(y[start:] ** 2))
    for s in res.history[1:]:
        assert s.action in ("added", "pruned")
        assert (s.term in s.terms) == (s.action == "added")
        P = regressor_matrix(list(s.terms), sig, start=start)
        theta = least_squares(P, y[start:])
        np.testing.assert_allclose(s.theta, theta, rtol=1e-8, atol=1e-12)
        m = PolynomialNARX("y", ["x1", "x2", "x3"], s.terms, theta)
        sim = m.simulate(U, y[: m.max_lag])
        assert s.mse == pytest.approx(np.mean((sim.y[start:] - y[start:]) ** 2), rel=1e-9)
        assert s.criterion == pytest.approx(sim_criterion("aic", s.mse, len(s.terms), y.size - start))
    crit = [s.criterion for s in res.history]
    assert res.chosen_step == int(np.argmin(crit))
    assert set(res.model.terms) == set(res.history[res.chosen_step].terms)
    np.testing.assert_array_equal(res.model.theta, res.history[res.chosen_step].theta)  # least squares
    assert len(res.ranked) == 20 and res.n_evaluations > 0
    assert all(isinstance(d["mse"], float) for d in res.history_table())


def test_a_built_candidate_pool_selects_as_its_terms():
    """``sem_select`` of a :class:`CandidatePool` (what the pipeline's part passes) is the search of its terms."""
    sig = _signals(2)
    pool = build_pool(POOL, sig)
    a = sem_select(POOL, sig, "y", ["x1", "x2", "x3"], prerank=20, n_max=5)
    b = sem_select(pool, sig, "y", ["x1", "x2", "x3"], prerank=20, n_max=5)
    assert a.history_table() == b.history_table() and a.dedupe_removed == b.dedupe_removed
    np.testing.assert_array_equal(a.model.theta, b.model.theta)
    with pytest.raises(ValueError, match="start=4 differs from the candidate pool's start 3"):
        sem_select(pool, sig, "y", ["x1", "x2", "x3"], start=4)


def test_diverging_candidates_score_inf():
    """An explosive pool: y(k-1)^2 with a large input makes its LS model diverge; never chosen."""
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, 600)
    y = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.5, 1.0]).simulate(u[:, None], [0.0]).y
    y = y + 0.01 * rng.standard_normal(600)
    res = sem_select(candidate_terms("y", ["x1"], 1, 1, 3), {"y": y, "x1": u}, "y", ["x1"], n_max=3, criterion="bic")
    assert {Term.parse("y(k-1)"), Term.parse("x1(k-1)")} <= set(res.terms)
    assert all(np.isfinite(s.mse) for s in res.history)
    assert sim_criterion("bic", float("inf"), 2, 100) == float("inf")


def test_sim_criterion_formulas():
    assert sim_criterion("aic", 0.5, 3, 100) == pytest.approx(100 * np.log(0.5) + 6)
    assert sim_criterion("bic", 0.5, 3, 100) == pytest.approx(100 * np.log(0.5) + 3 * np.log(100))
    assert sim_criterion("aicc", 0.5, 3, 100) == pytest.approx(100 * np.log(0.5) + 6 + 24 / 96)
    assert set(SEM_CRITERIA) == {"aic", "bic", "aicc"}


@pytest.mark.parametrize(
    "kw, match",
    [
        ({"criterion": "hqc"}, "unknown criterion 'hqc'"),
        ({"n_max": 0}, "n_max must be a positive integer"),
        ({"prerank": 1.5}, "prerank must be a positive integer"),
        ({"srr_tol": -1}, "srr_tol must be"),
        ({"start": 1}, "smaller than the pool's largest lag"),
    ],
)
def test_bad_options_raise(kw, match):
    with pytest.raises(ValueError, match=match):
        sem_select(POOL, _signals(0), "y", ["x1", "x2", "x3"], **kw)


def test_missing_signal_raises():
    sig = _signals(0)
    del sig["x3"]
    with pytest.raises(ValueError, match="lack"):
        sem_select(POOL, sig, "y", ["x1", "x2", "x3"])


def test_an_initial_model_starts_the_search_and_the_true_structure_is_found():
    """A lightly damped second-order system, y(k) = 1.8 y(k-1) - 0.9 y(k-2) + 0.1 x1(k-1) (poles 0.95·e^(±0.32j)),
    noise-free: started from the linear output lags, the search's first step is that pair, the one addition with
    SRR >= 1e-3 is x1(k-1), and the chosen model is the system itself with its parameters exact."""
    rng = np.random.default_rng(5)
    u = rng.standard_normal(1200)
    truth = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-2)", "x1(k-1)"], [1.8, -0.9, 0.1])
    y = truth.simulate(u[:, None], [0.0, 0.0]).y
    pool = candidate_terms("y", ["x1"], 2, 2, 3)
    res = sem_select(pool, {"y": y, "x1": u}, "y", ["x1"], prerank=10, srr_tol=1e-3, initial=["y(k-1)", "y(k-2)"])
    assert set(res.history[0].terms) == {Term.parse("y(k-1)"), Term.parse("y(k-2)")}
    assert res.history[1].action == "added" and res.history[1].term == Term.parse("x1(k-1)")
    est = dict(zip(res.model.terms, res.model.theta))
    assert set(est) == set(truth.terms)
    for t, v in zip(truth.terms, truth.theta):
        assert est[t] == pytest.approx(v, abs=1e-9)
    with pytest.raises(ValueError, match=r"initial terms \['y\(k-3\)'\] are not in the candidate pool"):
        sem_select(pool, {"y": y, "x1": u}, "y", ["x1"], initial=["y(k-3)"])


def test_best_start_keeps_the_search_of_the_lower_criterion():
    from workbench.narx.pool import PoolSpec
    from workbench.pipelines.parts import SEMSelection

    rng = np.random.default_rng(5)
    u = rng.standard_normal(1200)
    truth = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-2)", "x1(k-1)"], [1.8, -0.9, 0.1])
    y = truth.simulate(u[:, None], [0.0, 0.0]).y + 0.01 * rng.standard_normal(1200)
    sig = {"y": y, "x1": u}
    pool = build_pool(candidate_terms("y", ["x1"], 2, 2, 3), sig, start=2)
    spec = PoolSpec(inputs=("x1",), ylag=2, xlag=2)
    runs = {
        start: SEMSelection(n_max=5, prerank=10, initial=start).select(pool, sig, spec)
        for start in ("empty", "output_lags", "best")
    }
    crit = {k: r.history[r.chosen_step].criterion for k, r in runs.items()}
    winner = min(("empty", "output_lags"), key=lambda k: (crit[k], k != "empty"))
    assert runs["best"].terms == runs[winner].terms and crit["best"] == crit[winner]
    assert f"started from {winner} (criterion {crit[winner]:.6g}" in runs["best"].message
