"""SIGTERM ends every process a run started, as Ctrl-C does (issue 32, class 8): the run's own workers
(``pipeline_jobs``), joblib's loky workers and the resource trackers; what finished is kept, exit 143."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from workbench.app.sweep_outputs import sweep_table
from workbench.core.interrupts import EXIT_TERMINATED, Terminated, sigterm_as_interrupt, terminated

from ..conftest import ROOT

ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
#: an RBF network that trains until it is stopped
LONG_RBF = [
    "catalog.rbf.one_step.epochs=1000000",
    "catalog.rbf.stopping.patience=1000000",
    "catalog.rbf.free_run.epochs=0",
]


def _start(args: list[str], log: Path) -> subprocess.Popen:
    flags = [a for a in args if a.startswith("-")]
    cmd = [sys.executable, "experiments/compare.py", *flags, "experiment=tiny", "tracking=off"]
    cmd += [a for a in args if not a.startswith("-")]
    return subprocess.Popen(cmd, cwd=ROOT, env=ENV, stdout=log.open("w"), stderr=subprocess.STDOUT)


def _wait_for(p: subprocess.Popen, ready, timeout: float = 300) -> list[psutil.Process]:
    """Poll until ``ready(children)`` (every descendant of ``p`` seen so far); returns them all."""
    seen: dict[int, psutil.Process] = {}
    deadline = time.monotonic() + timeout
    while True:
        assert p.poll() is None, "the run ended before it was terminated"
        assert time.monotonic() < deadline, "the run never got there"
        try:
            for c in psutil.Process(p.pid).children(recursive=True):
                seen.setdefault(c.pid, c)
        except psutil.NoSuchProcess:
            pass
        if ready(list(seen.values())):
            return list(seen.values())
        time.sleep(0.2)


def _survivors(procs: list[psutil.Process], within: float = 20.0) -> list[str]:
    """The processes still running ``within`` seconds after their run ended (zombies count as ended)."""
    deadline = time.monotonic() + within
    while True:
        alive = []
        for c in procs:
            try:
                if c.is_running() and c.status() != psutil.STATUS_ZOMBIE:
                    alive.append(c)
            except psutil.NoSuchProcess:
                pass
        if not alive or time.monotonic() > deadline:
            break
        time.sleep(0.5)
    names = []
    for c in alive:
        try:
            names.append(f"{c.pid}: {' '.join(c.cmdline())[:120]}")
            c.kill()  # the test's own clean-up: never leave them running
        except psutil.NoSuchProcess:
            pass
    return names


def _terminate(p: subprocess.Popen, procs: list[psutil.Process], log: Path) -> str:
    p.send_signal(signal.SIGTERM)
    try:
        p.wait(240)
    finally:
        if p.poll() is None:
            p.kill()
    assert not _survivors(procs), f"still running after SIGTERM: {_survivors(procs)}"
    return log.read_text()


def _is_python_worker(c: psutil.Process) -> bool:
    try:
        return "resource_tracker" not in " ".join(c.cmdline())
    except psutil.NoSuchProcess:
        return False


def test_sigterm_in_the_command_lines_is_a_keyboard_interrupt_that_fires_once():
    """The command lines' SIGTERM handler (``_hydra_main``): ``Terminated``, a KeyboardInterrupt, so every
    layer that ends its workers on Ctrl-C does so on SIGTERM; a second SIGTERM while stopping is ignored;
    the previous handler is back after the block."""
    before = signal.getsignal(signal.SIGTERM)
    with sigterm_as_interrupt():
        with pytest.raises(KeyboardInterrupt) as info:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler runs between bytecodes: at once
        assert isinstance(info.value, Terminated) and terminated()
        os.kill(os.getpid(), signal.SIGTERM)  # while stopping: ignored, nothing raised
        time.sleep(0.1)
    assert signal.getsignal(signal.SIGTERM) == before and EXIT_TERMINATED == 143


@pytest.mark.slow
def test_sigterm_to_a_run_with_pipeline_workers_ends_them_and_keeps_what_finished(tmp_path):
    out, log = tmp_path / "run", tmp_path / "run.log"
    p = _start(["pipelines=[cluster,rbf]", "pipeline_jobs=2", *LONG_RBF, f"output_dir={out}"], log)
    procs = _wait_for(p, lambda cs: any(_is_python_worker(c) for c in cs) and (out / "partial").exists())
    text = _terminate(p, procs, log)
    assert p.returncode == 143 and "terminated (SIGTERM)" in text and "Traceback" not in text, text[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted"
    assert summary["pipelines"]["cluster"]["status"] == "ok" and (out / "models" / "cluster.json").is_file()


@pytest.mark.slow
def test_sigterm_to_a_serial_run_keeps_what_finished(tmp_path):
    out, log = tmp_path / "run", tmp_path / "run.log"
    p = _start(["pipelines=[cluster,rbf]", *LONG_RBF, f"output_dir={out}"], log)
    procs = _wait_for(p, lambda cs: (out / "partial" / "models" / "cluster.json").exists())
    text = _terminate(p, procs, log)
    assert p.returncode == 143 and "terminated (SIGTERM)" in text and "Traceback" not in text, text[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interrupted"] == "during pipeline 'rbf' (SIGTERM)"
    assert summary["pipelines"]["cluster"]["status"] == "ok" and not (out / "partial").exists()


@pytest.mark.slow
def test_sigterm_to_a_joblib_multirun_ends_its_workers_and_trackers(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    root, log = tmp_path / "sweep", tmp_path / "sweep.log"
    args = ["-m", "pipelines=[cluster]", f"hydra.sweep.dir={root}", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    p = _start([*args, "seed=range(0,6)"], log)
    procs = _wait_for(
        p,
        lambda cs: (
            sum(_is_python_worker(c) for c in cs) >= 2 and any((root / str(i) / ".hydra").is_dir() for i in (0, 1))
        ),
    )
    assert any("resource_tracker" in " ".join(c.cmdline()) for c in procs if c.is_running())
    text = _terminate(p, procs, log)
    assert p.returncode == 143 and "terminated (SIGTERM)" in text and "Traceback" not in text, text[-3000:]
    rows = sweep_table(root).rows  # aggregated on the way out: the jobs that never ran are missing rows
    assert len(rows) == 6 and (root / "sweep.md").is_file()
    assert "6 jobs; swept: seed;" in (root / "sweep.md").read_text()


def test_sighup_is_handled_like_sigterm():
    """SIGHUP (the terminal closed) ended the run at once, as SIGTERM did before: no ``finally``, the
    workers of ``pipeline_jobs`` and their resource tracker left running."""
    from workbench.core.interrupts import exit_status, terminated_by

    before = signal.getsignal(signal.SIGHUP)
    with sigterm_as_interrupt():
        with pytest.raises(KeyboardInterrupt) as info:
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(5)
        assert isinstance(info.value, Terminated) and info.value.signal_name == "SIGHUP"
        assert terminated_by() == "SIGHUP" and exit_status() == 129
        os.kill(os.getpid(), signal.SIGTERM)  # while stopping: ignored
        time.sleep(0.1)
    assert signal.getsignal(signal.SIGHUP) == before


def test_a_worker_ends_when_its_parent_is_killed(tmp_path):
    """SIGKILL (the OOM killer) of a run with ``pipeline_jobs`` left its workers computing, orphaned:
    ``end_with_parent`` has the kernel end them with it."""
    pidfile = tmp_path / "worker.pid"
    worker = (
        "import os, time; from workbench.runs.workers import end_with_parent\n"
        f"assert end_with_parent(os.getppid()); open({str(pidfile)!r}, 'w').write(str(os.getpid())); time.sleep(120)\n"
    )
    parent = f"import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', {worker!r}]); time.sleep(120)\n"
    p = subprocess.Popen([sys.executable, "-c", parent], env=ENV)
    try:
        deadline = time.monotonic() + 60
        while not (pidfile.exists() and pidfile.read_text()):
            assert time.monotonic() < deadline and p.poll() is None, "the worker never started"
            time.sleep(0.1)
        child = psutil.Process(int(pidfile.read_text()))
        p.kill()
        p.wait(30)
        assert not _survivors([child], within=10), "the worker outlived its killed parent"
    finally:
        if p.poll() is None:
            p.kill()


@pytest.mark.slow
def test_sighup_to_a_run_with_pipeline_workers_ends_them_and_keeps_what_finished(tmp_path):
    out, log = tmp_path / "run", tmp_path / "run.log"
    p = _start(["pipelines=[cluster,rbf]", "pipeline_jobs=2", *LONG_RBF, f"output_dir={out}"], log)
    procs = _wait_for(p, lambda cs: any(_is_python_worker(c) for c in cs) and (out / "partial").exists())
    p.send_signal(signal.SIGHUP)
    try:
        p.wait(240)
    finally:
        if p.poll() is None:
            p.kill()
    assert not _survivors(procs), "still running after SIGHUP"
    text = log.read_text()
    assert p.returncode == 129 and "terminated (SIGHUP)" in text and "Traceback" not in text, text[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["pipelines"]["cluster"]["status"] == "ok"


def test_a_run_started_with_nohup_still_ignores_sighup():
    """``nohup`` starts the run with SIGHUP ignored: it must go on when the terminal closes."""
    previous = signal.signal(signal.SIGHUP, signal.SIG_IGN)
    try:
        with sigterm_as_interrupt():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGHUP)
            time.sleep(0.1)
            assert not terminated()
        assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, previous)
