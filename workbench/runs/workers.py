"""The pipelines of one run fitted side by side in processes (docs/design.md, "Parallel pipelines").

The pipelines of a comparison are independent given the data: each is fitted, evaluated and analysed on
its own (``evaluation.run_pipeline``). :func:`run_parallel` fits them in ``jobs`` processes, this one
included: the pipeline expected to take longest (:func:`longest_first`) in this process, the others in
``jobs - 1`` worker processes started with ``spawn`` (no inherited threads or locks: torch, BLAS and the
parent's logging handlers are not forked), each under the run's BLAS/OpenMP thread limit. Every
:class:`PipelineRun` is reported as it ends (a collector thread hands the workers' results over), so the
caller writes each result as soon as it exists, as in a serial run. The results are those of the serial
run (each fit draws from its own seeded generators, never from global state; tested): only the wall time
changes.

- Logging: a worker's records go through a queue to this process, which hands each to its own logger of
  the same name (its handlers, levels and files); a worker's lines start with its pipeline's name, as the
  lines of pipelines fitted side by side interleave in the run's log.
- Timeouts: ``pipeline_timeout_s`` is enforced where the pipeline runs (SIGALRM of that process's main
  thread, as in the serial run).
- Ctrl-C: workers ignore SIGINT; this process stops them, keeps the finished pipelines, marks the running
  ones ``interrupted`` and the others ``not run`` (:class:`RunInterrupted`).
- A worker that dies (killed, out of memory) breaks the pool: every pipeline not finished by then is
  recorded as failed with that reason (the finished ones are kept).
- A script that calls ``run`` with ``pipeline_jobs > 1`` needs the ``if __name__ == "__main__":`` guard of
  every ``spawn`` program (the workers import the script's main module); the command lines have it.
"""

from __future__ import annotations

import atexit
import contextlib
import ctypes
import logging
import logging.handlers
import multiprocessing
import os
import pickle
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from typing import Any

from threadpoolctl import threadpool_limits

from workbench.core.allocator import keep_freed_memory
from workbench.core.threads import blas_threads
from workbench.data import DataBundle
from workbench.runs.evaluation import PipelineSpec, run_pipeline
from workbench.runs.results import PipelineRun
from workbench.runs.settings import AnalysisSettings

log = logging.getLogger("workbench.runs")

__all__ = ["DataNotSendable", "RunInterrupted", "run_parallel", "usable_cores"]


class DataNotSendable(Exception):
    """The data bundle cannot be pickled for the worker processes (nothing was started)."""


class RunInterrupted(Exception):
    """Ctrl-C while pipelines ran in workers: ``runs`` holds every pipeline's record (finished, interrupted,
    not run), in the order given."""

    def __init__(self, runs: dict[str, PipelineRun], where: str) -> None:
        super().__init__(where)
        self.runs, self.where = runs, where


def usable_cores() -> int:
    """Cores this process may run on (its CPU affinity where the platform has one, else ``os.cpu_count()``)."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


# -- the worker side ------------------------------------------------------------------


#: environment variables that BLAS and OpenMP libraries read when they load
THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: a worker process's settings (set once by :func:`_init_worker`) and the pipeline it fits
_worker_state: dict[str, Any] = {"threads": 1, "pipeline": None}


def _name_the_pipeline(record: logging.LogRecord) -> bool:
    """Prefix a worker's log line with its pipeline's name (``classical: extended least squares: ...``): the
    lines of pipelines fitted side by side interleave in the run's log. Lines that start with it stay."""
    name = _worker_state["pipeline"]
    if name:
        msg = record.getMessage()
        if not msg.startswith(f"{name}:") and not msg.startswith(f"{name} "):
            record.msg, record.args = f"{name}: {msg}", None
    return True


#: prctl(2) option: the signal the kernel sends this process when the thread that started it ends
PR_SET_PDEATHSIG = 1


def end_with_parent(parent: int) -> bool:
    """Have the kernel end this process (SIGKILL) when ``parent`` ends, however it ends: a parent killed
    with SIGKILL (the OOM killer, ``kill -9``) runs no clean-up, and its workers would compute on, orphaned,
    holding a core and memory. Linux only (``prctl(PR_SET_PDEATHSIG)``); elsewhere nothing is set.

    Parameters
    ----------
    parent
        The pid of the process that started this one (checked after the call: a parent already gone ends
        this process at once).

    Returns
    -------
    bool
        Whether the kernel will end this process with its parent.
    """
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) != 0:
            return False
    except (OSError, AttributeError):
        return False
    if os.getppid() != parent:  # the parent ended before the call: nobody waits for this worker
        os._exit(1)
    return True


def _init_worker(queue: Any, level: int, threads: int, parent: int | None = None) -> None:
    """Worker start: SIGINT ignored (the parent stops the pool), every log record sent to ``queue``, and
    ``threads`` BLAS/OpenMP threads for every library this process loads (the environment, read by a library
    when it loads: torch's OpenMP, scipy's own OpenBLAS) or has loaded (threadpoolctl, for the rest of the
    worker's life; numpy's OpenBLAS came with this module's imports). A library at two threads per worker
    on two cores made a 0.2 s fit take 14 s (OpenBLAS threads spinning against the other worker). With
    ``parent``, the worker ends when that process does (:func:`end_with_parent`)."""
    if parent is not None:
        end_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    keep_freed_memory()  # as the command lines do (workbench.core.allocator)
    root = logging.getLogger()
    handler = logging.handlers.QueueHandler(queue)
    handler.addFilter(_name_the_pipeline)
    root.handlers[:] = [handler]
    root.setLevel(level)
    os.environ.update(dict.fromkeys(THREAD_VARIABLES, str(threads)))
    threadpool_limits(limits=threads)
    _worker_state["threads"] = threads
    atexit.register(_end_without_teardown)


def _end_without_teardown() -> None:
    """The worker's last act, once the pool has told it to stop: its standard streams flushed, then
    ``os._exit(0)``. Its records and results have been sent by then (multiprocessing flushes and joins its
    queues before the interpreter exits), and what is skipped -- the interpreter's teardown of torch, numba
    and the worker's arrays, 0.7 s of CPU -- is time the parent spends waiting in the pool's shutdown, after
    the last pipeline and before it writes the run's outputs. ``atexit`` runs its handlers in reverse order:
    those registered after it (a library imported during a fit) still run; those registered before it, at
    import, are skipped with the teardown (``logging.shutdown``: the worker's one handler puts records on the
    queue and holds nothing to flush). The exit status is 0 (a worker only exits when the pool tells it to)."""
    for stream in (sys.stdout, sys.stderr):
        with contextlib.suppress(Exception):
            stream.flush()
    os._exit(0)


def _fit_in_worker(entry: bytes, bundle: bytes, analysis: AnalysisSettings, timeout: float) -> PipelineRun:
    """``evaluation.run_pipeline`` of the pickled ``entry`` on the pickled ``bundle`` under the run's thread limit."""
    pipeline, data = pickle.loads(entry), pickle.loads(bundle)
    _worker_state["pipeline"] = pipeline.name
    with blas_threads(_worker_state["threads"]):
        return run_pipeline(pipeline, data, analysis, timeout)


def _pickled(obj: Any) -> tuple[bytes | None, str | None]:
    """(pickle of ``obj``, None), or (None, why it cannot be sent to a worker process)."""
    try:
        return pickle.dumps(obj, protocol=pickle.HIGHEST_PROTOCOL), None
    except Exception as exc:  # any object a user's pipeline holds may refuse (a lambda, an open file)
        return None, f"{type(exc).__name__}: {exc}"


# -- the parent side ------------------------------------------------------------------


class _LogRelay:
    """Hands the records arriving on a queue to the parent's loggers of the same names (a thread)."""

    def __init__(self, queue: Any) -> None:
        self.queue = queue
        self.thread = threading.Thread(target=self._relay, name="workbench-log-relay", daemon=True)
        self.thread.start()

    def _relay(self) -> None:
        while True:
            record = self.queue.get()
            if record is None:
                return
            logger = logging.getLogger(record.name)
            if logger.isEnabledFor(record.levelno):
                logger.handle(record)

    def stop(self) -> None:
        self.queue.put(None)
        self.thread.join(timeout=5.0)


def _stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel the queued work and end the worker processes now (their current fits are abandoned).

    ``ProcessPoolExecutor`` has no public way to end its workers before Python 3.14
    (``terminate_workers``): the processes are taken from the pool before ``shutdown`` forgets them."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5.0)


def run_parallel(
    entries: Sequence[PipelineSpec],
    bundle: DataBundle,
    analysis: AnalysisSettings,
    timeout: float,
    jobs: int,
    threads: int,
    finished: Callable[[PipelineRun], None],
) -> None:
    """Fit ``entries`` (:class:`~workbench.runs.evaluation.PipelineSpec`) in ``jobs`` processes, this one included: the longest
    (:func:`longest_first`) here, the others in ``jobs - 1`` worker processes under ``threads`` BLAS/OpenMP
    threads; ``finished`` is called with each :class:`PipelineRun` as it ends (one call at a time, from this
    thread or a collector thread). A pipeline that cannot be pickled (a user's object holding a lambda,
    say) is fitted here too, with a warning saying why; data that cannot be pickled:
    :class:`DataNotSendable` before anything starts. Ctrl-C raises :class:`RunInterrupted` with every
    entry's record."""
    data, why = _pickled(bundle)
    if data is None:
        raise DataNotSendable(f"the data cannot be sent to a worker process ({why})")
    order = longest_first(entries)
    local, remote = [order[0]], []
    for entry in order[1:]:
        blob, why = _pickled(entry)
        if blob is None:
            log.warning("pipeline %s cannot be sent to a worker process (%s): fitted in this process", entry.name, why)
            local.append(entry)
        else:
            remote.append((entry, blob))
    with _Workers(max(1, jobs - 1), threads, finished) as workers:
        for entry, blob in remote:
            workers.submit(entry, blob, data, analysis, timeout)
        workers.start_collecting()
        try:
            for entry in local:
                workers.running_here = entry.name
                log.info("fitting %s", entry.name)
                workers.record(run_pipeline(entry, bundle, analysis, timeout))
            workers.running_here = None
            workers.wait()
        except KeyboardInterrupt:
            records, running = workers.stop(entries)
            raise RunInterrupted(records, _where(running)) from None


class _Workers:
    """The worker pool of one run, its log relay and the thread that collects its results."""

    def __init__(self, n: int, threads: int, finished: Callable[[PipelineRun], None]) -> None:
        ctx = multiprocessing.get_context("spawn")
        self.queue = ctx.Queue()
        level = logging.getLogger("workbench").getEffectiveLevel()
        self.pool = ProcessPoolExecutor(
            n, mp_context=ctx, initializer=_init_worker, initargs=(self.queue, level, threads, os.getpid())
        )
        self.finished, self.lock, self.stopped = finished, threading.Lock(), threading.Event()
        self.futures: dict[Future[PipelineRun], PipelineSpec] = {}
        self.done: dict[str, PipelineRun] = {}
        self.running_here: str | None = None
        self.collector = threading.Thread(target=self._collect, name="workbench-results", daemon=True)

    def __enter__(self) -> _Workers:
        self.relay = _LogRelay(self.queue)
        return self

    def __exit__(self, *exc: object) -> None:
        self.pool.shutdown(wait=True, cancel_futures=True)
        self.relay.stop()

    def submit(self, entry: PipelineSpec, blob: bytes, data: bytes, analysis: AnalysisSettings, timeout: float) -> None:
        log.info("fitting %s (in a worker process)", entry.name)
        self.futures[self.pool.submit(_fit_in_worker, blob, data, analysis, timeout)] = entry

    def start_collecting(self) -> None:
        self.collector.start()

    def record(self, run: PipelineRun) -> None:
        """Keep ``run`` and report it (one report at a time)."""
        with self.lock:
            if not self.stopped.is_set():
                self.done[run.name] = run
                self.finished(run)

    def _collect(self) -> None:
        for fut in as_completed(self.futures):
            if self.stopped.is_set():
                return
            self.record(_result(fut, self.futures[fut]))

    def wait(self) -> None:
        """Until every worker's pipeline is recorded (interruptible: a Ctrl-C arrives here)."""
        while self.collector.is_alive():
            self.collector.join(timeout=0.2)

    def stop(self, entries: Sequence[PipelineSpec]) -> tuple[dict[str, PipelineRun], list[str]]:
        """After Ctrl-C: the workers ended; every entry's record (:func:`_interrupted`) and the names of
        the pipelines that were running (in ``entries`` order)."""
        with self.lock:
            self.stopped.set()
            busy = {e.name for f, e in self.futures.items() if f.running()} | {self.running_here}
            running = [e.name for e in entries if e.name in busy and e.name not in self.done]
            records = _interrupted(entries, dict(self.done), set(running))
        _stop_workers(self.pool)
        return records, running


def longest_first(entries: Sequence[PipelineSpec]) -> list[PipelineSpec]:
    """``entries`` by their pipeline's ``SCHEDULE_WEIGHT`` (default 1), largest first, else in the order given:
    the longest pipeline starts first, so the run ends when the longest does (the rest fit beside it)."""
    return sorted(entries, key=lambda e: -float(getattr(e.pipeline, "SCHEDULE_WEIGHT", 1)))


def _result(fut: Future[PipelineRun], entry: PipelineSpec) -> PipelineRun:
    """The worker's record, or a failed one when the worker died (every pipeline not finished by then fails:
    which one killed the pool cannot be told, and running it again could kill the next)."""
    try:
        return fut.result()
    except BrokenProcessPool as exc:
        run = PipelineRun(entry.name, entry.target, "failed")
        run.error = f"worker process died before the pipeline finished (BrokenProcessPool: {exc})"
        log.error("pipeline %s failed: %s", entry.name, run.error)
        return run


def _where(running: Sequence[str]) -> str:
    """Where a Ctrl-C came: ``during pipeline 'sem'`` or ``during pipelines 'sem', 'rbf'``."""
    names = ", ".join(repr(n) for n in running)
    return f"during pipeline {names}" if len(running) == 1 else f"during pipelines {names}"


def _interrupted(
    entries: Sequence[PipelineSpec], done: dict[str, PipelineRun], running: set[str]
) -> dict[str, PipelineRun]:
    """Every entry's record after Ctrl-C, in ``entries`` order: finished ones as they are, the ``running``
    ones ``interrupted``, the others ``not run``."""
    out: dict[str, PipelineRun] = {}
    for e in entries:
        if e.name in done:
            out[e.name] = done[e.name]
        elif e.name in running:
            out[e.name] = PipelineRun(e.name, e.target, "interrupted", "KeyboardInterrupt")
        else:
            out[e.name] = PipelineRun(e.name, e.target, "not run", "run interrupted before it")
    return out
