import numpy as np
import pytest

from workbench.narx import Term, candidate_terms, dedupe, frols, regressor_matrix
from workbench.narx.criteria import aic, bic, choose_size
from workbench.systems.examples import KNOWN_TERMS, KNOWN_THETA, known_structure_data


@pytest.fixture(scope="module")
def known_problem():
    ds = known_structure_data(1500, seed=0)
    sig = {"y": ds.output, **ds.inputs}
    pool = candidate_terms("y", ["x1", "x2", "x3"], 3, 3, 3)
    P = regressor_matrix(pool, sig)
    rep = dedupe(pool, P)
    terms = [pool[i] for i in rep.kept]
    return P[:, list(rep.kept)], ds.output[3:], terms


def test_exact_structure_recovery(known_problem):
    P, y, terms = known_problem
    res = frols(P, y, terms, n_terms=40, criterion="bic")
    truth = {Term.parse(t) for t in KNOWN_TERMS}
    assert set(res.terms[:4]) == truth
    assert res.chosen_size == 4
    est = dict(zip(res.chosen_terms, res.theta))
    for t, v in zip(KNOWN_TERMS, KNOWN_THETA):
        assert est[Term.parse(t)] == pytest.approx(v, rel=0.02)
    # AIC (global minimum or first rise) picks 38 terms on this record: with ~450 candidates
    # the best spurious term's RSS drop is a max of ~450 chi2(1) draws (about 2 ln M = 12 in
    # units of sigma^2), far above AIC's penalty of 2 (and above BIC's ln N = 7.3 on some seeds).
    assert res.with_choice("aic", "min").chosen_size > 4
    assert res.with_choice("aic", "first_rise").chosen_size > 4


@pytest.mark.parametrize("seed", range(1, 6))
def test_first_four_err_terms_are_the_truth_across_seeds(seed):
    ds = known_structure_data(1500, seed=seed)
    pool = candidate_terms("y", ["x1", "x2", "x3"], 3, 3, 3)
    P = regressor_matrix(pool, {"y": ds.output, **ds.inputs})
    rep = dedupe(pool, P)
    res = frols(P[:, list(rep.kept)], ds.output[3:], [pool[i] for i in rep.kept], n_terms=8, criterion="bic")
    assert set(res.terms[:4]) == {Term.parse(t) for t in KNOWN_TERMS}
    assert 4 <= res.chosen_size <= 8  # BIC: 4 to 6 on seeds 1-5 (see the comment above)


def test_err_bounds_and_err_equals_rss_drop(known_problem):
    P, y, terms = known_problem
    res = frols(P, y, terms, n_terms=12)
    assert np.all(res.err >= 0) and np.all(res.err <= 1)
    assert res.cumulative_err[-1] <= 1 + 1e-12
    yy = y @ y
    prev = yy
    for n in range(1, 13):
        A = P[:, list(res.indices[:n])]
        theta, *_ = np.linalg.lstsq(A, y, rcond=None)
        rss = float(np.sum((y - A @ theta) ** 2))
        assert res.err[n - 1] == pytest.approx((prev - rss) / yy, rel=1e-7, abs=1e-12)
        assert res.sigma2[n - 1] == pytest.approx(rss / len(y), rel=1e-8)
        np.testing.assert_allclose(res.nested_parameters(n), theta, rtol=1e-7, atol=1e-10)
        prev = rss


def test_criteria_from_single_pass(known_problem):
    P, y, terms = known_problem
    res = frols(P, y, terms, n_terms=10)
    N = len(y)
    np.testing.assert_allclose(res.criteria["aic"], N * np.log(res.sigma2) + 2 * np.arange(1, 11))
    np.testing.assert_allclose(res.criteria["bic"], bic(res.sigma2, N))
    assert res.chosen_size == choose_size(aic(res.sigma2, N))
    assert set(res.criteria) == {"aic", "aicc", "bic", "fpe", "lilc"}


def test_first_rise_rule():
    assert choose_size(np.array([5.0, 3.0, 4.0, 1.0]), "first_rise") == 2
    assert choose_size(np.array([5.0, 3.0, 4.0, 1.0]), "min") == 4
    with pytest.raises(ValueError, match="unknown selection rule"):
        choose_size(np.array([1.0]), "last")


def test_zero_leading_entry_and_near_collinear_columns():
    rng = np.random.default_rng(1)
    N = 400
    a, b = rng.standard_normal(N), rng.standard_normal(N)
    a[0] = 0.0  # a Householder step with a careless sign choice breaks on this
    c = a + 1e-9 * rng.standard_normal(N)  # nearly collinear with a
    y = 2 * a - 3 * b
    res = frols(np.column_stack([a, b, c]), y, n_terms=3)
    # a and c are interchangeable to 1e-9: exactly one of them is chosen, with b; the other is
    # recognised as collinear and never chosen (no third, ill-conditioned term).
    assert len(res.indices) == 2 and 1 in res.indices and len({0, 2} & set(res.indices)) == 1
    assert "no independent candidate" in res.stop_reason or "orthogonal" in res.stop_reason
    est = dict(zip(res.indices, res.nested_parameters(2)))
    assert est[1] == pytest.approx(-3.0, rel=1e-6)
    assert est[res.indices[0] if res.indices[0] != 1 else res.indices[1]] == pytest.approx(2.0, rel=1e-6)


def test_identical_columns_raise():
    x = np.arange(10.0)
    with pytest.raises(ValueError, match="rank-deficient candidate matrix"):
        frols(np.column_stack([x, x]), x, n_terms=2)


def test_err_tol_stops_early(known_problem):
    P, y, terms = known_problem
    res = frols(P, y, terms, n_terms=40, err_tol=1e-3)
    assert len(res.indices) < 40 and 1 - res.cumulative_err[-1] < 1e-3


def test_bad_inputs():
    P = np.ones((10, 2))
    with pytest.raises(ValueError, match="mismatched lengths"):
        frols(P, np.ones(9))
    Pn = np.random.default_rng(0).standard_normal((10, 2))
    Pn[3, 1] = np.inf
    with pytest.raises(ValueError, match="non-finite value at row 3"):
        frols(Pn, np.ones(10))
    with pytest.raises(ValueError, match="unknown information criterion 'aik'"):
        frols(np.eye(3), np.ones(3), criterion="aik")


def test_reproducible(known_problem):
    P, y, terms = known_problem
    a, b = frols(P, y, terms), frols(P, y, terms)
    assert a.indices == b.indices
    assert np.array_equal(a.err, b.err) and np.array_equal(a.theta, b.theta)
