import numpy as np
import pytest

from workbench.narx import Cluster, Term, candidate_terms, parse_terms
from workbench.narx.candidates import input_lags, lagged_signals
from workbench.narx.model import PolynomialNARX
from workbench.narx.regressors import regressor_matrix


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
    with pytest.raises(ValueError, match="xlag has 3 entries for 2 inputs"):
        candidate_terms("y", ["x1", "x2"], 2, [1, [1], [2]], 2)


def test_lag_zero_term_parses_and_round_trips():
    t = Term.parse("x1(k)*y(k-1)")
    assert str(t) == "y(k-1)*x1(k)" and Term.parse(str(t)) == t
    assert Term.parse("x1(k)^2").factors[0].lag == 0 and t.max_lag == 1
    assert str(Term.parse("x1(k-0)")) == "x1(k)"  # explicit k-0 is the same factor


@pytest.mark.parametrize(
    "xlag, expected",
    [
        (3, {"u": [1, 2, 3], "w": [1, 2, 3]}),
        (0, {"u": [], "w": []}),
        ([0, 1, 2], {"u": [0, 1, 2], "w": [0, 1, 2]}),  # a flat list whose length is not the number of inputs
        ([[0, 1], 2], {"u": [0, 1], "w": [1, 2]}),
        ([[3], {"min": 0, "max": 1}], {"u": [3], "w": [0, 1]}),
        ({"u": [0], "w": {"min": 2, "max": 4}}, {"u": [0], "w": [2, 3, 4]}),
        ({"min": 0, "max": 2}, {"u": [0, 1, 2], "w": [0, 1, 2]}),
        ({"max": 2}, {"u": [1, 2], "w": [1, 2]}),
        ([np.int64(2), 1, 0], {"u": [0, 1, 2], "w": [0, 1, 2]}),
    ],
)
def test_documented_lag_syntax(xlag, expected):
    assert input_lags(["u", "w"], xlag) == expected


@pytest.mark.parametrize(
    "xlag, match",
    [
        ([0, 1], r"ambiguous xlag=\[0, 1\] for 2 input"),
        ("3", "string '3'"),
        ({"u": 1}, r"missing \['w'\]"),
        ({"u": 1, "w": 1, "v": 2}, r"unknown \['v'\]"),
        ([[-1, 0], 1], r"xlag of 'u': lags must be >= 0"),
        ([[1, 1], 1], "lags must be distinct"),
        ({"min": 3, "max": 1}, r"'max' \(1\) is smaller than 'min' \(3\)"),
        ({"min": 0}, "a lag range is"),
        ([1.5, [1]], "a lag spec is an int"),
        (True, r"got True \(bool\)"),
    ],
)
def test_bad_or_ambiguous_xlag_is_a_clear_error(xlag, match):
    with pytest.raises(ValueError, match=match):
        input_lags(["u", "w"], xlag)


def test_one_input_flat_list_of_one_is_ambiguous():
    with pytest.raises(ValueError, match="ambiguous"):
        candidate_terms("y", ["u"], 1, [2], 1)
    assert [str(t) for t in candidate_terms("y", ["u"], 1, [[2]], 1)] == ["1", "y(k-1)", "u(k-2)"]
    assert [str(t) for t in candidate_terms("y", ["u"], 1, [[0]], 1)] == ["1", "y(k-1)", "u(k)"]


@pytest.mark.parametrize(
    "ylag, match",
    [
        ("3", "got '3' \\(str\\)"),
        ([0, 1], "output lags start at 1"),
        ({"min": 0, "max": 2}, "output lags start at 1"),
        (-1, ">= 0"),
    ],
)
def test_bad_ylag_is_a_clear_error(ylag, match):
    with pytest.raises(ValueError, match=match):
        candidate_terms("y", ["u"], ylag, 1, 1)


def test_lag_zero_in_regressors_one_step_and_simulation_match_a_hand_recursion():
    """y(k) = 0.6 y(k-1) - 0.1 y(k-1)^2 + 0.5 u(k) + 0.2 u(k)*u(k-2) - 0.3 y(k-1)*u(k) + 0.05."""
    terms = [str(t) for t in candidate_terms("y", ["u"], 1, [[0, 2]], 2)]
    assert {"u(k)", "u(k)*u(k-2)", "y(k-1)*u(k)", "u(k)^2"} <= set(terms)
    model = PolynomialNARX(
        "y", ["u"], ["y(k-1)", "y(k-1)^2", "u(k)", "u(k)*u(k-2)", "y(k-1)*u(k)", "1"], [0.6, -0.1, 0.5, 0.2, -0.3, 0.05]
    )
    assert model.max_lag == 2
    rng = np.random.default_rng(4)
    u = rng.uniform(-1, 1, 300)
    y = np.zeros(300)
    y[:2] = [0.1, -0.2]
    for k in range(2, 300):
        y[k] = 0.6 * y[k - 1] - 0.1 * y[k - 1] ** 2 + 0.5 * u[k] + 0.2 * u[k] * u[k - 2] - 0.3 * y[k - 1] * u[k] + 0.05
    sim = model.simulate(u, y[:2])
    assert not sim.diverged
    np.testing.assert_allclose(sim.y, y, rtol=1e-13, atol=1e-15)
    # regressors: the u(k) column is the current sample
    P = regressor_matrix(model.terms, {"y": y, "u": u}, start=2)
    np.testing.assert_array_equal(P[:, 2], u[2:])
    np.testing.assert_array_equal(P[:, 4], y[1:-1] * u[2:])
    noisy = y + 1e-3 * rng.standard_normal(300)
    one = model.predict_one_step(u, noisy)
    k = np.arange(2, 300)
    ref = (
        0.6 * noisy[k - 1]
        - 0.1 * noisy[k - 1] ** 2
        + 0.5 * u[k]
        + 0.2 * u[k] * u[k - 2]
        - 0.3 * noisy[k - 1] * u[k]
        + 0.05
    )
    np.testing.assert_allclose(one[2:], ref, rtol=1e-13, atol=1e-15)
    batch, div = model.simulate_batch(np.stack([u, -u])[:, :, None], np.array([y[:2], y[:2]]))
    np.testing.assert_allclose(batch[0], y, rtol=1e-13, atol=1e-15)
    assert np.all(div == -1)


def test_static_model_with_only_lag_zero_inputs():
    """y(k) = 2 u(k) - u(k)^3: no output lag, one initial sample (max_lag >= 1) copied."""
    model = PolynomialNARX("y", ["u"], ["u(k)", "u(k)^3"], [2.0, -1.0])
    u = np.linspace(-1, 1, 50)
    sim = model.simulate(u, [7.0]).y
    assert sim[0] == 7.0
    np.testing.assert_allclose(sim[1:], 2 * u[1:] - u[1:] ** 3, rtol=1e-14)


def test_current_output_is_rejected_in_models():
    with pytest.raises(ValueError, match=r"current output y\(k\)"):
        PolynomialNARX("y", ["u"], ["y(k)"], [0.5])
