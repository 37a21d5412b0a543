"""Simulation-error methods (issue 13 targets): refining a 10-term model on 1,500 samples (<= 1 s on one core)
and the whole ``sem`` selection (<= 30 s), each interleaved with one ``numpy.linalg.lstsq`` of the
1497 x 455 known-structure candidate matrix (``ratio_to_lstsq``; both BLAS-/loop-bound NumPy work)."""

from __future__ import annotations

import pytest
from benchtools import Ref, lstsq_ref

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.data import MRDamperData
from workbench.narx.refine import refine_simulation
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.parts import Refinement
from workbench.pipelines.sem import SEMPipeline

pytestmark = pytest.mark.bench


@pytest.fixture(scope="module")
def damper():
    b = MRDamperData().build(0)
    start = ClusterPipeline(refinement=Refinement("none")).fit(b.identification)
    return b, start


def test_bench_refine_10_term_model(benchmark, interleaved, rounds, known_problem, damper) -> None:
    b, start = damper
    train = b.identification
    res = interleaved.run(
        lambda: refine_simulation(start.model, train.input_matrix, train.output),
        {"lstsq": lstsq_ref(known_problem["P"], known_problem["y"])},
        rounds=rounds,
    )
    info = interleaved.report({"ratio_to_lstsq": "lstsq"})
    benchmark.extra_info.update(
        n_terms=len(start.model.terms),
        n_samples=len(train),
        nfev=res.nfev,
        target_s=1.0,
        meets_target=bool(info["cpu_min_s"] <= 1.0),
        rrse_identification_after=res.free_run_rrse_after,
    )
    assert res.free_run_rrse_after <= res.free_run_rrse_before


def test_bench_sem_selection(benchmark, interleaved, known_problem, damper) -> None:
    b, _ = damper
    fitted = interleaved.run(
        lambda: SEMPipeline().fit(b.identification),
        {"lstsq": lstsq_ref(known_problem["P"], known_problem["y"])},
        rounds=3,
    )
    info = interleaved.report({"ratio_to_lstsq": "lstsq"})
    sem = fitted.steps.sem
    benchmark.extra_info.update(
        n_terms=len(fitted.model.terms),
        evaluations=sem.n_evaluations,
        target_s=30.0,
        meets_target=bool(info["cpu_min_s"] <= 30.0),
    )
    assert len(fitted.model.terms) <= 10


@pytest.fixture(scope="module")
def long_record():
    """A 10-term model with lags up to 3 and products of lagged outputs, and a 32,768-sample noisy record of it."""
    import numpy as np

    from workbench.narx.model import PolynomialNARX

    terms = ["y(k-1)", "y(k-2)", "x1(k-1)", "x2(k-2)", "y(k-1)^2", "y(k-1)*y(k-2)*x1(k-1)", "1", "x1(k-3)^2"]
    terms += ["y(k-3)*x2(k-1)", "y(k-2)^3"]
    theta = [0.5, 0.2, 0.8, 0.1, -0.05, 0.1, 0.05, 0.2, -0.1, -0.02]
    rng = np.random.default_rng(0)
    n = 32768
    U = np.column_stack([rng.uniform(-1, 1, n), np.sign(rng.standard_normal(n))])
    model = PolynomialNARX("y", ["x1", "x2"], terms, theta)
    y = model.simulate(U, [0.1, 0.0, -0.1]).y + 0.01 * rng.standard_normal(n)
    start = PolynomialNARX("y", ["x1", "x2"], terms, np.asarray(theta) * 1.001)
    return start, U, y


def test_bench_multiple_shooting_256_segments(benchmark, interleaved, rounds, long_record) -> None:
    """Refinement by multiple shooting over 256 segments of a 32,768-sample record, one evaluation
    (``max_nfev=1``: the start's free run, its residuals and Jacobian, the acceptance runs), interleaved with
    the same refinement over one segment (``ratio_to_one_segment``: the same samples, one Jacobian). The
    segments' Jacobian is assembled once over the stitched record (narx/refine.py); one kernel run per
    segment, as before, measured 4–6 × the one-segment work at 128–512 segments."""
    start, U, y = long_record
    res = interleaved.run(
        lambda: refine_simulation(start, U, y, segments=256, max_nfev=1),
        {
            "one_segment": Ref(
                "refine_simulation, one segment, max_nfev=1", lambda: refine_simulation(start, U, y, max_nfev=1)
            )
        },
        rounds=rounds,
    )
    interleaved.report({"ratio_to_one_segment": "one_segment"})
    benchmark.extra_info.update(n_terms=len(start.terms), n_samples=U.shape[0], segments=res.segments)
    assert res.segments == 256
