"""The coverage split of a free-run error (workbench.analysis.coverage): bounds, mask, closed forms, errors."""

import numpy as np
import pytest

from workbench.analysis.coverage import InputCoverage, coverage_split
from workbench.runs.settings import AnalysisSettings


def test_bounds_are_the_quantiles_of_each_input_and_alpha_zero_the_range():
    rng = np.random.default_rng(0)
    U = np.column_stack([rng.normal(size=500), rng.uniform(-2, 3, size=500)])
    cov = InputCoverage.of_record(U, ["a", "b"], 0.05)
    np.testing.assert_allclose(cov.lower, np.quantile(U, 0.05, axis=0))
    np.testing.assert_allclose(cov.upper, np.quantile(U, 0.95, axis=0))
    full = InputCoverage.of_record(U, ["a", "b"], 0.0)
    np.testing.assert_array_equal(full.lower, U.min(axis=0))
    np.testing.assert_array_equal(full.upper, U.max(axis=0))
    assert not full.outside(U).any()  # the record lies inside its own range


def test_a_sample_is_outside_when_any_input_leaves_its_bounds():
    cov = InputCoverage(("E", "v"), np.array([0.0, -1.0]), np.array([1.0, 1.0]), 0.0)
    U = np.array([[0.5, 0.0], [1.2, 0.0], [0.5, -1.5], [1.0, 1.0], [-0.1, 2.0]])
    np.testing.assert_array_equal(cov.outside(U), [False, True, True, False, True])


def test_the_split_recomposes_the_rrse_and_equal_errors_give_it_twice():
    rng = np.random.default_rng(1)
    y = np.sin(np.linspace(0, 20, 400)) + 0.1 * rng.normal(size=400)
    out = rng.uniform(size=400) < 0.3
    e = 0.05 * rng.normal(size=400) + 0.2 * out * rng.normal(size=400)
    s = coverage_split(y, y + e, out, skip=10)
    rrse = np.sqrt(np.sum(e[10:] ** 2) / np.sum((y[10:] - y[10:].mean()) ** 2))
    f = s.outside_fraction
    assert f == pytest.approx(out[10:].mean())
    assert np.sqrt((1 - f) * s.rrse_inside**2 + f * s.rrse_outside**2) == pytest.approx(rrse, rel=1e-12)
    assert s.rrse_outside > 3 * s.rrse_inside
    # the same |error| on every sample: both parts equal the record's RRSE
    sign = np.where(rng.uniform(size=400) < 0.5, -1.0, 1.0)
    flat = coverage_split(y, y + 0.1 * sign, out)
    whole = 0.1 / np.std(y)
    assert flat.rrse_inside == pytest.approx(whole, rel=1e-12)
    assert flat.rrse_outside == pytest.approx(whole, rel=1e-12)


def test_an_empty_part_is_none_in_json_and_nan_in_the_split():
    y = np.linspace(-1, 1, 50)
    s = coverage_split(y, y + 0.01, np.zeros(50, dtype=bool))
    assert s.n_outside == 0 and np.isnan(s.rrse_outside)
    assert s.to_dict()["rrse_outside"] is None and s.to_dict()["rrse_inside"] == pytest.approx(0.01 / np.std(y))


@pytest.mark.parametrize(
    "call, match",
    [
        (lambda: InputCoverage.of_record(np.zeros((5, 2)), ["a", "b"], 0.5), "quantile"),
        (lambda: InputCoverage.of_record(np.zeros((5, 2)), ["a"], 0.1), r"\(N >= 1, 1\)"),
        (lambda: InputCoverage.of_record(np.array([[np.nan]]), ["a"], 0.1), "finite"),
        (lambda: InputCoverage.of_record(np.zeros((5, 1)), ["a"]).outside(np.zeros((5, 2))), r"\(N, 1\)"),
        (lambda: coverage_split(np.zeros(5), np.array([0, 0, np.inf, 0, 0.0]), np.zeros(5)), "diverged"),
        (lambda: coverage_split(np.zeros(5), np.zeros(4), np.zeros(5)), "one length"),
        (lambda: AnalysisSettings(coverage_quantile=0.5), "analysis.coverage_quantile"),
        (lambda: AnalysisSettings(coverage_quantile=-0.1), "analysis.coverage_quantile"),
    ],
)
def test_bad_input_names_what_is_wrong(call, match):
    with pytest.raises(ValueError, match=match):
        call()
