import json

import numpy as np
import pytest

from workbench.narx import PolynomialNARX, regressor_matrix


def _model():
    return PolynomialNARX(
        "y",
        ["x1", "x2"],
        ["y(k-1)", "y(k-2)", "x1(k-1)", "y(k-1)*x2(k-2)", "x1(k-3)^2", "1"],
        [1.2, -0.5, 0.3, -0.2, 0.1, 0.05],
    )


def _inputs(n=300, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-1, 1, n), np.sign(rng.standard_normal(n))])


def test_simulate_equals_hand_written_recursion():
    m, U = _model(), _inputs()
    y0 = [0.1, -0.2, 0.05]
    y = np.zeros(len(U))
    y[:3] = y0
    for k in range(3, len(U)):
        y[k] = (
            1.2 * y[k - 1]
            - 0.5 * y[k - 2]
            + 0.3 * U[k - 1, 0]
            - 0.2 * y[k - 1] * U[k - 2, 1]
            + 0.1 * U[k - 3, 0] ** 2
            + 0.05
        )
    res = m.simulate(U, y0)
    assert not res.diverged and res.diverged_at is None
    np.testing.assert_allclose(res.y, y, rtol=1e-13, atol=1e-13)
    yb, div = m.simulate_batch(np.stack([U, U]), np.array([y0, y0]))
    np.testing.assert_allclose(yb[1], y, rtol=1e-12, atol=1e-12)
    assert np.all(div == -1)


def test_predict_one_step_equals_regressor_matrix_times_theta():
    m, U = _model(), _inputs()
    y = m.simulate(U, [0, 0, 0]).y + 0.01 * np.random.default_rng(1).standard_normal(len(U))
    P = regressor_matrix(m.terms, {"y": y, "x1": U[:, 0], "x2": U[:, 1]}, start=3)
    yhat = m.predict_one_step(U, y)
    np.testing.assert_allclose(yhat[3:], P @ m.theta, rtol=1e-14)
    np.testing.assert_array_equal(yhat[:3], y[:3])


def test_divergence_is_flagged_not_raised():
    m = PolynomialNARX("y", ["x1"], ["y(k-1)^2", "1"], [2.0, 1.0])
    res = m.simulate(np.zeros((50, 1)), [1.0])
    assert res.diverged and res.diverged_at == 4  # 1, 3, 19, 723, 1045459 > 1e6
    assert np.all(np.isnan(res.y[4:])) and res.y[3] == 723.0
    lin = PolynomialNARX("y", ["x1"], ["y(k-1)"], [1.5])
    r2 = lin.simulate(np.zeros((200, 1)), [1.0], bound=1e3)
    assert r2.diverged and r2.diverged_at == int(np.ceil(np.log(1e3) / np.log(1.5)))


def test_json_round_trip_and_equation():
    m = _model()
    d = json.loads(json.dumps(m.to_dict()))
    m2 = PolynomialNARX.from_dict(d)
    assert m2.terms == m.terms and np.array_equal(m2.theta, m.theta)
    assert m.equation().startswith("y(k) = 0.05 + 1.2 y(k-1)") or "1.2 y(k-1)" in m.equation()
    assert "x_{1,k-3}^{2}" in m.equation(latex=True)
    with pytest.raises(ValueError, match="not a PolynomialNARX document"):
        PolynomialNARX.from_dict({"kind": "RBF"})
    with pytest.raises(ValueError, match="unsupported PolynomialNARX version 99"):
        PolynomialNARX.from_dict({**d, "version": 99})


def test_clusters_sum_parameters():
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "y(k-2)", "x1(k-1)*y(k-1)", "x1(k-2)*y(k-1)"], [0.5, 0.3, 0.1, -0.4])
    cl = {str(c): v for c, v in m.clusters().items()}
    assert cl == pytest.approx({"y": 0.8, "y*x1": -0.3})


def test_bad_model_definitions():
    with pytest.raises(ValueError, match="unknown signal"):
        PolynomialNARX("y", ["x1"], ["x2(k-1)"], [1.0])
    with pytest.raises(ValueError, match="2 terms but 1 parameters"):
        PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [1.0])
    with pytest.raises(ValueError, match="current output"):
        PolynomialNARX("y", ["x1"], ["y(k)"], [1.0])
    with pytest.raises(ValueError, match="theta\\[0\\] is not finite"):
        PolynomialNARX("y", ["x1"], ["y(k-1)"], [np.nan])
    m = _model()
    U = _inputs()
    U[7, 1] = np.inf
    with pytest.raises(ValueError, match="input 'x2' has a non-finite value at row 7"):
        m.simulate(U, [0, 0, 0])
    with pytest.raises(ValueError, match="needs 3 initial conditions"):
        m.simulate(_inputs(), [0.0])


def test_direct_feedthrough_input_reads_u_k():
    """A lag-0 input factor u(k) enters y(k) itself (hand-written recursion)."""
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k)", "y(k-2)*x1(k)", "x1(k-1)^2"], [0.5, 1.0, 0.1, -0.3])
    U = _inputs(400, seed=4)[:, :1]
    y = np.zeros(len(U))
    y[:2] = [0.2, -0.1]
    for k in range(2, len(U)):
        y[k] = 0.5 * y[k - 1] + U[k, 0] + 0.1 * y[k - 2] * U[k, 0] - 0.3 * U[k - 1, 0] ** 2
    np.testing.assert_allclose(m.simulate(U, y[:2]).y, y, rtol=1e-13, atol=1e-13)
    yb, _ = m.simulate_batch(U[None], y[None, :2])
    np.testing.assert_allclose(yb[0], y, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("block", [1, 2, 5, 64, 1024])
def test_free_run_blocks_do_not_change_the_result(block, monkeypatch):
    """The recursion runs over blocks of input parts, reading y(k-1..k-ny) across them: any block size
    gives the same bits, and a divergence inside a later block is located exactly."""
    m, U = _model(), _inputs(300)
    y0 = [0.1, -0.2, 0.05]
    ref = m.simulate(U, y0)
    div = PolynomialNARX("y", ["x1"], ["y(k-1)^2", "1"], [2.0, 1.0])
    ref_div = div.simulate(np.zeros((50, 1)), [1.0])
    monkeypatch.setattr(PolynomialNARX, "_block_size", lambda self, N: block)
    np.testing.assert_array_equal(_model().simulate(U, y0).y, ref.y)
    d = PolynomialNARX("y", ["x1"], ["y(k-1)^2", "1"], [2.0, 1.0]).simulate(np.zeros((50, 1)), [1.0])
    assert d.diverged_at == ref_div.diverged_at == 4
    np.testing.assert_array_equal(d.y, ref_div.y)


def test_overflow_inside_a_power_is_a_divergence():
    m = PolynomialNARX("y", ["x1"], ["y(k-1)^9"], [1.0])
    res = m.simulate(np.zeros((20, 1)), [1e40], bound=np.inf)  # (1e40)^9 overflows a float
    assert res.diverged and res.diverged_at == 1 and np.all(np.isnan(res.y[1:]))


def test_free_run_working_memory_per_sample():
    """Issue 16: the free run needs <= 24 B/sample beyond its (8 B/sample) output array."""
    import tracemalloc

    m = PolynomialNARX("y", ["x", "phi"], ["y(k-1)", "phi(k-1)", "x(k-1)^3", "1"], [0.9, 0.5, 0.25, 0.75])
    N = 400_000
    k = np.arange(N)
    U = np.column_stack([np.sin(2e-4 * k), np.sign(np.cos(2e-4 * k))])
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        sim = m.simulate(U, [0.0])
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert not sim.diverged
    assert peak / N <= 8 + 24, peak / N
