import pytest

from workbench.narx import Cluster, Term, candidate_terms, parse_terms
from workbench.narx.candidates import lagged_signals


def test_parse_round_trip_and_canonical_order():
    t = Term.parse("x2(k-1)*y(k-1)")
    assert str(t) == "y(k-1)*x2(k-1)"
    assert Term.parse(str(t)) == t
    assert hash(t) == hash(Term.parse("y(k-1)*x2(k-1)"))
    assert str(Term.parse("x1(k-2)*x1(k-2)")) == "x1(k-2)^2"
    assert str(Term.parse("1")) == "1" and Term.parse("1").is_constant


def test_properties():
    t = Term.parse("y(k-1)*y(k-2)*x3(k-1)")
    assert t.degree == 3 and t.max_lag == 2
    assert t.signals == frozenset({"y", "x3"})
    assert t.cluster == Cluster.parse("y^2*x3")
    assert str(t.cluster) == "y^2*x3"
    assert Term.parse("x1(k-1)^2").cluster == Cluster((("x1", 2),))
    assert Term.parse("y(k-1)*x2(k-1)").unit_delayed and not t.unit_delayed
    assert Term.parse("e(k-1)*y(k-2)").signals == frozenset({"e", "y"})  # residual terms share the type


@pytest.mark.parametrize("bad", ["", "y", "y(k+1)", "y(k-1)*", "y(k-1)^0", "3y(k-1)", "y(k-a)", "y(k-1)**2"])
def test_malformed_terms_raise_value_error(bad):
    with pytest.raises(ValueError):
        Term.parse(bad)


def test_duplicate_terms_rejected():
    with pytest.raises(ValueError, match="duplicate term 'y\\(k-1\\)'"):
        parse_terms(["y(k-1)", "y(k-1)"])


def test_paper_pool_has_455_terms_and_35_clusters():
    pool = candidate_terms("y", ["x1", "x2", "x3"], ylag=3, xlag=3, degree=3)
    assert len(pool) == 455
    assert len(set(pool)) == 455
    assert len({t.cluster for t in pool}) == 35
    assert pool[0].is_constant and str(pool[1]) == "y(k-1)"
    assert pool == candidate_terms("y", ["x1", "x2", "x3"], ylag=3, xlag=3, degree=3)  # deterministic


def test_per_input_lags():
    base = lagged_signals("y", ["x1", "x2"], 2, [1, [1, 3]])
    assert [str(f) for f in base] == ["y(k-1)", "y(k-2)", "x1(k-1)", "x2(k-1)", "x2(k-3)"]
    pool = candidate_terms("y", ["x1", "x2"], 2, [1, [1, 3]], 2, constant=False)
    assert len(pool) == 5 + 15  # degree 1: 5, degree 2: C(5+1, 2)
    with pytest.raises(ValueError, match="xlag has 1 entries for 2 inputs"):
        candidate_terms("y", ["x1", "x2"], 2, [1], 2)
