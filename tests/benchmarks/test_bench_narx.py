"""Speed (and memory) of the polynomial NARX core, each benchmark interleaved with its reference.

Problem: the known-structure system (``known_structure_data``, the form of the
paper's model (19)), n_y = n_x = l = 3: 455 candidate terms, 39 of them
duplicate columns (x3 = sign(.), x3^2 = 1) removed by ``dedupe`` -> 1497 x 416;
40 terms tried. Degree 4 gives 1820 candidates, 1550 after ``dedupe``.

References (timed in the same rounds; ratio = min / min, see ``benchtools.py``):

- BLAS-bound code (FROLS, the whole selection path): one ``numpy.linalg.lstsq``
  of the *same* matrix;
- the candidate matrix (element-wise products): one ``numpy.multiply`` of a
  matrix of the same shape;
- ELS (small pivoted QRs + Python): pivoted-QR least squares of a 1497 x 9
  matrix, as many as ELS solves;
- the free run (compiled code: docs/design.md, "The compiled free run"): the hand-written 4-term
  recursion compiled by numba (until the free run was compiled, the same recursion over Python lists,
  which stays the check of the model's output);
- ``simulate_batch`` (a loop of NumPy calls over time): the hand-written 4-term
  recursion as a loop of NumPy operations on the batch.

Targets of issue 16 (absolute, in ``extra_info`` only): FROLS + criteria on
1497 x 416 <= 12 ms; the whole path <= 0.5 x one lstsq of the candidate matrix;
N = 150 000 full path <= 2.5 s (its reference: DGEMV passes over the same
149 997 x 455 matrix, the memory-bound work of FROLS at N >> M); degree 4 / lag 3 (1550 candidates) <= 60 ms;
free run <= 0.3 us and <= 24 B per sample (4 terms).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from benchtools import Ref, lstsq_ref, traced_peak_bytes

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.narx import (
    PolynomialNARX,
    Term,
    candidate_terms,
    dedupe,
    extended_least_squares,
    frols,
    regressor_matrix,
)
from workbench.systems.examples import KNOWN_TERMS, KNOWN_THETA, known_structure_data

INPUTS = ["x1", "x2", "x3"]
N_TRIED = 40
N_FREE = 100_000
N_LONG = 150_000
BATCH, N_BATCH = 32, 3000
LONG_ROUNDS = 2  # the N = 150 000 path: ~seconds per round
N_DGEMV = 10


def selection_path(signals, y, degree: int = 3):
    """The whole selection: candidate terms, matrix, dedupe, kept columns, FROLS + criteria (40 terms)."""
    terms = candidate_terms("y", INPUTS, ylag=3, xlag=3, degree=degree)
    P = regressor_matrix(terms, signals)
    kept = list(dedupe(terms, P).kept)
    return frols(P[:, kept], y, [terms[i] for i in kept], n_terms=N_TRIED, criterion="aic", check_duplicates=False)


def known_recursion(x1: list, x2: list, x3: list, y0: float) -> list:
    """Hand-written free run of the known model: y(k) = .85 y(k-1) + .04 x3(k-1) + .6 x1 x2 - .44 y x2 x3."""
    a, b, c, d = KNOWN_THETA
    y = [0.0] * len(x1)
    y[0] = v = y0
    for k in range(1, len(x1)):
        v = a * v + b * x3[k - 1] + c * x1[k - 1] * x2[k - 1] + d * v * x2[k - 1] * x3[k - 1]
        y[k] = v
    return y


def compiled_known_recursion():
    """The hand-written recursion of :func:`known_recursion` compiled by numba over arrays (x1, x2, x3, y0) ->
    y (N,); compiled (one warm-up call) before it is returned, so that no timed round compiles."""
    from numba import njit

    a, b, c, d = KNOWN_THETA

    @njit
    def run(x1, x2, x3, y0):
        y = np.empty(x1.shape[0])
        y[0] = v = y0
        for k in range(1, x1.shape[0]):
            v = a * v + b * x3[k - 1] + c * x1[k - 1] * x2[k - 1] + d * v * x2[k - 1] * x3[k - 1]
            y[k] = v
        return y

    run(np.zeros(2), np.zeros(2), np.zeros(2), 0.0)
    return run


def known_recursion_batch(U: np.ndarray, y0: np.ndarray) -> np.ndarray:
    """The same recursion over a batch with NumPy operations per step: U (B, N, 3), y0 (B,) -> (B, N)."""
    a, b, c, d = KNOWN_THETA
    B, N, _ = U.shape
    y = np.empty((B, N))
    y[:, 0] = y0
    for k in range(1, N):
        u = U[:, k - 1]
        y1 = y[:, k - 1]
        y[:, k] = a * y1 + b * u[:, 2] + c * u[:, 0] * u[:, 1] + d * y1 * u[:, 1] * u[:, 2]
    return y


@pytest.fixture(scope="module")
def known_model() -> PolynomialNARX:
    return PolynomialNARX("y", INPUTS, KNOWN_TERMS, KNOWN_THETA)


@pytest.fixture(scope="module")
def long_record():
    return known_structure_data(N_FREE, seed=1)


def naive_regressors(terms, sig, max_lag):
    """The candidate matrix built the plain way: a Python loop over the terms, one lagged-column product
    per factor (the same kind of work as ``regressor_matrix``: per-term Python and N-row products)."""
    n = len(next(iter(sig.values())))
    cols = []
    for t in terms:
        c = np.ones(n - max_lag)
        for f in t.factors:
            c = c * sig[f.signal][max_lag - f.lag : n - f.lag] ** f.power
        cols.append(c)
    return np.column_stack(cols)


def test_bench_candidate_matrix(benchmark, interleaved, rounds, known_problem) -> None:
    """candidate_terms (455 terms) + regressor_matrix on N = 1500; reference: the same matrix built by a
    plain Python loop over the terms (:func:`naive_regressors`), the same kind of work: both are Python per
    term plus N-row products, so a loaded or slower machine moves both alike (an element-wise multiply of
    the whole matrix, the former reference, is one C call and is not)."""
    sig = known_problem["signals"]
    terms = candidate_terms("y", INPUTS, ylag=3, xlag=3, degree=3)
    naive = naive_regressors(terms, sig, 3)
    np.testing.assert_allclose(naive, known_problem["P"], rtol=1e-12, atol=0)

    def build():
        return regressor_matrix(candidate_terms("y", INPUTS, ylag=3, xlag=3, degree=3), sig)

    P = interleaved.run(
        build,
        {"python_terms": Ref(f"Python loop over {len(terms)} terms", lambda: naive_regressors(terms, sig, 3))},
        rounds=rounds,
    )
    interleaved.report({"ratio_to_python_terms": "python_terms"}, n_terms=P.shape[1], n_rows=P.shape[0])
    np.testing.assert_array_equal(P, known_problem["P"])


def test_bench_frols_all_criteria(benchmark, interleaved, rounds, known_problem) -> None:
    """FROLS (40 terms) + AIC, AICc, BIC, FPE, LILC + LS parameters on 1497 x 416; ref: lstsq of that matrix."""
    P, terms, y = known_problem["P_kept"], known_problem["terms_kept"], known_problem["y"]

    def run():
        return frols(P, y, terms, n_terms=N_TRIED, criterion="aic", check_duplicates=False)

    res = interleaved.run(run, {"lstsq": lstsq_ref(P, y)}, rounds=rounds)
    info = interleaved.report(
        {"ratio_to_lstsq": "lstsq"},
        n_rows=P.shape[0],
        n_candidates=P.shape[1],
        n_terms_tried=len(res.terms),
        chosen_size_aic=res.chosen_size,
        target_s=0.012,
    )
    benchmark.extra_info["meets_target"] = info["cpu_min_s"] <= 0.012
    assert P.shape == (1497, 416)
    assert {str(t) for t in res.terms[:4]} == {str(Term.parse(t)) for t in KNOWN_TERMS}
    assert set(res.criteria) >= {"aic", "aicc", "bic", "fpe", "lilc"}


def test_bench_selection_path(benchmark, interleaved, rounds, known_problem) -> None:
    """Candidate matrix + dedupe + FROLS + criteria (N = 1500) vs one lstsq of the 1497 x 455 candidate matrix."""
    sig, y, P = known_problem["signals"], known_problem["y"], known_problem["P"]
    res = interleaved.run(lambda: selection_path(sig, y), {"lstsq": lstsq_ref(P, y)}, rounds=rounds)
    info = interleaved.report({"ratio_to_lstsq": "lstsq"}, n_candidates=P.shape[1], target_ratio=0.5)
    benchmark.extra_info["meets_target"] = info["ratio_to_lstsq"] <= 0.5
    assert {str(t) for t in res.terms[:4]} == {str(Term.parse(t)) for t in KNOWN_TERMS}


@pytest.mark.slow
def test_bench_selection_path_150k(benchmark, interleaved) -> None:
    """The whole selection path on N = 150 000 (149 997 x 455 candidates); ref: 10 DGEMV passes over that matrix.

    At N >> M the path is memory-bound (every FROLS step streams the matrix), so
    the reference streams it too: ``P.T @ v`` ten times (one lstsq would cost
    ~4 s of compute-bound LAPACK per round).
    """
    ds = known_structure_data(N_LONG, seed=2)
    sig, y = {**ds.inputs, "y": ds.output}, np.asarray(ds.output[3:])
    P = regressor_matrix(candidate_terms("y", INPUTS, ylag=3, xlag=3, degree=3), sig)

    def dgemv10():
        for _ in range(N_DGEMV):
            P.T @ y

    res = interleaved.run(
        lambda: selection_path(sig, y),
        {"dgemv": Ref(f"{N_DGEMV} x P.T @ y, P {P.shape[0]}x{P.shape[1]} (DGEMV, memory-bound)", dgemv10)},
        rounds=LONG_ROUNDS,
        warmup_rounds=0,
    )
    info = interleaved.report({"ratio_to_dgemv": "dgemv"}, n_rows=N_LONG - 3, n_candidates=455, target_s=2.5)
    benchmark.extra_info["meets_target"] = info["cpu_min_s"] <= 2.5
    assert {str(t) for t in res.terms[:4]} == {str(Term.parse(t)) for t in KNOWN_TERMS}


def test_bench_frols_degree4(benchmark, interleaved, rounds, known_problem) -> None:
    """FROLS + criteria on degree 4 / lag 3 (1497 x 1550 after dedupe); ref: lstsq of that matrix."""
    sig, y = known_problem["signals"], known_problem["y"]
    terms = candidate_terms("y", INPUTS, ylag=3, xlag=3, degree=4)
    P0 = regressor_matrix(terms, sig)
    kept = list(dedupe(terms, P0).kept)
    P, terms = np.asfortranarray(P0[:, kept]), [terms[i] for i in kept]

    def run():
        return frols(P, y, terms, n_terms=N_TRIED, criterion="aic", check_duplicates=False)

    res = interleaved.run(run, {"lstsq": lstsq_ref(P, y)}, rounds=max(3, rounds // 2))
    info = interleaved.report({"ratio_to_lstsq": "lstsq"}, n_rows=P.shape[0], n_candidates=P.shape[1], target_s=0.060)
    benchmark.extra_info["meets_target"] = info["cpu_min_s"] <= 0.060
    assert P.shape == (1497, 1550)
    assert {str(t) for t in res.terms[:4]} == {str(Term.parse(t)) for t in KNOWN_TERMS}


def test_bench_els(benchmark, interleaved, rounds, known_problem) -> None:
    """ELS of the 4 known terms (5 noise terms); ref: as many pivoted-QR solves of a 1497 x 9 matrix."""
    sig, y = known_problem["signals"], known_problem["y"]
    terms = [Term.parse(t) for t in KNOWN_TERMS]
    first = extended_least_squares(terms, sig, "y", INPUTS)
    A = np.random.default_rng(3).standard_normal((y.shape[0], len(terms) + 5))
    n_solves = first.iterations + 1

    def qr_solves():
        for _ in range(n_solves):
            Q, R, _piv = scipy.linalg.qr(A, mode="economic", pivoting=True, check_finite=False)
            scipy.linalg.solve_triangular(R, Q.T @ y, check_finite=False)

    res = interleaved.run(
        lambda: extended_least_squares(terms, sig, "y", INPUTS),
        {"qr": Ref(f"{n_solves} x pivoted QR solve {A.shape[0]}x{A.shape[1]}", qr_solves)},
        rounds=rounds,
    )
    interleaved.report(
        {"ratio_to_qr": "qr"},
        iterations=res.iterations,
        converged=bool(res.converged),
        n_noise_terms=len(res.noise_terms),
    )
    assert res.converged
    np.testing.assert_allclose(res.theta, KNOWN_THETA, rtol=0.02)


def test_bench_free_run_4_terms(benchmark, interleaved, rounds, known_model, long_record) -> None:
    """Free run of the 4-term model over 100 000 samples: us and bytes per sample; ref: the hand-written
    recursion compiled by numba (checked against the same recursion in plain Python)."""
    U, y0 = long_record.input_matrix, long_record.output[:1]
    x1, x2, x3 = (np.ascontiguousarray(long_record.inputs[n], dtype=float) for n in INPUTS)
    compiled = compiled_known_recursion()

    res = interleaved.run(
        lambda: known_model.simulate(U, y0),
        {
            "compiled_loop": Ref(
                f"hand-written 4-term recursion, {N_FREE} samples (numba)", lambda: compiled(x1, x2, x3, float(y0[0]))
            )
        },
        rounds=rounds,
    )
    sim, peak = traced_peak_bytes(lambda: known_model.simulate(U, y0))
    working = peak - sim.y.nbytes
    info = interleaved.report(
        {"ratio_to_compiled_loop": "compiled_loop"},
        n_samples=N_FREE,
        us_per_sample=1e6 * interleaved.target.best_cpu / N_FREE,
        peak_bytes=peak,
        output_bytes=sim.y.nbytes,
        bytes_per_sample=working / N_FREE,  # gated (memory)
        target_us_per_sample=0.3,
        target_bytes_per_sample=24.0,
    )
    benchmark.extra_info["meets_target"] = info["us_per_sample"] <= 0.3 and info["bytes_per_sample"] <= 24.0
    assert not res.diverged
    np.testing.assert_allclose(
        res.y, known_recursion(x1.tolist(), x2.tolist(), x3.tolist(), float(y0[0])), rtol=1e-12, atol=1e-12
    )


def test_bench_simulate_batch(benchmark, interleaved, rounds, known_model, long_record) -> None:
    """simulate_batch of 32 trajectories x 3000 samples; ref: the hand-written recursion as a NumPy loop."""
    U = long_record.input_matrix
    u = np.stack([U[b * N_BATCH : (b + 1) * N_BATCH] for b in range(BATCH)])
    y0 = np.array([[long_record.output[b * N_BATCH]] for b in range(BATCH)])

    y, div = interleaved.run(
        lambda: known_model.simulate_batch(u, y0),
        {
            "numpy_loop": Ref(
                f"hand-written recursion, NumPy loop over {N_BATCH} steps (batch {BATCH})",
                lambda: known_recursion_batch(u, y0[:, 0]),
            )
        },
        rounds=rounds,
    )
    interleaved.report(
        {"ratio_to_numpy_loop": "numpy_loop"},
        batch=BATCH,
        n_samples=N_BATCH,
        us_per_trajectory_sample=1e6 * interleaved.target.best_cpu / (BATCH * N_BATCH),
    )
    assert y.shape == (BATCH, N_BATCH) and np.all(div == -1)
    np.testing.assert_allclose(y, known_recursion_batch(u, y0[:, 0]), rtol=1e-12, atol=1e-12)
