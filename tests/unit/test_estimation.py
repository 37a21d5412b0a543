import numpy as np
import pytest

from workbench.narx import Term, fit_narx, least_squares
from workbench.systems.examples import narmax_coloured_noise

TERMS = [Term.parse("y(k-1)"), Term.parse("x1(k-1)")]


def test_els_removes_the_bias_of_ls_on_coloured_noise():
    ds = narmax_coloured_noise(3000, seed=0)
    sig = {"y": ds.output, "x1": ds.inputs["x1"]}
    ls, _ = fit_narx(TERMS, sig, "y", ["x1"], estimator="ls")
    els, res = fit_narx(TERMS, sig, "y", ["x1"], estimator="els", n_noise_terms=2, max_iter=50)
    # truth: a = 0.5 (y(k-1)), b = 1.0; noise 0.8 e(k-1)
    assert ls.theta[0] - 0.5 > 0.07  # LS bias: 0.598 on this record
    assert abs(els.theta[0] - 0.5) < 0.02  # ELS: 0.51
    assert res.noise_terms[0] == Term.parse("e(k-1)")
    assert res.noise_theta[0] == pytest.approx(0.8, abs=0.06)
    assert els.noise_terms and not ls.noise_terms
    # the noise part is dropped in simulation: simulate equals the process-only recursion
    sim = els.simulate(ds.input_matrix, ds.output[:1]).y
    y = np.zeros(len(ds))
    y[0] = ds.output[0]
    for k in range(1, len(ds)):
        y[k] = els.theta[0] * y[k - 1] + els.theta[1] * ds.inputs["x1"][k - 1]
    np.testing.assert_allclose(sim, y, rtol=1e-12, atol=1e-12)


def test_least_squares_rank_deficient_names_column():
    x = np.arange(10.0)
    with pytest.raises(ValueError, match=r"rank-deficient regressor matrix \(rank 1 of 2\): dependent a"):
        least_squares(np.column_stack([x, 2 * x]), x, terms=["a", "b"])  # pivoting keeps the larger b


def test_least_squares_exact():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((50, 3))
    th = np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(least_squares(A, A @ th), th, rtol=1e-12)
    with pytest.raises(ValueError, match="too few samples"):
        least_squares(A[:2], (A @ th)[:2])
