"""Accuracy and fit time of each pipeline on the default damper data (seed 0).

Data: ``MRDamperData().build(0)`` (the paper's recipe, Leva & Piroddi parameters,
1500 identification samples, validation sets random / sine_3hz / sine_1hz /
loading_unloading). One benchmark per pipeline times its ``fit`` interleaved
with a reference of the same kind of work (ratio of the minimum rounds):

- classical, cluster (candidate matrix, FROLS, ELS: NumPy/BLAS): one
  ``numpy.linalg.lstsq`` of the 1497 x 455 known-structure candidate matrix
  (``ratio_to_lstsq``); the ``--benchmark-min-rounds`` rounds;
- rbf (torch training with the compiled free-run recursion, ~3 s): 20
  hand-written torch one-step epochs and 5 free-run epochs whose recursion is
  compiled by numba as the workbench's is (``torch_refs.py``; ``ratio_to_torch``;
  until the recursion was compiled, a torch loop); 2 rounds.

``extra_info`` also holds, for every validation set, the free-run RRSE
(``workbench.core.metrics.rrse`` with ``skip = fitted.max_lag``; ``inf`` once
diverged) and the divergence flag, plus the number of parameters -- so the saved
benchmark JSON is also the comparison table over time. The fits are
deterministic, so ``gate.py`` holds the RRSEs to the baseline within 1e-6
(relative) and fails when a stable pipeline starts diverging.

Runs under ``threadpoolctl.threadpool_limits(1)`` like every benchmark here
(NumPy's and SciPy's OpenBLAS runtimes fight otherwise; see ``conftest.py``).
"""

from __future__ import annotations

import math

import pytest
from benchtools import Ref, lstsq_ref
from torch_refs import compiled_free_run_epochs, torch_one_step_epochs

from workbench.core.metrics import rrse

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.data import MRDamperData
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.rbf import RBFPipeline
from workbench.pipelines.sem import SEMPipeline
from workbench.rbf.parts import Runtime

SEED = 0
RBF_ROUNDS = 2
PIPELINES = {
    "classical": ClassicalPipeline,
    "cluster": ClusterPipeline,
    "sem": SEMPipeline,
    "rbf": lambda: RBFPipeline(runtime=Runtime(log_every=0)),
}


def torch_training_ref() -> Ref:
    one, free = torch_one_step_epochs(20), compiled_free_run_epochs(5)

    def run() -> None:
        one.fn()
        free.fn()

    return Ref(f"{one.label}; {free.label}", run)


@pytest.fixture(scope="module")
def bundle():
    return MRDamperData().build(SEED)


def accuracy(fitted, bundle) -> dict:
    """rrse_<set>, diverged_<set>, diverged_at_<set> for every validation set."""
    out: dict = {}
    for name, ds in bundle.validation.items():
        sim = fitted.simulate(ds)
        out[f"rrse_{name}"] = rrse(ds.output, sim.y, skip=fitted.max_lag)
        out[f"diverged_{name}"] = bool(sim.diverged)
        out[f"diverged_at_{name}"] = sim.diverged_at
    return out


@pytest.mark.parametrize("name", list(PIPELINES))
def test_bench_pipeline_fit(benchmark, interleaved, rounds, known_problem, bundle, name) -> None:
    make = PIPELINES[name]
    train = bundle.identification
    if name == "rbf":
        fitted = interleaved.run(
            lambda: make().fit(train), {"torch": torch_training_ref()}, rounds=RBF_ROUNDS, warmup_rounds=0
        )
        interleaved.report({"ratio_to_torch": "torch"})
    else:
        fitted = interleaved.run(
            lambda: make().fit(train), {"lstsq": lstsq_ref(known_problem["P"], known_problem["y"])}, rounds=rounds
        )
        interleaved.report({"ratio_to_lstsq": "lstsq"})
    desc = fitted.describe()
    acc = accuracy(fitted, bundle)
    benchmark.extra_info.update(
        pipeline=name,
        data=f"MRDamperData().build({SEED})",
        n_parameters=int(desc.n_parameters),
        n_terms=desc.n_terms,
        model=desc.text[:300],
        max_lag=int(fitted.max_lag),
        **acc,
    )
    if name == "rbf":  # torch float32: the gate holds these to its float32 tolerance (gate.py)
        benchmark.extra_info["float32_metrics"] = sorted(k for k in acc if k.startswith("rrse_"))
    rr = [v for k, v in acc.items() if k.startswith("rrse_")]
    assert len(rr) == len(bundle.validation)
    assert all(v >= 0 or math.isnan(v) for v in rr)
