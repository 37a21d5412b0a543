import numpy as np
import pytest

from workbench.narx import Term, candidate_terms, dedupe, regressor_matrix


def test_regressor_matrix_matches_explicit_loop():
    rng = np.random.default_rng(3)
    sig = {"y": rng.standard_normal(50), "x1": rng.standard_normal(50), "x2": np.sign(rng.standard_normal(50))}
    terms = candidate_terms("y", ["x1", "x2"], 2, 3, 3)
    P = regressor_matrix(terms, sig)
    assert P.shape == (47, len(terms))
    for j, t in enumerate(terms):
        for i, k in enumerate(range(3, 50)):
            v = 1.0
            for f in t.factors:
                v *= sig[f.signal][k - f.lag] ** f.power
            assert P[i, j] == pytest.approx(v, rel=1e-14, abs=1e-14)


def test_dedupe_removes_sign_squared():
    rng = np.random.default_rng(0)
    sig = {"y": rng.standard_normal(200), "x3": np.sign(rng.standard_normal(200))}
    terms = candidate_terms("y", ["x3"], 1, 1, 3)
    rep = dedupe(terms, regressor_matrix(terms, sig))
    removed = {str(a): str(b) for a, b in rep.removed}
    assert removed["y(k-1)*x3(k-1)^2"] == "y(k-1)"
    assert removed["x3(k-1)^2"] == "1"
    assert removed["x3(k-1)^3"] == "x3(k-1)"
    assert len(rep.kept) + len(rep.removed) == len(terms)


def test_bad_input_messages():
    good = {"y": np.zeros(10), "x1": np.zeros(10)}
    with pytest.raises(ValueError, match="mismatched lengths"):
        regressor_matrix([Term.parse("y(k-1)")], {"y": np.zeros(10), "x1": np.zeros(9)})
    bad = np.zeros(10)
    bad[4] = np.nan
    with pytest.raises(ValueError, match="signal 'x1' has a non-finite value .* at row 4"):
        regressor_matrix([Term.parse("y(k-1)")], {"y": np.zeros(10), "x1": bad})
    with pytest.raises(ValueError, match="unknown signal 'x9'"):
        regressor_matrix([Term.parse("x9(k-1)")], good)
    with pytest.raises(ValueError, match="too few samples"):
        regressor_matrix([Term.parse("y(k-12)")], good)
