"""The compiled free run (docs/design.md, "The compiled free run") against plain sample-by-sample Python
recursions written from the terms: models with sign(Δy), |Δy|, powers, a direct feedthrough and an
input-only part; the divergence index located by hand; noise-free data reproduced exactly and its
structure recovered by ``sem``; the sensitivity recursion against its own loop; sem's subset LS against
numpy's; one compilation for every structure; ``import workbench.narx`` without numba."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from workbench.narx import PolynomialNARX, Term, candidate_terms
from workbench.narx.freerun import recursion_tables, run_recursion, run_recursion_error, solve_sensitivities
from workbench.narx.sem import sem_select
from workbench.narx.sensitivity import SensitivityKernel

#: every kind of factor: y powers, sign(Δy) (also squared), |Δy| at two lags, inputs at lag 0 and 2
TERMS = [
    "1",
    "y(k-1)",
    "y(k-3)",
    "y(k-1)^2*x1(k)",
    "y(k-2)*x2(k-2)",
    "sign_dy(k-1)",
    "sign_dy(k-2)^2*x1(k-1)",
    "abs_dy(k-1)*y(k-1)",
    "abs_dy(k-2)^3",
    "x1(k-1)*x2(k)",
    "x2(k-1)^2",
]
THETA = [0.01, 0.9, -0.2, -0.05, 0.1, 0.02, -0.03, -0.4, 0.5, 0.3, -0.1]


def _sign(d: float) -> float:
    return 1.0 if d > 0 else (-1.0 if d < 0 else 0.0)


def _python_free_run(u: np.ndarray, y0: list[float], bound: float = 1e6) -> tuple[np.ndarray, int]:
    """TERMS written out by hand, one sample at a time (sign(0) = 0); (y, index of divergence or -1)."""
    n = u.shape[0]
    y = np.full(n, np.nan)
    y[:3] = y0
    x1, x2 = u[:, 0], u[:, 1]
    for k in range(3, n):
        d1, d2 = y[k - 1] - y[k - 2], y[k - 2] - y[k - 3]
        parts = [
            1.0,
            y[k - 1],
            y[k - 3],
            y[k - 1] ** 2 * x1[k],
            y[k - 2] * x2[k - 2],
            _sign(d1),
            _sign(d2) ** 2 * x1[k - 1],
            abs(d1) * y[k - 1],
            abs(d2) ** 3,
            x1[k - 1] * x2[k],
            x2[k - 1] ** 2,
        ]
        v = sum(t * p for t, p in zip(THETA, parts))
        if not abs(v) <= bound:
            return y, k
        y[k] = v
    return y, -1


def _inputs(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((n + 10, 2))
    return np.column_stack([np.convolve(w[:, i], np.ones(10) / 10, mode="valid")[:n] for i in range(2)])


@pytest.fixture(scope="module")
def model() -> PolynomialNARX:
    return PolynomialNARX("y", ["x1", "x2"], TERMS, THETA)


@pytest.mark.parametrize("block", [1, 7, 1024, 100_000])
def test_free_run_equals_the_python_recursion(model, block, monkeypatch):
    u = _inputs(4000, 0)
    y0 = [0.0, 0.02, -0.01]
    ref, at = _python_free_run(u, y0)
    assert at == -1 and np.all(np.abs(np.diff(ref)) > 0)  # bounded, and both signs of Δy occur
    assert np.any(np.diff(ref) < 0) and np.any(np.diff(ref) > 0)
    monkeypatch.setattr(PolynomialNARX, "_block_size", lambda self, N: block)
    sim = model.simulate(u, y0)
    np.testing.assert_allclose(sim.y, ref, rtol=1e-12, atol=1e-12 * np.max(np.abs(ref)))
    yb, div = model.simulate_batch(np.stack([u, u[::-1].copy()]), np.array([y0, y0]))
    assert div.tolist() == [-1, -1]
    np.testing.assert_array_equal(yb[0], sim.y)
    np.testing.assert_array_equal(yb[1], model.simulate(u[::-1], y0).y)


def test_sign_of_a_zero_increment_is_zero():
    """A constant history: sign(Δy) = 0 and |Δy| = 0, so only the y(k-1) term acts (y stays at y0·0.5^k)."""
    m = PolynomialNARX("y", [], ["y(k-1)", "sign_dy(k-1)", "abs_dy(k-1)"], [0.5, 3.0, 7.0])
    sim = m.simulate(np.zeros((4, 0)), [1.0, 1.0])
    d = 1.0 - 1.0
    assert sim.y[2] == 0.5 * 1.0 + 3.0 * 0.0 + 7.0 * abs(d)  # sign(0) = 0
    assert sim.y[3] == 0.5 * sim.y[2] + 3.0 * _sign(sim.y[2] - 1.0) + 7.0 * abs(sim.y[2] - 1.0)


def test_divergence_index_is_the_first_sample_beyond_the_bound(model):
    """y(k) = 2 y(k-1) from 1: 2^k first exceeds 1000 at k = 10; every free run reports sample 10, NaN from it."""
    m = PolynomialNARX("y", ["x1"], ["y(k-1)"], [2.0])
    u = np.zeros((30, 1))
    sim = m.simulate(u, [1.0], bound=1000.0)
    assert sim.diverged and sim.diverged_at == 10
    np.testing.assert_array_equal(sim.y[:10], 2.0 ** np.arange(10))
    assert np.all(np.isnan(sim.y[10:]))
    yb, div = m.simulate_batch(np.stack([u, u]), np.array([[1.0], [0.001]]), bound=1000.0)
    assert div.tolist() == [10, 20]  # 0.001·2^20 = 1048.6 > 1000 >= 0.001·2^19
    k = SensitivityKernel.from_model(m)
    X = k.input_parts(u)
    assert k.run(m.theta, X, [1.0], bound=1000.0).diverged_at == 10
    record = np.r_[1.0, np.zeros(29)]  # y(0) = 1 starts the free run
    assert k.free_run_error(m.theta, X, record, 1, 1000.0) == (float("inf"), None)
    sse, y_free = k.free_run_error(m.theta, X, record, 1, 1e10)  # bounded: 2^29 < 1e10
    assert sse == float(np.sum(4.0 ** np.arange(1, 30))) and y_free[29] == 2.0**29
    u_big = _inputs(200, 1) * 50.0  # the full model driven hard: the Python recursion locates the sample
    ref, at = _python_free_run(u_big, [0.0, 0.1, 0.2], bound=1e3)
    assert at > 3
    assert model.simulate(u_big, [0.0, 0.1, 0.2], bound=1e3).diverged_at == at


def test_a_non_finite_value_is_a_divergence():
    """(1e200)² overflows to inf under an infinite bound (capped at the largest float): diverged at sample 1."""
    m = PolynomialNARX("y", [], ["y(k-1)^2"], [1.0])
    res = m.simulate(np.zeros((5, 0)), [1e200], bound=np.inf)
    assert res.diverged_at == 1 and np.all(np.isnan(res.y[1:]))


def test_noise_free_data_are_reproduced_and_their_structure_recovered():
    """Data of a model with sign(Δy) and |Δy| factors (Python recursion): the model's free run reproduces them
    to rounding, and sem on them recovers exactly its terms with a simulation MSE at rounding level."""
    terms = ["y(k-1)", "y(k-2)", "x1(k-1)", "sign_dy(k-1)", "abs_dy(k-1)*y(k-1)"]
    theta = [1.1, -0.3, 0.4, 0.05, -0.5]
    rng = np.random.default_rng(5)
    u = np.convolve(rng.standard_normal(1520), np.ones(20) / 20, mode="valid")[:1500] * 3.0
    y = np.zeros(1500)
    y[1] = 0.01
    for k in range(2, 1500):
        d = y[k - 1] - y[k - 2]
        y[k] = 1.1 * y[k - 1] - 0.3 * y[k - 2] + 0.4 * u[k - 1] + 0.05 * _sign(d) - 0.5 * abs(d) * y[k - 1]
    truth = PolynomialNARX("y", ["x1"], terms, theta)
    np.testing.assert_allclose(truth.simulate(u[:, None], y[:2]).y, y, rtol=0, atol=1e-12 * np.max(np.abs(y)))
    pool = candidate_terms("y", ["x1"], 2, 2, 2) + [Term.parse(t) for t in ("sign_dy(k-1)", "abs_dy(k-1)*y(k-1)")]
    res = sem_select(pool, {"y": y, "x1": u}, "y", ["x1"], n_max=5, prerank=20, srr_tol=1e-6)
    assert set(res.terms) == {Term.parse(t) for t in terms}
    est = dict(zip(res.model.terms, res.model.theta))
    np.testing.assert_allclose([est[Term.parse(t)] for t in terms], theta, rtol=1e-8)
    assert res.history[res.chosen_step].mse < 1e-20 * np.mean(y**2)


def test_error_run_stops_after_the_chunk_that_crosses_the_limit():
    """The SSE is compared with the limit after each chunk: the partial sum returned is the sum up to the end of
    the first chunk where it exceeds the limit (computed here from the full run)."""
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.7, 1.0])
    u = _inputs(1000, 2)[:, :1]
    y_sim = m.simulate(u, [0.0]).y
    target = np.zeros(1000)
    tables = recursion_tables([((1, 1),), ()], [0, 1])
    X = np.ascontiguousarray(np.column_stack([np.ones(1000), np.r_[0.0, u[:-1, 0]]]))
    out = np.full(1000, np.nan)
    out[0] = 0.0
    status, sse = run_recursion_error(tables, X, 0, np.array([0.7, 1.0]), out, target, 1, 5, 100, 1e6, np.inf)
    assert status == -1 and sse == pytest.approx(float(np.sum(y_sim[5:] ** 2)), rel=1e-12)
    cums = np.cumsum(y_sim[5:] ** 2)
    limit = 0.5 * cums[-1]
    first = int(np.argmax(cums > limit)) + 5  # first sample past the limit; its chunk ends at the next 100 (+1)
    end = min(1000, 1 + 100 * ((first - 1) // 100 + 1))
    status, sse = run_recursion_error(tables, X, 0, np.array([0.7, 1.0]), out, target, 1, 5, 100, 1e6, limit)
    assert status == -2 and sse == pytest.approx(float(np.sum(y_sim[5:end] ** 2)), rel=1e-12)


def test_sensitivity_solve_equals_its_recursion():
    rng = np.random.default_rng(3)
    R, n, ny = 300, 4, 3
    a = np.ascontiguousarray(rng.uniform(-0.4, 0.4, (ny + 1, R)))
    Phi = np.asfortranarray(rng.standard_normal((R, n)))  # R not a multiple of the kernel's row block
    S = np.empty((R, n))
    solve_sensitivities(a, Phi, S)
    S_c = np.empty((R, n))
    solve_sensitivities(a, np.ascontiguousarray(Phi), S_c)
    np.testing.assert_array_equal(S_c, S)
    ref = np.zeros((R, n))
    for k in range(R):
        ref[k] = Phi[k] + sum(a[lag, k] * ref[k - lag] for lag in range(1, ny + 1) if k - lag >= 0)
    np.testing.assert_allclose(S, ref, rtol=1e-13, atol=1e-13)


def test_a_jacobian_written_to_a_reused_workspace_equals_a_fresh_one(model):
    """The screen's workspace: every call overwrites it with what a call without it returns, bit for bit
    (the initial-condition rows stay zero, the coefficients of ∂F/∂ŷ are cleared between calls)."""
    u = _inputs(400, 4)
    k = SensitivityKernel.from_model(model)
    X = k.input_parts(u)
    work = k.workspace(400)
    for theta in (np.asarray(THETA), 0.5 * np.asarray(THETA), np.asarray(THETA)):
        y = k.run(theta, X, [0.1, -0.05, 0.02], jacobian=False).y
        S = k.jacobian(theta, X, y, work=work)
        assert S is work.S
        np.testing.assert_array_equal(S, k.jacobian(theta, X, y))
    with pytest.raises(ValueError, match="workspace for 300 samples"):
        k.jacobian(theta, X, y, work=k.workspace(300))


def test_one_compilation_serves_every_structure(model):
    """The structure is data: many structures, one compiled signature of each kernel."""
    from workbench.narx import _compiled

    u = _inputs(300, 4)
    for i in range(1, len(TERMS) + 1):
        PolynomialNARX("y", ["x1", "x2"], TERMS[:i], THETA[:i]).simulate(u, [0.0, 0.01, 0.02])
    SensitivityKernel.from_model(model).run(model.theta, SensitivityKernel.from_model(model).input_parts(u), [0, 0, 0])
    assert len(_compiled.recursion.overloads) == 1
    assert len(_compiled.sensitivity_solve.overloads) == 1


def test_the_tables_refuse_what_the_kernel_would_read_out_of_bounds():
    tables = recursion_tables([((2, 1),)], [0])
    X = np.ones((10, 1))
    with pytest.raises(ValueError, match="reads 2 past outputs"):
        run_recursion(tables, X, 0, np.ones(1), np.zeros(10), 1, 10, 1.0)
    with pytest.raises(ValueError, match="input parts hold samples"):
        run_recursion(tables, X, 3, np.ones(1), np.zeros(20), 2, 20, 1.0)
    with pytest.raises(ValueError, match="C-contiguous"):
        run_recursion(tables, np.asfortranarray(np.ones((10, 2))), 0, np.ones(1), np.zeros(10), 2, 10, 1.0)
    with pytest.raises(ValueError, match="column"):
        recursion_tables([()], [-1])


def test_importing_the_package_does_not_import_numba():
    code = "import sys, workbench.narx; assert 'numba' not in sys.modules, 'numba imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_subset_cholesky_solve_equals_least_squares_and_refuses_collinear_terms():
    """sem's one-step LS of a subset of candidates: the compiled Cholesky solve of the normal equations equals
    numpy's least squares, and a subset with a column that is a combination of the others is refused."""
    from workbench.narx import _compiled

    rng = np.random.default_rng(6)
    P = rng.standard_normal((200, 6))
    P[:, 5] = P[:, 0] - 2.0 * P[:, 3]
    target = P[:, :3] @ [0.5, -1.0, 2.0] + 0.1 * rng.standard_normal(200)
    G, b = P.T @ P, P.T @ target
    idx = np.array([4, 0, 2], dtype=np.int64)
    z = np.empty(3)
    assert _compiled.subset_cholesky_solve(G, idx, b, 1e-10, z)
    np.testing.assert_allclose(z, np.linalg.lstsq(P[:, idx], target, rcond=None)[0], rtol=1e-10)
    assert not _compiled.subset_cholesky_solve(G, np.array([0, 3, 5], dtype=np.int64), b, 1e-10, np.empty(3))


def test_segment_recursions_equal_one_recursion_per_segment_and_stop_at_the_first_divergence(model):
    """Several segments of one output array in one compiled call: the values of one run_recursion per segment,
    bit for bit (overlapping input rows, each segment from its own initial conditions); a diverging segment is
    reported by its index and the later ones are not run."""
    from workbench.narx.freerun import run_segment_recursions

    kernel = SensitivityKernel.from_model(model)
    u = _inputs(3000, 4)
    X = np.ascontiguousarray(kernel.input_parts(u))  # row k - L at sample k
    L = kernel.max_lag
    y_meas = model.simulate(u, [0.0, 0.02, -0.01]).y
    segs = [(0, 3000), (100, 400), (250, 900), (2000, 3000)]
    total = sum(b - a for a, b in segs)
    Y, pos, x_row0, lo, hi, ref = np.zeros(total), 0, [], [], [], []
    for a, b in segs:
        Y[pos : pos + L] = y_meas[a : a + L]
        x_row0.append(pos - a + L), lo.append(pos + L), hi.append(pos + b - a)
        one = np.zeros(b - a)
        one[:L] = y_meas[a : a + L]
        assert (
            run_recursion(kernel.tables, np.ascontiguousarray(X[a : b - L]), L, model.theta, one, L, b - a, 1e6) == -1
        )
        ref.append(one)
        pos += b - a
    args = (np.array(x_row0), np.array(lo), np.array(hi))
    assert run_segment_recursions(kernel.tables, X, model.theta, Y, *args, 1e6) == -1
    np.testing.assert_array_equal(Y, np.concatenate(ref))
    big = np.asarray(model.theta) * 3.0  # an unstable parameter set: the first segment diverges
    assert run_segment_recursions(kernel.tables, X, big, Y.copy(), *args, 1.0) == 0
    with pytest.raises(ValueError, match="rows outside"):
        run_segment_recursions(kernel.tables, X, model.theta, Y, args[0] - [0, 0, 0, 5000], args[1], args[2], 1e6)
