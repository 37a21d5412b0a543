"""Simulation-error methods (issue 13 targets): refining a 10-term model on 1,500 samples (<= 1 s on one core)
and the whole ``sem`` selection (<= 30 s), each interleaved with one ``numpy.linalg.lstsq`` of the
1497 x 455 known-structure candidate matrix (``ratio_to_lstsq``; both BLAS-/loop-bound NumPy work)."""

from __future__ import annotations

import pytest
from benchtools import lstsq_ref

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
