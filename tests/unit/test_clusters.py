"""Cluster lags (every lag combination of the genuine clusters) and the sign² ≡ 1 reduction."""

import numpy as np
import pytest

from workbench.narx import (
    Cluster,
    PolynomialNARX,
    Term,
    candidate_terms,
    frols,
    regressor_matrix,
)
from workbench.narx.clusters import (
    check_plus_minus_one,
    cluster_coefficients,
    cluster_evolution,
    clusters_of,
    lagged_terms,
    plus_minus_one_signals,
    reduce_clusters,
    reduce_model,
    reduce_terms,
    sign_reduce_cluster,
    sign_reduce_term,
    unit_delayed_terms,
)
from workbench.narx.regressors import dedupe

GENUINE = [Cluster.parse(s) for s in ("1", "y", "x1", "x3", "x2*x1", "y*x2*x3")]  # the paper's six


@pytest.mark.parametrize("ylag, xlag", [(1, 1), (2, 3), (3, 3), (3, 2)])
def test_lagged_terms_are_the_pool_terms_of_the_clusters(ylag, xlag):
    pool = candidate_terms("y", ["x1", "x2", "x3"], ylag, xlag, 3)
    got = lagged_terms(GENUINE, ylag, xlag)
    assert len(got) == len(set(got))
    assert set(got) == {t for t in pool if t.cluster in set(GENUINE)}


def test_lagged_terms_counts_and_order():
    """Ω_{y x2 x3} with three lags each: 27 terms; Ω_{x1 x2}: 9; Ω_y, Ω_x1, Ω_x3: 3; Ω_0: 1 -> 46."""
    got = lagged_terms(GENUINE, 3, 3)
    assert len(got) == 1 + 3 + 3 + 3 + 9 + 27
    # per cluster, in the order given, the unit-delayed term first
    firsts = [next(t for t in got if t.cluster == c) for c in GENUINE]
    assert firsts == unit_delayed_terms(GENUINE)
    assert lagged_terms([Cluster.parse("x1^2")], 1, 2) == [
        Term.parse(s) for s in ("x1(k-1)^2", "x1(k-1)*x1(k-2)", "x1(k-2)^2")
    ]
    assert lagged_terms(GENUINE, 1, 1) == unit_delayed_terms(GENUINE)  # lags: unit == lags: all at lag 1


def test_lagged_terms_per_input_lags_and_errors():
    got = lagged_terms([Cluster.parse("y*x2")], [1, 3], {"x2": 2})
    assert [str(t) for t in got] == ["y(k-1)*x2(k-1)", "y(k-1)*x2(k-2)", "y(k-3)*x2(k-1)", "y(k-3)*x2(k-2)"]
    with pytest.raises(ValueError, match="xlag has no entry for input 'x2'"):
        lagged_terms([Cluster.parse("x2")], 1, {"x1": 1})
    with pytest.raises(ValueError, match="maximum lag must be >= 1"):
        lagged_terms([Cluster.parse("y")], 0, 1)
    with pytest.raises(ValueError, match="distinct integers"):
        lagged_terms([Cluster.parse("x1")], 1, [2, 2])


# -- sign² ≡ 1 ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "text, reduced",
    [
        ("x2(k-1)*x3(k-1)^2", "x2(k-1)"),
        ("x2*x3^2", None),  # cluster below
        ("x3(k-1)^3", "x3(k-1)"),
        ("x3(k-2)^2", "1"),
        ("y(k-1)*x3(k-1)*x3(k-2)", "y(k-1)*x3(k-1)*x3(k-2)"),  # different lags: not reducible
        ("x1(k-1)^2*x3(k-1)", "x1(k-1)^2*x3(k-1)"),  # only the ±1 signal is reduced
    ],
)
def test_sign_reduce_term(text, reduced):
    if reduced is None:
        assert sign_reduce_cluster(Cluster.parse(text), ["x3"]) == Cluster.parse("x2")
        return
    assert sign_reduce_term(Term.parse(text), ["x3"]) == Term.parse(reduced)


def test_sign_reduce_cluster_and_report():
    cl = [Cluster.parse(s) for s in ("x2", "x2*x3^2", "x3^3", "y*x3^2", "x3^2", "x1^2")]
    rep = reduce_clusters(cl, ["x3"])
    assert rep.kept == tuple(Cluster.parse(s) for s in ("x2", "x3", "y", "1", "x1^2"))
    assert (Cluster.parse("x2*x3^2"), Cluster.parse("x2")) in rep.mapping
    assert rep.merged == ((Cluster.parse("x2*x3^2"), Cluster.parse("x2")),)
    assert rep.to_dict()["mapping"][0] == ["x2*x3^2", "x2"]


def test_reduce_terms_keeps_the_simplest_representative():
    terms = [Term.parse(s) for s in ("x2(k-1)*x3(k-1)^2", "x2(k-1)", "x3(k-1)^3", "y(k-1)")]
    rep = reduce_terms(terms, ["x3"])
    assert rep.kept == tuple(Term.parse(s) for s in ("x2(k-1)", "x3(k-1)", "y(k-1)"))
    assert (Term.parse("x2(k-1)"), Term.parse("x2(k-1)")) in rep.merged


def test_reduction_agrees_with_dedupe_on_plus_minus_one_data():
    """On ±1 data the reduced term's column equals the original's: the same pairs dedupe finds."""
    rng = np.random.default_rng(0)
    sig = {"y": rng.standard_normal(300), "x2": rng.standard_normal(300), "x3": np.sign(rng.standard_normal(300))}
    assert plus_minus_one_signals(sig) == ("x3",)
    pool = candidate_terms("y", ["x2", "x3"], 1, 2, 3)
    P = regressor_matrix(pool, sig, start=2)
    for t in pool:
        r = sign_reduce_term(t, ["x3"])
        np.testing.assert_array_equal(regressor_matrix([t], sig, start=2), regressor_matrix([r], sig, start=2))
    rep = reduce_terms(pool, ["x3"])
    assert len(rep.kept) == len(dedupe(pool, P).kept)


def test_reduce_model_merges_parameters_and_simulates_identically():
    rng = np.random.default_rng(1)
    U = np.column_stack([rng.uniform(-1, 1, 400), np.sign(rng.standard_normal(400))])
    m = PolynomialNARX(
        "y", ["x2", "x3"], ["y(k-1)", "x2(k-1)", "x2(k-1)*x3(k-1)^2", "y(k-1)*x3(k-1)^3"], [0.5, 0.2, 0.3, -0.1]
    )
    red, rep = reduce_model(m, ["x3"])
    assert [str(t) for t in red.terms] == ["y(k-1)", "x2(k-1)", "y(k-1)*x3(k-1)"]
    np.testing.assert_allclose(red.theta, [0.5, 0.5, -0.1])
    np.testing.assert_allclose(red.simulate(U, [0.0]).y, m.simulate(U, [0.0]).y, rtol=1e-13, atol=1e-15)
    assert ("x2(k-1)*x3(k-1)^2", "x2(k-1)") in [tuple(p) for p in rep.to_dict()["mapping"]]
    with pytest.raises(ValueError, match="not inputs of the model"):
        reduce_model(m, ["v"])


def test_sign_of_zero_is_refused():
    """sign(0) = 0 breaks sign² ≡ 1 (tests/reliability/test_numerical_edges.py): the check names it."""
    x = np.repeat(np.sin(np.linspace(0, 6 * np.pi, 50)), 2)
    phi = np.sign(np.diff(x, prepend=x[0]))
    assert plus_minus_one_signals({"x3": phi}) == ()
    with pytest.raises(ValueError, match=r"'x3' is declared ±1 but has the value 0.0"):
        check_plus_minus_one({"x3": phi}, ["x3"])
    with pytest.raises(ValueError, match="not among the signals"):
        check_plus_minus_one({"x3": phi}, ["x4"])
    check_plus_minus_one({"x3": np.array([1.0, -1.0, 1.0])}, ["x3"])


def test_cluster_evolution_under_reduction():
    """x2(k-1)*x3(k-1)*x3(k-2) belongs to Ω_{x2 x3^2}, which at steady state (x̄3² = 1) is Ω_{x2}:
    with pm1 its coefficient is added to Σ_{x2}."""
    terms = [Term.parse(s) for s in ("y(k-1)", "x2(k-1)", "x2(k-1)*x3(k-1)*x3(k-2)")]
    theta = [0.5, 0.2, 0.3]
    assert cluster_coefficients(terms, theta)[Cluster.parse("x2*x3^2")] == pytest.approx(0.3)
    red = cluster_coefficients(terms, theta, ["x3"])
    assert red == {Cluster.parse("y"): 0.5, Cluster.parse("x2"): pytest.approx(0.5)}
    assert clusters_of(terms, ["x3"]) == [Cluster.parse("x2"), Cluster.parse("y")]  # by degree, then name
    rng = np.random.default_rng(2)
    n = 800
    x2 = rng.standard_normal(n)
    x3 = np.sign(np.convolve(rng.standard_normal(n), np.ones(20) / 20, mode="same"))
    y = PolynomialNARX("y", ["x2", "x3"], terms, theta).simulate(np.column_stack([x2, x3]), [0.0, 0.0]).y
    y = y + 0.01 * rng.standard_normal(n)
    sig = {"y": y, "x2": x2, "x3": x3}
    P = regressor_matrix(terms, sig, start=2)
    sel = frols(P, y[2:], terms, n_terms=3)
    plain = cluster_evolution(sel)
    reduced = cluster_evolution(sel, pm1=["x3"])
    assert Cluster.parse("x2*x3^2") in plain.clusters
    assert Cluster.parse("x2*x3^2") not in reduced.clusters
    i = reduced.clusters.index(Cluster.parse("x2"))
    assert reduced.history[-1, i] == pytest.approx(0.5, abs=0.02)
