"""Sweeps always aggregate: a job that raises, fails at composition, or dies leaves a failure or a
missing row in sweep.csv/sweep.md, with the basic and the joblib launcher (issue 15, item 2)."""

from __future__ import annotations

import csv
import os
import subprocess
import sys

import pytest

from workbench.runs.sweep import collect

from ..conftest import ROOT

TINY = ["experiment=tiny", "tracking=off", "pipelines=[cluster]"]
GOOD = "workbench.data.MRDamperData"
FAULTS = "tests.reliability.faults"


def _multirun(root, *args, faults=False):
    """``experiments/compare.py -m``; ``faults``: by way of ``tests.reliability.faults``, which adds its fault
    classes to the closed list of config classes (a ``_target_`` names nothing else)."""
    env = {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"}
    entry = ["-m", FAULTS] if faults else ["experiments/compare.py"]
    return subprocess.run(
        [sys.executable, *entry, "-m", *TINY, f"hydra.sweep.dir={root}", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


def _rows(root):
    return list(csv.DictReader((root / "sweep.csv").open()))


#: joblib starts worker processes that import the whole stack: tens of seconds on a busy machine
LAUNCHERS = ["basic", pytest.param("joblib", marks=pytest.mark.slow)]


def _launcher(name):
    if name == "joblib":
        pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
        return ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    return []


@pytest.mark.parametrize("launcher", LAUNCHERS)
def test_a_job_that_raises_is_a_failure_row(tmp_path, launcher):
    root = tmp_path / "raise"
    p = _multirun(root, f"data._target_={GOOD},{FAULTS}.DividingByZero", *_launcher(launcher), faults=True)
    assert p.returncode == 1, p.stderr[-3000:]
    assert "ZeroDivisionError" in p.stderr and "Traceback" not in p.stderr
    assert (root / "sweep.csv").exists() and (root / "sweep.md").exists()
    status = {r.job: (r.status, r.error) for r in collect(root).rows}
    assert status["0"] == ("ok", None)
    assert status["1"][0] == "failed" and "ZeroDivisionError: float division by zero" in status["1"][1]
    md = (root / "sweep.md").read_text()
    assert "job 1" in md and "ZeroDivisionError" in md


@pytest.mark.slow
@pytest.mark.parametrize("launcher", LAUNCHERS)
def test_config_mistakes_in_jobs_are_failure_rows(tmp_path, launcher):
    """An unknown key added with + (both jobs) and a bad value (one job)."""
    root = tmp_path / "config"
    p = _multirun(root, "+data.unknown=1", "seed=0,1", *_launcher(launcher))
    assert p.returncode == 2, p.stderr[-3000:]
    rows = collect(root).rows
    assert [r.status for r in rows] == ["failed", "failed"]
    assert all("unknown key(s) data.unknown; allowed: params, dt" in r.error for r in rows)
    agg = _rows(root)  # no job fitted anything: still one row per swept value and pipeline, counted failed
    assert [(r["pipeline"], r["runs"], r["failed"]) for r in agg] == [("cluster", "2", "2")]


def test_composition_error_of_one_job_still_aggregates(tmp_path):
    """Hydra composes the jobs in the launcher: job 1's bad type aborts the sweep there (before job 0
    ran, with the basic launcher); the sweep is still aggregated, the jobs that never ran as missing rows."""
    root = tmp_path / "compose"
    p = _multirun(root, "data.n_samples=900,abc")
    assert p.returncode == 2, p.stderr[-3000:]
    assert "Traceback" not in p.stderr and "n_samples" in p.stderr
    status = {r.job: r.status for r in collect(root).rows}
    assert status in ({"0": "ok", "1": "missing"}, {"0": "missing", "1": "missing"})  # Hydra composes ahead
    assert (root / "sweep.csv").exists() and "missing" in (root / "sweep.md").read_text()


@pytest.mark.slow
def test_joblib_worker_that_dies_still_aggregates(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher")
    root = tmp_path / "crash"
    p = _multirun(
        root,
        f"data._target_={GOOD},{FAULTS}.HardCrash",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        faults=True,
    )
    assert p.returncode != 0
    assert (root / "sweep.csv").exists(), p.stderr[-3000:]
    status = {r.job: r.status for r in collect(root).rows}
    # loky stops the whole pool when a worker dies: job 0 may have been cut short too
    assert status["1"] == "missing" and status["0"] in ("ok", "missing")
    assert "job 1" in (root / "sweep.md").read_text()
