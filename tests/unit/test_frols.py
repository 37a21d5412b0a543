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


def _reference_frols(P, y, n_terms, collinear_tol=1e-10):
    """Textbook FROLS (Billings 2013, sec. 3.2): at every step orthogonalise *every* remaining
    column against the selected orthogonal vectors (modified Gram–Schmidt, from scratch) and
    take the largest ERR. Returns the selected columns, ERRs and unit upper-triangular A."""
    yy = y @ y
    W, sel, err, A = [], [], [], np.eye(n_terms)
    for s in range(n_terms):
        best, best_err, best_w = None, -1.0, None
        for j in range(P.shape[1]):
            if j in sel:
                continue
            w = P[:, j].copy()
            for wt in W:
                w -= (wt @ w) / (wt @ wt) * wt
            if w @ w <= collinear_tol * (P[:, j] @ P[:, j]):
                continue
            e = (w @ y) ** 2 / ((w @ w) * yy)
            if e > best_err:
                best, best_err, best_w = j, e, w
        for t, wt in enumerate(W):
            A[t, s] = (wt @ P[:, best]) / (wt @ wt)
        sel.append(best)
        err.append(best_err)
        W.append(best_w)
    return sel, np.array(err), A


def test_matches_a_textbook_reference_implementation(known_problem):
    P, y, terms = known_problem
    n = 15
    sel_ref, err_ref, A_ref = _reference_frols(P, y, n)
    res = frols(P, y, terms, n_terms=n)
    assert list(res.indices) == sel_ref
    np.testing.assert_allclose(res.err, err_ref, rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(res.triangular, A_ref, rtol=1e-8, atol=1e-10)
    # parameters of every nested model by back-substitution = least squares on the columns
    for k in (1, 4, n):
        theta, *_ = np.linalg.lstsq(P[:, sel_ref[:k]], y, rcond=None)
        np.testing.assert_allclose(res.nested_parameters(k), theta, rtol=1e-8, atol=1e-12)
    np.testing.assert_array_equal(res.theta, res.nested_parameters(res.chosen_size))


def test_column_subset_equals_the_copied_submatrix():
    """``columns`` (indices or mask) selects candidates without copying P: same result as
    passing P[:, columns]; C- and Fortran-ordered matrices agree."""
    ds = known_structure_data(600, seed=2)
    pool = candidate_terms("y", ["x1", "x2", "x3"], 2, 2, 2)
    P = regressor_matrix(pool, {"y": ds.output, **ds.inputs})
    y = ds.output[2:]
    rep = dedupe(pool, P)
    kept = list(rep.kept)
    terms = [pool[i] for i in kept]
    ref = frols(np.asfortranarray(P[:, kept]), y, terms, n_terms=10)
    mask = np.zeros(P.shape[1], dtype=bool)
    mask[kept] = True
    for cols in (kept, mask):
        for mat in (P, np.ascontiguousarray(P)):
            res = frols(mat, y, terms, n_terms=10, columns=cols)
            assert res.indices == ref.indices and res.chosen_size == ref.chosen_size
            np.testing.assert_allclose(res.err, ref.err, rtol=1e-12, atol=1e-16)
            np.testing.assert_allclose(res.theta, ref.theta, rtol=1e-9)
    with pytest.raises(ValueError, match="rank-deficient"):
        frols(P, y, pool, n_terms=5)  # the duplicates are still in the full matrix
    with pytest.raises(ValueError, match="distinct indices"):
        frols(P, y, columns=[0, 0])
    with pytest.raises(ValueError, match="2 terms for 3 candidate columns"):
        frols(P, y, terms[:2], columns=[0, 1, 2])


def test_non_finite_value_is_located_in_a_column_subset():
    P = np.random.default_rng(0).standard_normal((20, 4))
    P[7, 2] = np.nan
    with pytest.raises(ValueError, match="candidate 'column 1' has a non-finite value at row 7"):
        frols(P, np.ones(20), columns=[0, 2])
    frols(P, np.ones(20), columns=[0, 1, 3])  # the bad column is not a candidate


def test_dedupe_exact_groups_without_hashing():
    rng = np.random.default_rng(3)
    a, b = rng.standard_normal(500), rng.standard_normal(500)
    near = a.copy()
    near[123] = np.nextafter(near[123], np.inf)  # differs in one bit: not a duplicate
    zero = np.zeros(500)
    negzero = -zero  # equal values (-0.0 == 0.0): a duplicate
    P = np.column_stack([a, b, a, near, zero, negzero, b * 1.0, a])
    terms = [Term.parse(f"c{j}(k)") for j in range(P.shape[1])]
    rep = dedupe(terms, P)
    assert rep.kept == (0, 1, 3, 4)
    assert [(str(r), str(k)) for r, k in rep.removed] == [
        ("c2(k)", "c0(k)"),
        ("c5(k)", "c4(k)"),
        ("c6(k)", "c1(k)"),
        ("c7(k)", "c0(k)"),
    ]
    sub = dedupe([terms[i] for i in (3, 7, 0)], P, columns=[3, 7, 0])
    assert sub.kept == (0, 1) and str(sub.removed[0][0]) == "c0(k)"


def test_peak_memory_of_a_fit_is_below_the_candidate_matrix():
    """Issue 16: no full-matrix copies (before: 2.2x the candidate matrix on top of it)."""
    import tracemalloc

    rng = np.random.default_rng(0)
    N, M = 20_000, 300
    P = np.asfortranarray(rng.standard_normal((N, M)))
    y = P[:, :5] @ np.arange(1.0, 6.0) + 0.1 * rng.standard_normal(N)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        res = frols(P, y, n_terms=40)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert set(res.indices[:5]) == set(range(5))
    assert peak <= 0.5 * P.nbytes, peak / P.nbytes


@pytest.mark.parametrize("tiny", [1e-170, 1e-300, 1e170])
def test_columns_whose_norm_under_or_overflows(tiny):
    """A column of 1e-170 has a norm² that underflows to 0 (1e170: overflows to inf): it is
    neither zero nor non-finite, so FROLS equilibrates it exactly and still finds the model."""
    rng = np.random.default_rng(5)
    a, b = rng.standard_normal(300), rng.standard_normal(300)
    P = np.column_stack([b, tiny * a, b + 0.3 * rng.standard_normal(300)])
    y = tiny * (3.0 * a + 0.5 * b)  # = 3·P[:, 1] + (0.5·tiny)·P[:, 0]
    res = frols(P, y, n_terms=3, criterion="bic")
    assert set(res.indices[:2]) == {0, 1} and res.cumulative_err[1] == pytest.approx(1.0, abs=1e-12)
    est = dict(zip(res.indices[:2], res.theta))
    assert res.chosen_size == 2
    assert est[0] == pytest.approx(0.5 * tiny, rel=1e-10)
    assert est[1] == pytest.approx(3.0, rel=1e-10)


def test_a_tie_within_rounding_goes_to_the_first_candidate_not_to_a_denormal_multiple():
    """Column 3 is 2.2e-311 × column 2 (a denormal multiple): both explain y equally; ERR ties up to
    rounding, and the first candidate wins, so the parameters stay finite (hypothesis found the case
    where rounding favoured the denormal column and θ overflowed to inf)."""
    c2 = np.array([-1.0, 1.0, 1.0, -1.0, 0.0])
    P = np.column_stack(
        [
            [0.1257, -0.1321, 0.6404, 0.1049, -0.5357],
            [0.3616, 1.304, 0.9471, -0.7037, -1.2654],
            c2,
            2.22507386e-311 * c2,
        ]
    )
    y = np.array([-0.3163, 0.4116, 1.0425, -0.1285, 1.3665])
    sel = frols(P, y, n_terms=4, criterion="aic", check_duplicates=False)
    idx = list(sel.indices)
    assert 2 in idx and (3 not in idx or idx.index(2) < idx.index(3))  # the normal column first
    assert np.all(np.isfinite(sel.theta))


def test_a_subnormal_column_is_not_a_candidate():
    """A column of ±4.9e-324 (the smallest subnormal) has no significant bits left and its least-squares
    parameter would overflow: FROLS treats it as a zero column (hypothesis found θ = -inf here)."""
    P = np.column_stack([[0.1257, -0.1321, 0.6404, 0.1049, -0.5357], [0.0, -0.0, 5e-324, 0.0, -5e-324]])
    y = np.array([0.9471, -0.7037, -1.2654, -0.6233, 0.0413])
    sel = frols(P, y, n_terms=2, criterion="aic", check_duplicates=False)
    assert list(sel.indices) == [0] and np.all(np.isfinite(sel.theta))
    np.testing.assert_allclose(sel.theta, [P[:, 0] @ y / (P[:, 0] @ P[:, 0])], rtol=1e-12)  # one-column LS
