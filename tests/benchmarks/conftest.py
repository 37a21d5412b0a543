"""Shared scheme of the benchmarks in ``tests/benchmarks/`` (pytest-benchmark).

Running
-------
The benchmarks are *not* part of the default test run. Every test collected
from this directory gets the ``bench`` marker; a plain ``pytest`` (or
``pytest tests``) deselects them unless the command line names this directory
(or a file in it) or gives a ``-m`` expression. The CI entry point is::

    bash .ci/bench            # runs them once, writes JSON, runs the gate

and by hand::

    pytest tests/benchmarks -m bench --benchmark-min-rounds=5 --benchmark-json=out.json
    python tests/benchmarks/gate.py out.json tests/benchmarks/baseline.json
    python tests/benchmarks/gate.py --refresh out.json      # rewrite the committed baseline

Threads
-------
Everything here runs under ``threadpoolctl.threadpool_limits(1)`` (one session
fixture): NumPy and SciPy ship two separate OpenBLAS runtimes, and interleaving
calls to both with two threads each makes their spinning thread pools fight for
the two cores of the CI machines (measured 20x slowdowns); small BLAS calls are
also faster single-threaded there. The limit covers both OpenBLAS copies and
libgomp (hence torch's intra-op pool). NumPy, SciPy and torch are imported here
first, because threadpoolctl only limits libraries that are already loaded.

Reported numbers (``benchmark.extra_info``)
-------------------------------------------
Absolute times depend on the machine, so each speed benchmark reports the
ratio of its median to an in-run reference measured in the same session with
the same pedantic settings: one ``numpy.linalg.lstsq`` of the 1497 x 455
candidate matrix of the known-structure problem (the size of the paper's
regression). Key conventions, read by ``gate.py``:

- ``ratio_to_*``: time ratio, lower is better (gated: fails above 1.5x baseline);
- ``speedup_*``: higher is better (gated: fails below baseline / 1.5);
- ``rrse_<set>``: free-run RRSE, lower is better (gated: fails above 1.5x
  baseline, and when a finite baseline becomes non-finite);
- ``diverged_<set>``: bool (gated: fails when a stable pipeline starts diverging);
- anything else (``median_s``, ``target_s``, ``meets_target``, ``n_parameters``,
  ...) is information only.

Absolute targets are stored in ``extra_info`` (``target_*`` and
``meets_target``) but asserted only very loosely, as ratios.
"""
from __future__ import annotations

import statistics
import time
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Callable

# Load every BLAS/OpenMP runtime before threadpool_limits is applied (see docstring).
import numpy as np
import scipy.linalg  # noqa: F401  (loads SciPy's OpenBLAS)
import torch  # noqa: F401  (loads libgomp)
import pytest

try:  # imported here, but a missing package must not break the default (non-benchmark) test run
    from threadpoolctl import threadpool_info, threadpool_limits
except ImportError:  # pragma: no cover - reported by the session fixture below
    threadpool_info = threadpool_limits = None

from workbench.narx.candidates import candidate_terms
from workbench.narx.regressors import regressor_matrix
from workbench.systems.examples import known_structure_data

HERE = Path(__file__).resolve().parent
BLAS_THREADS = 1
#: The known-structure problem of the benchmarks (and of the core tests).
N_KNOWN = 1500
KNOWN_SEED = 0


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "bench: benchmarks in tests/benchmarks (run by .ci/bench; "
                                       "`pytest tests/benchmarks` or `-m bench`)")


def _in_here(path: Any) -> bool:
    try:
        Path(path).resolve().relative_to(HERE)
        return True
    except (ValueError, OSError):
        return False


def _explicitly_requested(config: pytest.Config) -> bool:
    """True when a command-line argument points into this directory (or a -m is given)."""
    if config.option.markexpr:
        return True
    root = Path(config.invocation_params.dir)
    for arg in config.args:
        p = (root / arg.split("::", 1)[0])
        if _in_here(p):
            return True
    return False


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    mine = [it for it in items if _in_here(it.path)]
    for it in mine:
        it.add_marker(pytest.mark.bench)
    if mine and not _explicitly_requested(config):
        keep = [it for it in items if not _in_here(it.path)]
        config.hook.pytest_deselected(items=mine)
        items[:] = keep


def pytest_benchmark_update_machine_info(config: pytest.Config, machine_info: dict) -> None:
    versions = {}
    for pkg in ("numpy", "scipy", "torch", "sysidentpy", "threadpoolctl", "pytest-benchmark"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    machine_info["workbench_versions"] = versions
    machine_info["blas_threads"] = BLAS_THREADS


@pytest.fixture(scope="session", autouse=True)
def _single_threaded_blas():
    """All benchmarks under threadpool_limits(1) (both OpenBLAS runtimes and libgomp)."""
    if threadpool_limits is None:
        raise RuntimeError("the benchmarks need threadpoolctl (pinned 3.8.0) to run single-threaded BLAS; "
                           "install the project's test extra")
    with threadpool_limits(limits=BLAS_THREADS):
        info = threadpool_info()
        bad = [i["filepath"] for i in info if i.get("num_threads") != BLAS_THREADS]
        assert not bad, f"thread pools not limited to {BLAS_THREADS}: {bad}"
        yield info


# -- timing helpers -----------------------------------------------------------------

@dataclass(frozen=True)
class Pedantic:
    """Settings shared by the speed benchmarks and by the reference measurement."""

    rounds: int
    iterations: int = 1
    warmup_rounds: int = 1

    def kwargs(self) -> dict[str, int]:
        return {"rounds": self.rounds, "iterations": self.iterations, "warmup_rounds": self.warmup_rounds}

    def median(self, fn: Callable[[], Any]) -> float:
        """Median seconds of ``fn()`` timed like ``benchmark.pedantic`` with these settings."""
        for _ in range(self.warmup_rounds):
            fn()
        times = []
        for _ in range(self.rounds):
            t0 = time.perf_counter()
            for _ in range(self.iterations):
                fn()
            times.append((time.perf_counter() - t0) / self.iterations)
        return statistics.median(times)


@pytest.fixture(scope="session")
def pedantic(request: pytest.FixtureRequest) -> Pedantic:
    """``--benchmark-min-rounds`` rounds (default 5) of one iteration, one warm-up round."""
    return Pedantic(rounds=max(1, int(request.config.getoption("benchmark_min_rounds"))))


@dataclass(frozen=True)
class Reference:
    seconds: float
    label: str
    rounds: int


@pytest.fixture(scope="session")
def known_problem():
    """Known-structure data (N = 1500), its signals and the 455-column candidate matrix."""
    ds = known_structure_data(N_KNOWN, seed=KNOWN_SEED)
    signals = {**ds.inputs, "y": ds.output}
    terms = candidate_terms("y", ["x1", "x2", "x3"], ylag=3, xlag=3, degree=3)
    P = regressor_matrix(terms, signals)
    return {"dataset": ds, "signals": signals, "terms": terms, "P": P, "y": np.asarray(ds.output[3:])}


@pytest.fixture(scope="session")
def reference(known_problem, pedantic, _single_threaded_blas) -> Reference:
    """One numpy.linalg.lstsq of the 1497 x 455 candidate matrix, median over the pedantic rounds."""
    P, y = known_problem["P"], known_problem["y"]
    seconds = pedantic.median(lambda: np.linalg.lstsq(P, y, rcond=None))
    return Reference(seconds, f"numpy.linalg.lstsq {P.shape[0]}x{P.shape[1]} (known-structure candidates)",
                     pedantic.rounds)


def median_seconds(benchmark, fn: Callable[[], Any]) -> float:
    """Median of the benchmark just run; with --benchmark-disable (no stats), time ``fn`` once."""
    stats = getattr(benchmark, "stats", None)
    if stats is not None:
        return float(stats.stats.median)
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


@pytest.fixture
def record(benchmark, reference: Reference):
    """``record(fn, **extra) -> median_s``: stores median, reference and ``ratio_to_lstsq``."""

    def _record(fn: Callable[[], Any], **extra: Any) -> float:
        med = median_seconds(benchmark, fn)
        benchmark.extra_info.update(
            median_s=med,
            reference=reference.label,
            reference_s=reference.seconds,
            reference_rounds=reference.rounds,
            ratio_to_lstsq=med / reference.seconds,
            blas_threads=BLAS_THREADS,
        )
        benchmark.extra_info.update(extra)
        return med

    return _record
