"""A library fit from NumPy arrays against the CLI's fit of the same record (docs/design.md, "Library use").

Data: the raw (physical) identification record of ``MRDamperData(n_samples=900, n_identification=500)``
(seed 0) as arrays U (500, 3), y (500,). Pipeline: ``ClassicalPipeline()`` (the 455-term pool, ERR + AIC,
ELS), the same model both ways (``tests/integration/test_model_deliverable.py`` checks that).

- target: ``ClassicalPipeline().fit(U, y, dt=..., inputs=..., output=..., units=...)`` called the way a
  library user calls it: with the machine's default BLAS threads outside (this test lifts the benchmarks'
  one-thread limit to ``os.cpu_count()`` around it), the library limiting them inside ``fit``
  (``workbench.core.threads.blas_threads``), plus building and scaling the record from the arrays;
- reference ``cli``: what ``runs.run`` does, ``pipeline.fit(bundle.identification)`` on the scaled
  record inside the run's ``blas_threads(1)`` block: ``ratio_to_cli`` = min CPU(target) / min CPU(cli) is
  gated, ``meets_target`` says whether it is at most 1.2;
- information: ``unlimited``, the same fit without any limit (``fit_dataset``, BLAS at ``os.cpu_count()`` threads: what a
  library fit did before), timed after the gated rounds (its spinning BLAS threads would otherwise bill the
  next call's CPU time), its wall time over the target's (``unlimited_over_library_wall``).

``load``: ``quiet`` as the machine is; ``busy``: two background processes spin on both cores during the rounds
(the condition in which unlimited BLAS threads fight).
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest
from threadpoolctl import threadpool_limits

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.core.threads import blas_threads
from workbench.data import MRDamperData
from workbench.pipelines import ClassicalPipeline

INPUTS, OUTPUT, UNITS = ["E", "v", "sign(v)"], "F", {"E": "V", "v": "cm/s", "F": "N"}
TARGET_RATIO = 1.2
SPIN = "while True: pass"


@pytest.fixture(scope="module")
def records():
    bundle = MRDamperData(n_samples=900, n_identification=500).build(0)
    return bundle.identification, bundle.unscaled("identification")


@pytest.fixture
def load(request):
    procs = [subprocess.Popen([sys.executable, "-c", SPIN]) for _ in range(2 if request.param == "busy" else 0)]
    try:
        yield request.param
    finally:
        for p in procs:
            p.kill()
            p.wait()


@pytest.mark.parametrize("load", ["quiet", "busy"], indirect=True)
def test_bench_library_fit_from_arrays(benchmark, interleaved, rounds, records, load) -> None:
    from benchtools import Ref, interleave_plain

    scaled, raw = records
    U, y = raw.input_matrix, raw.output
    unwrapped = ClassicalPipeline.fit_dataset  # the fit without fit()'s thread limit

    def library():
        return ClassicalPipeline().fit(U, y, dt=raw.dt, inputs=INPUTS, output=OUTPUT, units=UNITS)

    def cli():
        with blas_threads(1):
            return ClassicalPipeline().fit(scaled)

    threads = os.cpu_count() or 1
    with threadpool_limits(limits=threads):  # a library user's process: the default thread pools
        ref = Ref("ClassicalPipeline().fit(Dataset) in the run's blas_threads(1)", cli)
        fitted = interleaved.run(library, {"cli": ref}, rounds=rounds)
        # after the gated rounds: OpenBLAS threads spin on after a multi-threaded call, and their CPU time
        # would count in whatever runs next in this process
        unlimited = interleave_plain({"unlimited": lambda: unwrapped(ClassicalPipeline(), scaled)}, rounds=rounds)
    ratio = interleaved.ratio("cli")
    interleaved.report(
        {"ratio_to_cli": "cli"},
        load=load,
        default_threads=threads,
        target_ratio=TARGET_RATIO,
        meets_target=ratio <= TARGET_RATIO,
        unlimited_min_s=unlimited["unlimited"].best,
        unlimited_over_library_wall=unlimited["unlimited"].best / interleaved.target.best,
        n_terms=len(fitted.model.terms),
    )
    assert fitted.model.terms == cli().model.terms
