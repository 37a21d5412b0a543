"""Shared scheme of the benchmarks in ``tests/benchmarks/`` (pytest-benchmark).

Running
-------
The benchmarks are *not* part of the default test run. Every test collected
from this directory gets the ``bench`` marker; a plain ``pytest`` (or
``pytest tests``) deselects them unless the command line names this directory
(or a file in it) or gives a ``-m`` expression that names ``bench``. ``test_gate.py`` (tests of the
gate itself) is the exception: it is an ordinary test and runs by default. The
CI entry point is::

    bash .ci/bench                 # runs them, writes JSON, runs the gate (re-measuring suspects)
    bash .ci/bench --refresh       # the same run, then rewrites baseline.json from it

and by hand::

    pytest tests/benchmarks -m bench --benchmark-min-rounds=5 --benchmark-json=out.json
    python tests/benchmarks/gate.py out.json tests/benchmarks/baseline.json

Threads
-------
Every test here runs under ``threadpoolctl.threadpool_limits(1)`` (an autouse
fixture, applied per test and checked): NumPy and SciPy ship two separate
OpenBLAS runtimes, and interleaving calls to both with two threads each makes
their spinning thread pools fight for the two cores of the CI machines
(measured 20x slowdowns); small BLAS calls are also faster single-threaded
there. The limit covers both OpenBLAS copies and libgomp (hence torch's
intra-op pool; torch's own count is set to 1 too). threadpoolctl only limits
libraries already loaded: NumPy and
SciPy are imported here, torch by the benchmark modules that use it at
collection time (not here, so that a run of one NumPy benchmark -- the gate's
re-measurements, ``test_gate.py`` -- does not pay torch's 1.3 s import).

Timing (``benchtools.py``)
--------------------------
Each speed benchmark times its target **interleaved** with references of the
same kind of work (ref, target, ref, target, ... in the same rounds; the
references run in ``benchmark.pedantic``'s ``setup``) and reports ratios of the
**minimum** rounds: ``ratio_to_<ref> = min(target) / min(ref)``, in CPU time of
the (single-threaded) process, so that time slices given to other processes do
not count (``wall_ratio_to_<ref>``: the same in wall time, information).
Absolute times are reported too (``min_s``, ``median_s``: wall; ``cpu_min_s``;
``<ref>_min_s``) but never gated: machines differ. The per-sample figures and
``meets_target`` (against issue 16's ``target_*``) use the CPU-time minimum,
which for this single-threaded work is the wall time of a quiet machine.

Reported numbers (``benchmark.extra_info``), read by ``gate.py``
-------------------------------------------------------------------
- ``ratio_to_*``: time ratio, lower is better (timing: 50 % tolerance, re-measured before failing);
- ``speedup_*``: higher is better (timing, likewise);
- ``rrse_*``: free-run RRSE, lower is better (deterministic accuracy: gated to 1e-6 relative;
  a finite baseline becoming non-finite fails);
- ``diverged_*``: bool (a stable pipeline must not start diverging);
- ``bytes_per_*``: memory per sample, lower is better (tracemalloc; 25 % tolerance);
- anything else is information only.
"""

from __future__ import annotations

import sys
from importlib import metadata
from pathlib import Path
from typing import Any

# Load both OpenBLAS runtimes before threadpool_limits is applied (see docstring).
import numpy as np
import pytest
import scipy.linalg  # noqa: F401  (loads SciPy's OpenBLAS)

try:  # imported here, but a missing package must not break the default (non-benchmark) test run
    from threadpoolctl import threadpool_info, threadpool_limits
except ImportError:  # pragma: no cover - reported by the session fixture below
    threadpool_info = threadpool_limits = None

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.narx import candidate_terms, dedupe, regressor_matrix
from workbench.systems.examples import known_structure_data

HERE = Path(__file__).resolve().parent
if str(HERE) not in sys.path:  # benchtools / gate are plain modules next to this file
    sys.path.insert(0, str(HERE))
from benchtools import BLAS_THREADS, Interleaved

#: Files here that are ordinary tests (default run), not benchmarks.
NOT_BENCHMARKS = ("test_gate.py",)
KNOWN_INPUTS = ("x1", "x2", "x3")
#: The known-structure problem of the benchmarks (and of the core tests).
N_KNOWN = 1500
KNOWN_SEED = 0


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers", "bench: benchmarks in tests/benchmarks (run by .ci/bench; `pytest tests/benchmarks` or `-m bench`)"
    )


def _in_here(path: Any) -> bool:
    try:
        Path(path).resolve().relative_to(HERE)
    except (ValueError, OSError):
        return False
    return Path(path).name not in NOT_BENCHMARKS


def _explicitly_requested(config: pytest.Config) -> bool:
    """True when a command-line argument points into this directory, or a ``-m`` expression names ``bench``
    (``-m slow`` selects the slow tests, not the benchmarks)."""
    if "bench" in (config.option.markexpr or ""):
        return True
    root = Path(config.invocation_params.dir)
    for arg in config.args:
        p = root / arg.split("::", 1)[0]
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


@pytest.fixture(autouse=True)
def _single_threaded_blas():
    """Each test under threadpool_limits(1) (both OpenBLAS runtimes, libgomp) and, when torch is
    loaded, ``torch.set_num_threads(1)`` (restored after); ~1 ms."""
    if threadpool_limits is None:
        raise RuntimeError(
            "the benchmarks need threadpoolctl (pinned 3.8.0) to run single-threaded BLAS; "
            "install the project's test extra"
        )
    torch = sys.modules.get("torch")
    torch_threads = torch.get_num_threads() if torch is not None else None
    with threadpool_limits(limits=BLAS_THREADS):
        info = threadpool_info()
        bad = [i["filepath"] for i in info if i.get("num_threads") != BLAS_THREADS]
        assert not bad, f"thread pools not limited to {BLAS_THREADS}: {bad}"
        if torch is not None:
            torch.set_num_threads(BLAS_THREADS)
        try:
            yield info
        finally:
            if torch is not None:
                torch.set_num_threads(torch_threads)


# -- fixtures ---------------------------------------------------------------------------


@pytest.fixture(scope="session")
def rounds(request: pytest.FixtureRequest) -> int:
    """Timed rounds of an ordinary benchmark: ``--benchmark-min-rounds`` (pytest-benchmark's default 5)."""
    return max(1, int(request.config.getoption("benchmark_min_rounds")))


@pytest.fixture
def interleaved(benchmark, _single_threaded_blas) -> Interleaved:
    """An :class:`benchtools.Interleaved` bound to this test's ``benchmark``."""
    return Interleaved(benchmark)


@pytest.fixture(scope="session")
def known_problem():
    """Known-structure data (N = 1500), its signals, the 455-column candidate matrix and its deduplicated 416."""
    ds = known_structure_data(N_KNOWN, seed=KNOWN_SEED)
    signals = {**ds.inputs, "y": ds.output}
    terms = candidate_terms("y", list(KNOWN_INPUTS), ylag=3, xlag=3, degree=3)
    P = regressor_matrix(terms, signals)
    kept = list(dedupe(terms, P).kept)
    return {
        "dataset": ds,
        "signals": signals,
        "terms": terms,
        "P": P,
        "y": np.asarray(ds.output[3:]),
        "kept": kept,
        "P_kept": np.asfortranarray(P[:, kept]),
        "terms_kept": [terms[i] for i in kept],
    }
