"""Accuracy and fit time of each pipeline on the default damper data (seed 0).

Data: ``MRDamperData().build(0)`` (the paper's recipe, Leva & Piroddi parameters,
1500 identification samples, validation sets random / sine_3hz / sine_1hz /
loading_unloading). One benchmark per pipeline times its ``fit`` (the RBF
network once, ``rounds=1``; the two polynomial pipelines, which take ~0.1 s,
three rounds so that their ``ratio_to_lstsq`` is not a single noisy sample) and
stores in ``extra_info``, for every validation set, the free-run RRSE
(``workbench.core.metrics.rrse`` with ``skip = fitted.max_lag``; ``inf`` once
diverged) and the divergence flag, plus the number of parameters -- so the saved
benchmark JSON is also the comparison table over time. ``gate.py`` fails CI
when an RRSE grows by more than 50 % or a stable pipeline starts diverging.

Runs under ``threadpoolctl.threadpool_limits(1)`` like every benchmark here
(NumPy's and SciPy's OpenBLAS runtimes fight otherwise; see ``conftest.py``).
"""
from __future__ import annotations

import math

import pytest

from workbench.data import MRDamperData
from workbench.core.metrics import rrse
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.rbf import RBFPipeline

SEED = 0
PIPELINES = {
    "classical": (lambda: ClassicalPipeline(), 3),
    "cluster": (lambda: ClusterPipeline(), 3),
    "rbf": (lambda: RBFPipeline(log_every=0), 1),
}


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
def test_bench_pipeline_fit(benchmark, record, bundle, name) -> None:
    make, rounds = PIPELINES[name]
    train = bundle.identification
    fitted = benchmark.pedantic(lambda: make().fit(train), rounds=rounds, iterations=1, warmup_rounds=0)
    record(lambda: make().fit(train), fit_rounds=rounds)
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
    rr = [v for k, v in acc.items() if k.startswith("rrse_")]
    assert len(rr) == len(bundle.validation)
    assert all(v >= 0 or math.isnan(v) for v in rr)
