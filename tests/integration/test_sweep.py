"""Multirun sweeps (basic, joblib, submitit_local, Ray launchers) and their aggregation."""

import csv
import importlib.util
import os
import re
import subprocess
import sys

import pytest

from workbench.runs.sweep import aggregate, collect, to_markdown

from ..conftest import ROOT

TINY = ["experiment=tiny", "tracking=off"]
#: stdout of the module's 2x2 sweep
_STDOUT: dict[str, str] = {}


def _multirun(sweep_dir, *args, env=None, timeout=600, rc=0):
    p = subprocess.run(
        [sys.executable, "experiments/compare.py", "-m", *TINY, f"hydra.sweep.dir={sweep_dir}", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    assert p.returncode == rc, p.stderr[-3000:]
    return p


@pytest.fixture(scope="module")
def sweep_2x2(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep") / "mr"
    p = _multirun(root, "seed=0,1", "data.output_noise=0.02,0.1", "pipelines=[classical,cluster]")
    _STDOUT["2x2"] = p.stdout
    return root


def test_a_sweep_prints_one_line_per_job_and_the_aggregate(sweep_2x2):
    """Each job: its status and headline metric, in one line (the full summary stays in its summary.md);
    then the aggregate table."""
    out = _STDOUT["2x2"]
    jobs = [line for line in out.splitlines() if line.startswith("job ")]
    assert sorted(line.split(":")[0] for line in jobs) == ["job 0", "job 1", "job 2", "job 3"]
    table = collect(sweep_2x2)
    for line in jobs:
        num = line.split(":")[0].split()[1]
        row = next(r for r in table.rows if r.job == num)
        rrse = row.summary["pipelines"]["cluster"]["validation"]["random"]["rrse"]
        # a model with free-run RRSE >= 1 or a diverged one reads "poor" / "diverged" in place of its RRSE
        assert re.match(rf"job {num}: ok; random: classical (rrse [0-9.e+-]+|poor|diverged), ", line), line
        assert f"cluster rrse {rrse:.3g}" in line
        assert (sweep_2x2 / num / "summary.md").exists()
    assert out.count("## ") <= (sweep_2x2 / "sweep.md").read_text().count("## ")  # no per-job summary printed
    assert (sweep_2x2 / "sweep.md").read_text().strip().splitlines()[0] in out


def test_2x2_multirun_is_aggregated(sweep_2x2):
    for name in ("sweep.csv", "sweep.md", "sweep_runs.csv"):
        assert (sweep_2x2 / name).exists()
    rows = list(csv.DictReader((sweep_2x2 / "sweep.csv").open()))
    assert {(r["data.output_noise"], r["pipeline"]) for r in rows} == {
        (n, p) for n in ("0.02", "0.1") for p in ("classical", "cluster")
    }
    per_job = list(csv.DictReader((sweep_2x2 / "sweep_runs.csv").open()))
    assert len({r["job"] for r in per_job}) == 4
    # the mean over seeds equals the mean of the two jobs' summaries
    table = collect(sweep_2x2)
    vals = [
        r.summary["pipelines"]["cluster"]["validation"]["random"]["rrse"]
        for r in table.rows
        if r.overrides["data.output_noise"] == "0.1"
    ]
    row = next(
        r for r in rows if r["data.output_noise"] == "0.1" and r["pipeline"] == "cluster" and r["set"] == "random"
    )
    assert float(row["rrse_mean"]) == pytest.approx(sum(vals) / 2, rel=1e-9)
    assert int(row["runs"]) == 2 and int(row["failed"]) == 0


def test_killed_and_failed_jobs_are_rows_not_gaps(sweep_2x2, tmp_path):
    import shutil

    root = tmp_path / "copy"
    shutil.copytree(sweep_2x2, root)
    (root / "1" / "summary.json").unlink()  # a job killed before writing its summary
    (root / "2" / "summary.json").write_text('{"schema": "workbench.summary/1", "status": "ok", "pipel')  # truncated
    table = collect(root)
    status = {r.job: r.status for r in table.rows}
    assert status == {"0": "ok", "1": "missing", "2": "failed", "3": "ok"}
    rows = aggregate(table)
    failed = {(r["data.output_noise"], r["pipeline"]): r["failed"] for r in rows if r["set"] == "random"}
    assert sum(failed.values()) == 4  # two bad jobs x two pipelines
    md = to_markdown(table, rows)
    assert "job 1" in md and "no summary.json" in md and "unreadable summary.json" in md


def test_failing_job_is_recorded_and_the_rest_completes(tmp_path):
    root = tmp_path / "fail"
    _multirun(root, "data.output_noise=-1,0.05", "pipelines=[cluster]", rc=2)  # all jobs ran; exit says one failed
    table = collect(root)
    by_noise = {r.overrides["data.output_noise"]: r for r in table.rows}
    assert by_noise["-1"].status == "failed" and "noise fraction" in by_noise["-1"].error
    assert by_noise["0.05"].status == "ok"
    assert "failed" in (root / "sweep.md").read_text()


@pytest.mark.slow
def test_rerun_into_same_directory_supersedes_old_results(tmp_path):
    root = tmp_path / "again"
    _multirun(root, "seed=0,1", "pipelines=[cluster]")
    _multirun(root, "seed=5", "pipelines=[cluster]")
    table = collect(root)
    assert [r.overrides["seed"] for r in table.rows] == ["5"]
    old = list((root / "superseded").iterdir())
    assert len(old) == 1 and {p.name for p in old[0].iterdir()} >= {"0", "1", "sweep.csv"}


def test_joblib_launcher(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher", reason="extra 'joblib' not installed")
    root = tmp_path / "joblib"
    _multirun(root, "seed=0,1", "pipelines=[cluster]", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    assert [r.status for r in collect(root).rows] == ["ok", "ok"]


@pytest.mark.slow
def test_submitit_local_launcher(tmp_path):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher", reason="extra 'submitit' not installed")
    root = tmp_path / "submitit"
    _multirun(root, "seed=0,1", "pipelines=[cluster]", "hydra/launcher=submitit_local")
    table = collect(root)
    assert [r.status for r in table.rows] == ["ok", "ok"]
    assert table.rows[0].summary["seed"] == 0 and table.rows[1].summary["seed"] == 1


@pytest.mark.skipif(
    importlib.util.find_spec("ray") is None or importlib.util.find_spec("hydra_plugins.hydra_ray_launcher") is None,
    reason="extra 'ray' not installed (pip install -e '.[ray]')",
)
def test_ray_launcher_on_loopback(tmp_path):
    root = tmp_path / "ray"
    _multirun(
        root,
        "seed=0,1",
        "pipelines=[cluster]",
        "hydra/launcher=ray_local",
        env={"RAY_USAGE_STATS_ENABLED": "0", "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0"},
    )
    assert [r.status for r in collect(root).rows] == ["ok", "ok"]


def test_collect_rejects_a_directory_that_is_not_a_sweep(tmp_path):
    with pytest.raises(ValueError, match="holds no job directories"):
        collect(tmp_path)
    with pytest.raises(ValueError, match="does not exist"):
        collect(tmp_path / "nope")
