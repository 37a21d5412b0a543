"""Timing helpers of the benchmarks: a benchmark interleaved with its references, memory per sample.

Every speed benchmark times its target and one or more *references* of the same
kind of work (BLAS for BLAS-bound code, a torch computation for torch code, a
plain Python loop for Python-loop code) in the **same rounds**::

    warm-up: ref_1, ref_2, ..., target          (discarded)
    round 1: ref_1, ref_2, ..., target
    round 2: ref_1, ref_2, ..., target
    ...

pytest-benchmark stays the harness: the references run in ``benchmark.pedantic``'s
``setup`` (called before every round and not timed by it), so its statistics
are the target's. A ratio is ``min(target) / min(reference)``: the minimum is
the round least disturbed by other work on the machine, and a burst of load
that slows both equally (the references bracket the target) cancels.

Two clocks are read around every call: wall time (``time.perf_counter``) and the
CPU time of this process and its waited-for children (``time.process_time`` +
``getrusage(RUSAGE_CHILDREN)``). The gated ``ratio_to_*`` use the CPU times: the
work is single-threaded (BLAS and torch pinned to one thread), so its CPU time
equals its wall time on a quiet machine, but time slices given to *other*
processes are not counted -- on a 2-core machine at load 7 a 25 ms call is
almost always pre-empted, and no round is undisturbed in wall time. What load
can still change (shared caches, memory bandwidth) is left to the minimum,
the same-kind reference and the gate's re-measurement. The wall-time ratios
are reported as ``wall_ratio_to_*`` (information).
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
import tracemalloc
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

try:
    import resource
except ImportError:  # pragma: no cover - not on POSIX: own CPU time only
    resource = None

BLAS_THREADS = 1


def cpu_clock() -> float:
    """CPU seconds of this process plus its terminated, waited-for children."""
    t = time.process_time()
    if resource is not None:
        ch = resource.getrusage(resource.RUSAGE_CHILDREN)
        t += ch.ru_utime + ch.ru_stime
    return t


@dataclass
class Series:
    """Seconds of one timed callable, one value per call: wall time ``times`` and CPU time ``cpu``."""

    label: str
    times: list[float] = field(default_factory=list)
    cpu: list[float] = field(default_factory=list)

    @property
    def best(self) -> float:
        """Minimum wall time."""
        return min(self.times)

    @property
    def best_cpu(self) -> float:
        """Minimum CPU time (what the gated ratios use)."""
        return min(self.cpu)

    @property
    def median(self) -> float:
        return statistics.median(self.times)

    def drop_first(self, n: int) -> None:
        del self.times[:n]
        del self.cpu[:n]


@dataclass(frozen=True)
class Ref:
    """A reference computation: ``label`` (what it is), ``fn`` (timed ``repeat`` times per round)."""

    label: str
    fn: Callable[[], Any]
    repeat: int = 1


def _timed(fn: Callable[[], Any], series: Series) -> Any:
    c0 = cpu_clock()
    t0 = time.perf_counter()
    out = fn()
    t1 = time.perf_counter()
    series.cpu.append(cpu_clock() - c0)
    series.times.append(t1 - t0)
    return out


class Interleaved:
    """``benchmark.pedantic`` of a target with references timed in the same rounds.

    ``run(target, refs, rounds=..)`` returns the target's result; afterwards
    ``self.target`` and ``self.refs[name]`` hold the per-round seconds (warm-up
    rounds dropped). With ``--benchmark-disable`` everything runs once.
    """

    def __init__(self, benchmark: Any) -> None:
        self.benchmark = benchmark
        self.target = Series("target")
        self.refs: dict[str, Series] = {}

    def run(self, target: Callable[[], Any], refs: Mapping[str, Ref], *, rounds: int, warmup_rounds: int = 1) -> Any:
        if rounds < 1:
            raise ValueError(f"rounds must be >= 1, got {rounds}")
        self.target = Series("target")
        self.refs = {name: Series(r.label) for name, r in refs.items()}

        def setup() -> None:
            for name, r in refs.items():
                for _ in range(r.repeat):
                    _timed(r.fn, self.refs[name])

        result = self.benchmark.pedantic(
            lambda: _timed(target, self.target), setup=setup, rounds=rounds, warmup_rounds=warmup_rounds, iterations=1
        )
        done = len(self.target.times)  # rounds + warm-up; 1 with --benchmark-disable (no warm-up)
        drop = done - min(rounds, done)
        self.target.drop_first(drop)
        for name, r in refs.items():
            self.refs[name].drop_first(drop * r.repeat)
        return result

    def ratio(self, ref: str) -> float:
        """min CPU time of the target / min CPU time of reference ``ref``."""
        return self.target.best_cpu / self.refs[ref].best_cpu

    def wall_ratio(self, ref: str) -> float:
        return self.target.best / self.refs[ref].best

    def report(self, ratios: Mapping[str, str], **extra: Any) -> dict[str, Any]:
        """Write ``extra_info``: target min/median, every reference's, and ``ratios`` (metric -> ref name)."""
        info: dict[str, Any] = {
            "min_s": self.target.best,
            "median_s": self.target.median,
            "cpu_min_s": self.target.best_cpu,
            "rounds": len(self.target.times),
            "blas_threads": BLAS_THREADS,
            "ratio_clock": "cpu",
        }
        for name, s in self.refs.items():
            info[f"{name}_reference"] = s.label
            info[f"{name}_min_s"] = s.best
            info[f"{name}_median_s"] = s.median
            info[f"{name}_cpu_min_s"] = s.best_cpu
        for metric, ref in ratios.items():
            if not metric.startswith("ratio_to_"):
                raise ValueError(f"ratio metric {metric!r} must start with 'ratio_to_' (gated lower-is-better)")
            info[metric] = self.ratio(ref)
            info[f"wall_{metric}"] = self.wall_ratio(ref)
        info.update(extra)
        self.benchmark.extra_info.update(info)
        return info


def interleave_plain(fns: Mapping[str, Callable[[], Any]], *, rounds: int, warmup_rounds: int = 1) -> dict[str, Series]:
    """Time several callables in the same rounds without the harness (fn_1, fn_2, ..., fn_1, ...)."""
    out = {name: Series(name) for name in fns}
    for _ in range(warmup_rounds + rounds):
        for name, fn in fns.items():
            _timed(fn, out[name])
    for s in out.values():
        s.drop_first(warmup_rounds)
    return out


# -- references of known cost ----------------------------------------------------------


def lstsq_ref(P: np.ndarray, y: np.ndarray) -> Ref:
    """One ``numpy.linalg.lstsq`` (LAPACK gelsd) of ``P`` (N, M), ``y`` (N,)."""
    return Ref(f"numpy.linalg.lstsq {P.shape[0]}x{P.shape[1]}", lambda: np.linalg.lstsq(P, y, rcond=None))


def python_loop_ref(n: int) -> Ref:
    """A plain CPython loop of ``n`` scalar multiply-adds (interpreter-bound work)."""

    def loop() -> float:
        s = 0.0
        for _ in range(n):
            s = s * 0.999 + 1.0
        return s

    return Ref(f"python loop of {n} scalar multiply-adds", loop)


def compiled_loop_ref(n: int) -> Ref:
    """A numba-compiled loop of ``n`` scalar multiply-adds (compiled code with a serial dependency, as the
    compiled free run's; compiled here, before any round, so that no round times the compilation)."""
    from numba import njit

    @njit
    def multiply_adds(count: int) -> float:
        s = 0.0
        for _ in range(count):
            s = s * 0.999 + 1.0
        return s

    multiply_adds(1)
    return Ref(f"numba loop of {n} scalar multiply-adds", lambda: multiply_adds(n))


def subprocess_ref(code: str, label: str | None = None) -> Ref:
    """``python -c code`` in a fresh interpreter (start-up and imports)."""
    cmd = [sys.executable, "-c", code]
    return Ref(label or f"python -c {code!r}", lambda: subprocess.run(cmd, check=True))


# -- memory -----------------------------------------------------------------------------


def traced_peak_bytes(fn: Callable[[], Any]) -> tuple[Any, int]:
    """(result, peak bytes allocated by ``fn()``) under ``tracemalloc`` (NumPy buffers included).

    Memory allocated before the call (inputs) is not counted; the result's own
    arrays are (subtract them to get the working memory).
    """
    was = tracemalloc.is_tracing()
    if not was:
        tracemalloc.start()
    try:
        tracemalloc.clear_traces()
        base, _ = tracemalloc.get_traced_memory()
        tracemalloc.reset_peak()
        out = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        if not was:
            tracemalloc.stop()
    return out, max(0, peak - base)
