"""Crash safety: atomic outputs, a job SIGKILLed mid-sweep, re-running into the same directory."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from workbench.app.main import run
from workbench.app.sweep_outputs import sweep_table
from workbench.core import io as core_io
from workbench.runs.sweep import aggregate, collect, to_markdown

from ..conftest import ROOT

TINY = ["experiment=tiny", "tracking=off"]
FAST = TINY + ["pipelines=[cluster]"]


class Interrupted(BaseException):
    """Stands for a KeyboardInterrupt / kill arriving in the middle of a write."""


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def _temporaries(root: Path) -> list[Path]:
    """Hidden files and the staging/old sets of the output writer (Hydra's ``.hydra/`` and the run's
    directory claim ``.workbench.lock``, which stays by design, excepted)."""
    return [
        p
        for p in root.rglob(".*")
        if (p.is_file() and p.parent.name != ".hydra" and p.name != ".workbench.lock")
        or p.name.startswith((".wb-staging.", ".wb-old."))
    ]


@pytest.mark.parametrize("where", ["replace", "fsync"])
def test_interrupted_summary_write_keeps_the_previous_summary(compose_cfg, tmp_path, monkeypatch, where):
    cfg = compose_cfg(FAST)
    run(cfg, output_dir=tmp_path)
    before = (tmp_path / "summary.json").read_bytes()
    real_replace, real_fsync = os.replace, os.fsync

    def replace(src, dst, *a, **k):
        if Path(dst).name == "summary.json":
            raise Interrupted("killed while renaming summary.json")
        return real_replace(src, dst, *a, **k)

    def fsync(fd):  # the temporary file (in the staging directory) holds a partial document at this point
        if any(tmp_path.rglob(".summary.json.*")):
            raise Interrupted("killed while writing summary.json")
        return real_fsync(fd)

    monkeypatch.setattr(core_io.os, where, replace if where == "replace" else fsync)
    with pytest.raises(Interrupted):
        run(compose_cfg(FAST + ["seed=7", "overwrite=true"]), output_dir=tmp_path)
    assert (tmp_path / "summary.json").read_bytes() == before  # the old, complete summary
    assert json.loads(before)["seed"] == 0
    assert not _temporaries(tmp_path), _temporaries(tmp_path)


def test_interrupted_first_write_leaves_no_summary(compose_cfg, tmp_path, monkeypatch):
    """No summary at all (the sweep reports the job as missing) rather than a truncated one."""
    real = os.replace

    def replace(src, dst, *a, **k):
        if Path(dst).name == "summary.json":
            raise Interrupted()
        return real(src, dst, *a, **k)

    monkeypatch.setattr(core_io.os, "replace", replace)
    with pytest.raises(Interrupted):
        run(compose_cfg(FAST), output_dir=tmp_path)
    assert not (tmp_path / "summary.json").exists() and not _temporaries(tmp_path)


def test_interrupted_model_write_leaves_no_truncated_model(compose_cfg, tmp_path, monkeypatch):
    """Killed while the model document is being written (before fsync/rename)."""
    monkeypatch.setattr(core_io.os, "fsync", lambda fd: (_ for _ in ()).throw(Interrupted()))
    with pytest.raises(Interrupted):
        run(compose_cfg(FAST), output_dir=tmp_path)
    assert not (tmp_path / "models" / "cluster.json").exists() and not _temporaries(tmp_path)


def test_recording_failure_does_not_lose_the_summary(compose_cfg, tmp_path, monkeypatch):
    """An interrupted recording save: the error is recorded, the summary written, no stray file."""
    real = os.replace

    def replace(src, dst, *a, **k):
        if Path(dst).suffix == ".rrd":
            raise OSError("disk full while saving the recording")
        return real(src, dst, *a, **k)

    monkeypatch.setattr(os, "replace", replace)
    rep = run(compose_cfg(["experiment=tiny", "tracking=rerun", "pipelines=[cluster]"]), output_dir=tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert "disk full" in s["recording_error"] and s["pipelines"]["cluster"]["status"] == "ok"
    assert not (tmp_path / "recording.rrd").exists() and not _temporaries(tmp_path)
    assert rep.summary["recording_error"] == s["recording_error"]


# -- a real SIGKILL mid-sweep ------------------------------------------------------------


def _sweep(root: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "experiments/compare.py", "-m", *TINY, f"hydra.sweep.dir={root}", "pipelines=[rbf]", *args],
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.slow
def test_sigkill_mid_sweep_leaves_finished_jobs_intact_and_reports_the_killed_one(tmp_path):
    root = tmp_path / "killed"
    # job 0 trains 1 epoch (seconds); job 1 would train for ever: it is killed mid-run
    p = _sweep(
        root,
        "catalog.rbf.one_step.epochs=1,1000000",
        "catalog.rbf.stopping.patience=1000000",
        "catalog.rbf.free_run.epochs=0",
    )
    deadline = time.monotonic() + 240
    try:
        while not (root / "1" / ".hydra" / "overrides.yaml").exists():
            assert p.poll() is None, p.stderr.read()[-2000:]
            assert time.monotonic() < deadline, "job 1 never started"
            time.sleep(0.2)
        time.sleep(1.0)  # well inside job 1's training
        done0 = _digest(root / "0")
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait(30)
    assert p.returncode == -signal.SIGKILL
    assert "summary.json" in done0 and _digest(root / "0") == done0  # finished job untouched
    assert not (root / "1" / "summary.json").exists() and not _temporaries(root / "1")
    assert not (root / "sweep.csv").exists()  # the sweep never reached its end
    table = collect(root)
    assert {r.job: r.status for r in table.rows} == {"0": "ok", "1": "missing"}
    rows = aggregate(table)
    by_epochs = {r["catalog.rbf.one_step.epochs"]: r for r in rows if r["set"] == "random"}
    assert by_epochs["1"]["failed"] == 0 and by_epochs["1000000"]["failed"] == 1
    assert "job 1" in to_markdown(table, rows) and "no summary.json" in to_markdown(table, rows)

    # re-running a sweep into the same directory moves the partial one aside: nothing mixes
    p2 = subprocess.run(
        [
            sys.executable,
            "experiments/compare.py",
            "-m",
            *TINY,
            f"hydra.sweep.dir={root}",
            "pipelines=[cluster]",
            "seed=3",
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert p2.returncode == 0, p2.stderr[-2000:]
    table = collect(root)
    assert [(r.job, r.status, r.overrides.get("seed")) for r in table.rows] == [("0", "ok", "3")]
    (old,) = (root / "superseded").iterdir()
    assert {q.name for q in old.iterdir()} == {"0", "1", "multirun.yaml", ".wb-sweep-id", ".wb-sweep-jobs.json"}
    assert _digest(old / "0") == done0


def test_job_directory_missing_according_to_multirun_yaml(tmp_path):
    """The launcher died before creating a job's directory: the row is 'missing', not a gap."""
    root = tmp_path / "gap"
    (root / "0").mkdir(parents=True)
    (root / "0" / "summary.json").write_text(
        json.dumps({"schema": "workbench.summary/1", "status": "ok", "pipelines": {}})
    )
    (root / "multirun.yaml").write_text("hydra:\n  overrides:\n    task:\n    - seed=0,1,2\n")
    table = sweep_table(root)  # Hydra's expansion of multirun.yaml's overrides (a sweep of an earlier version)
    assert [(r.job, r.status) for r in table.rows] == [("0", "ok"), ("1", "missing"), ("2", "missing")]
    assert any("2 job(s)" in m for m in table.messages)
