"""Speed of the polynomial NARX core on the paper-sized problem.

The known-structure system (``workbench.systems.examples.known_structure_data``,
the form of the paper's model (19)), N = 1500, n_y = n_x = l = 3: 455
candidate terms (39 of them duplicate columns, sign^2 = 1, removed by
``dedupe`` before FROLS as the pipelines do), 40 terms tried.

Each benchmark stores its median and ``ratio_to_lstsq`` (median / one
``numpy.linalg.lstsq`` of the 1497 x 455 candidate matrix, measured in the same
session with the same pedantic settings; see ``conftest.py``), the absolute
target of issue 8 (``target_*``, ``meets_target``) and asserts only a generous
ratio. Everything runs under ``threadpoolctl.threadpool_limits(1)`` (two
OpenBLAS runtimes, NumPy's and SciPy's, fight for the cores otherwise; see
``conftest.py``).

Targets (medians on the 2-core machines): FROLS + all criteria <= 40 ms,
candidate matrix <= 10 ms, 4-term free run <= 2 us/sample (100 000 samples).
"""
from __future__ import annotations

import numpy as np
import pytest

from workbench.narx.candidates import candidate_terms
from workbench.narx.estimation import extended_least_squares
from workbench.narx.frols import frols
from workbench.narx.model import PolynomialNARX
from workbench.narx.regressors import dedupe, regressor_matrix
from workbench.narx.terms import Term
from workbench.systems.examples import KNOWN_TERMS, KNOWN_THETA, known_structure_data

INPUTS = ["x1", "x2", "x3"]
N_FREE = 100_000
BATCH, N_BATCH = 32, 3000

# Generous ceilings on ratio_to_lstsq (measured here: ~0.15, ~0.6, ~0.05, ~0.4, ~0.8):
# they catch order-of-magnitude breakage, the gate catches regressions.
MAX_RATIO = {"candidates": 2.0, "frols": 5.0, "els": 1.0, "free_run": 5.0, "batch": 10.0}


@pytest.fixture(scope="module")
def pool(known_problem):
    P, terms = known_problem["P"], known_problem["terms"]
    rep = dedupe(terms, P)
    kept = list(rep.kept)
    return np.asfortranarray(P[:, kept]), [terms[i] for i in kept], known_problem["y"], len(rep.removed)


@pytest.fixture(scope="module")
def known_model() -> PolynomialNARX:
    return PolynomialNARX("y", INPUTS, KNOWN_TERMS, KNOWN_THETA)


@pytest.fixture(scope="module")
def long_record():
    return known_structure_data(N_FREE, seed=1)


def test_bench_candidate_matrix(benchmark, pedantic, record, known_problem) -> None:
    """candidate_terms (455 terms) + regressor_matrix on N = 1500."""
    sig = known_problem["signals"]

    def build():
        return regressor_matrix(candidate_terms("y", INPUTS, ylag=3, xlag=3, degree=3), sig)

    P = benchmark.pedantic(build, **pedantic.kwargs())
    med = record(build, target_s=0.010, n_terms=P.shape[1], n_rows=P.shape[0])
    benchmark.extra_info["meets_target"] = med <= 0.010
    assert P.shape == (1497, 455)
    assert benchmark.extra_info["ratio_to_lstsq"] < MAX_RATIO["candidates"], benchmark.extra_info


def test_bench_frols_all_criteria(benchmark, pedantic, record, pool) -> None:
    """One FROLS pass (40 terms tried) with AIC, AICc, BIC, FPE, LILC and the LS parameters."""
    P, terms, y, n_dup = pool

    def run():
        return frols(P, y, terms, n_terms=40, criterion="aic", check_duplicates=False)

    res = benchmark.pedantic(run, **pedantic.kwargs())
    med = record(run, target_s=0.040, n_candidates=P.shape[1], n_duplicates_removed=n_dup,
                 n_terms_tried=len(res.terms), chosen_size_aic=res.chosen_size)
    benchmark.extra_info["meets_target"] = med <= 0.040
    assert {str(t) for t in res.terms[:4]} == {str(Term.parse(t)) for t in KNOWN_TERMS}
    assert set(res.criteria) >= {"aic", "aicc", "bic", "fpe", "lilc"}
    assert benchmark.extra_info["ratio_to_lstsq"] < MAX_RATIO["frols"], benchmark.extra_info


def test_bench_els(benchmark, pedantic, record, known_problem) -> None:
    """Extended least squares of the 4 known terms (5 noise terms, degree 1, lags 3)."""
    sig = known_problem["signals"]
    terms = [Term.parse(t) for t in KNOWN_TERMS]

    def run():
        return extended_least_squares(terms, sig, "y", INPUTS)

    res = benchmark.pedantic(run, **pedantic.kwargs())
    record(run, iterations=res.iterations, converged=bool(res.converged), n_noise_terms=len(res.noise_terms))
    assert res.converged
    np.testing.assert_allclose(res.theta, KNOWN_THETA, rtol=0.02)
    assert benchmark.extra_info["ratio_to_lstsq"] < MAX_RATIO["els"], benchmark.extra_info


def test_bench_free_run_4_terms(benchmark, pedantic, record, known_model, long_record) -> None:
    """Free run (output fed back) of the 4-term model over 100 000 samples."""
    U, y0 = long_record.input_matrix, long_record.output[:1]

    def run():
        return known_model.simulate(U, y0)

    res = benchmark.pedantic(run, **pedantic.kwargs())
    med = record(run, n_samples=N_FREE, target_us_per_sample=2.0)
    us = 1e6 * med / N_FREE
    benchmark.extra_info.update(us_per_sample=us, meets_target=us <= 2.0)
    assert not res.diverged
    assert benchmark.extra_info["ratio_to_lstsq"] < MAX_RATIO["free_run"], benchmark.extra_info


def test_bench_simulate_batch(benchmark, pedantic, record, known_model, long_record) -> None:
    """simulate_batch of 32 trajectories x 3000 samples (vectorised over the batch)."""
    U = long_record.input_matrix
    u = np.stack([U[b * N_BATCH:(b + 1) * N_BATCH] for b in range(BATCH)])
    y0 = np.array([[long_record.output[b * N_BATCH]] for b in range(BATCH)])

    def run():
        return known_model.simulate_batch(u, y0)

    y, div = benchmark.pedantic(run, **pedantic.kwargs())
    med = record(run, batch=BATCH, n_samples=N_BATCH)
    benchmark.extra_info["us_per_trajectory_sample"] = 1e6 * med / (BATCH * N_BATCH)
    assert y.shape == (BATCH, N_BATCH) and np.all(div == -1)
    # the batch agrees with one-at-a-time free runs
    np.testing.assert_allclose(y[3], known_model.simulate(u[3], y0[3]).y, rtol=1e-12, atol=1e-12)
    assert benchmark.extra_info["ratio_to_lstsq"] < MAX_RATIO["batch"], benchmark.extra_info
