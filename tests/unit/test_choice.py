"""Model choice by validation free-run error (docs/design.md, "Choices on validation free-run error"): on a
known NARX system the held-out choice picks the true size; where the one-step criterion over-fits (output
noise, a rich pool) it stops earlier than AIC; a held-out part shorter than the largest lag is one error
naming the key; the criterion stays available and reported beside."""

import json

import numpy as np
import pytest

from workbench.narx import PolynomialNARX
from workbench.narx.choice import CHOICE_RTOL, choose_on_record
from workbench.narx.stability import AMPLIFICATION_LIMIT
from workbench.pipelines import ClassicalPipeline
from workbench.pipelines.parts import Estimator, FROLSSelection
from workbench.runs.summary_markdown import _edge_note
from workbench.systems.examples import KNOWN_TERMS, known_structure_data


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_validation_choice_picks_the_true_size_of_a_known_system(seed):
    ds = known_structure_data(1500, seed=seed)
    pipe = ClassicalPipeline(ylag=2, xlag=2, selection=FROLSSelection(n_terms=12), estimator=Estimator(method="ls"))
    fitted = pipe.fit(ds)
    choice = fitted.steps.choice
    assert int(choice.sizes[choice.chosen]) == len(KNOWN_TERMS)
    assert {str(t) for t in fitted.polynomial().terms} == set(KNOWN_TERMS)
    assert fitted.steps.selection.chosen_size == len(KNOWN_TERMS)
    # the criterion's size is reported beside it (AIC keeps growing to the cap here)
    assert choice.criterion == "aic" and int(choice.sizes[choice.criterion_index]) > len(KNOWN_TERMS)
    assert choice.samples == (1200, 1500) and "last 20%" in choice.record


def _output_noise_record(seed: int):
    ds = known_structure_data(1500, seed=seed, noise_std=0.0)
    rng = np.random.default_rng(seed + 10)
    return ds.replace(output=ds.output + 0.1 * np.std(ds.output) * rng.standard_normal(len(ds)))


@pytest.mark.parametrize("seed", [0, 1])
def test_validation_stops_earlier_than_aic_where_the_one_step_criterion_over_fits(seed):
    # output (not equation) noise: the one-step residuals are coloured, AIC takes every term the cap allows
    ds = _output_noise_record(seed)
    pipe = ClassicalPipeline(selection=FROLSSelection(n_terms=30), estimator=Estimator(method="ls"))
    choice = pipe.fit(ds).steps.choice
    by_aic = int(choice.sizes[choice.criterion_index])
    chosen = int(choice.sizes[choice.chosen])
    assert by_aic == 30 and chosen < by_aic / 2
    assert choice.free_run_rrse[choice.chosen] <= (1 + CHOICE_RTOL) * np.min(choice.free_run_rrse)


def test_choice_rtol_zero_takes_the_best_held_out_model_and_a_larger_one_a_smaller_model():
    """selection.choice_rtol: 0 takes the bounded candidate of least held-out free-run RRSE; a tolerance
    takes the smallest within (1 + tol) × that; the summary records the tolerance."""
    ds = _output_noise_record(0)
    fits = {
        tol: ClassicalPipeline(selection=FROLSSelection(n_terms=30, choice_rtol=tol), estimator=Estimator(method="ls"))
        .fit(ds)
        .steps.choice
        for tol in (0.0, 0.05, 0.5)
    }
    best = fits[0.0]
    ok = best.bounded
    assert best.chosen == int(np.flatnonzero(ok)[np.argmin(best.free_run_rrse[ok])])
    sizes = [int(c.sizes[c.chosen]) for c in fits.values()]
    assert sizes[0] >= sizes[1] >= sizes[2] and sizes[2] < sizes[0]
    for tol, c in fits.items():  # the same candidates, scored the same way: only the rule differs
        np.testing.assert_array_equal(c.free_run_rrse, best.free_run_rrse)
        assert c.free_run_rrse[c.chosen] <= (1 + tol) * np.min(c.free_run_rrse[c.bounded])
        assert c.to_dict()["rtol"] == tol
    with pytest.raises(ValueError, match="choice_rtol"):
        FROLSSelection(choice_rtol=-0.1)


def test_criterion_choice_is_unchanged_by_the_validation_machinery():
    ds = known_structure_data(800, seed=3)
    sel = FROLSSelection(n_terms=8, choice="criterion")
    fitted = ClassicalPipeline(ylag=2, xlag=2, selection=sel, estimator=Estimator(method="ls")).fit(ds)
    assert fitted.steps.choice is None
    assert fitted.steps.selection.n_samples == len(ds) - 2  # the whole record


def test_a_held_out_part_shorter_than_the_largest_lag_is_one_error_naming_the_key():
    ds = known_structure_data(200, seed=0)
    pipe = ClassicalPipeline(name="classical", selection=FROLSSelection(n_terms=5, holdout=0.01))
    with pytest.raises(ValueError, match=r"classical: selection.holdout=0.01 holds out 2 of .* 200 samples"):
        pipe.fit(ds)
    with pytest.raises(ValueError, match="holdout must be in"):
        FROLSSelection(holdout=0.0)
    with pytest.raises(ValueError, match="holdout must be in"):
        FROLSSelection(holdout=1.0)


def test_choice_skips_a_candidate_that_blows_up_from_measured_starts():
    # two candidates on the same record: the better free run blows up from a measured glitch, the other not
    rng = np.random.default_rng(0)
    U = 0.3 * rng.uniform(-1, 1, (400, 1))
    calm = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.5, 1.0])
    fragile = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-1)^3", "x1(k-1)"], [0.5, 0.3, 1.0])
    y = fragile.simulate(U, [0.0]).y.copy()
    y[200] = 2.0
    choice = choose_on_record([calm, fragile], U, y, criterion="aic", criterion_index=1, record="test")
    assert choice.free_run_rrse[1] < choice.free_run_rrse[0]
    assert list(choice.bounded) == [True, False] and choice.chosen == 0
    with pytest.raises(ValueError, match="held-out record has 2 samples"):
        choose_on_record([calm], U[:2], y[:2], criterion="aic", criterion_index=0, record="test")


def _edge_candidate(b: float) -> PolynomialNARX:
    """y(k) = 0.5 y(k-1) - b y(k-1)·a(k-1) + v(k-1) with a = |v|: the damper's F·|v| term; its multiplier
    0.5 - b|v| leaves the unit circle at |v| > 1.5 / b."""
    return PolynomialNARX("y", ["v", "a"], ["y(k-1)", "y(k-1)*a(k-1)", "v(k-1)"], [0.5, -b, 1.0])


def test_choice_refuses_a_candidate_whose_predictions_blow_up_just_outside_the_data():
    # the record is the edgy candidate's own output (held-out RRSE 0) with |v| <= 1, where its multiplier stays
    # within 0.5 - 1.2 = -0.7; on the stress record (inputs x 1.5) it reaches -1.3 for stretches of each cycle:
    # a perturbation grows 28x within the horizon there (1x inside the data), though the free run stays bounded
    k = np.arange(600)
    v = np.sin(2 * np.pi * k / 100)
    U = np.column_stack([v, np.abs(v)])
    calm, edgy = _edge_candidate(0.4), _edge_candidate(1.2)
    y = edgy.simulate(U, [0.0]).y
    kw = {"criterion": "aic", "criterion_index": 1, "record": "test", "stress": (1.5 * U, y), "stress_reference": U}
    choice = choose_on_record([calm, edgy], U[400:], y[400:], **kw)
    assert choice.free_run_rrse[1] < 1e-12 < choice.free_run_rrse[0]
    assert np.all(np.isfinite(choice.stress_peak))
    assert choice.amplification[0] == pytest.approx(1.0) and choice.amplification[1] > 20.0
    assert list(choice.bounded) == [True, False] and choice.chosen == 0
    assert choice.to_dict()["amplification_limit"] == AMPLIFICATION_LIMIT
    off = choose_on_record([calm, edgy], U[400:], y[400:], amplification_limit=0.0, **kw)
    assert list(off.bounded) == [True, True] and off.chosen == 1
    # summary.md's selection note counts the candidate the edge test alone refused (summary.json: inf as null)
    record = json.loads(json.dumps(choice.to_dict()).replace("Infinity", "null"))
    assert _edge_note(record) == ", edge amplification ≤ 10× that inside the data (1 refused by it alone)"
    assert _edge_note(json.loads(json.dumps(off.to_dict()))) == ""
    with pytest.raises(ValueError, match="stress_reference"):
        choose_on_record([calm], U, y, criterion="aic", criterion_index=0, record="test", stress=(U, y))
