"""Nothing lost under concurrency: a run directory is claimed atomically before anything is written; a
refused or failed re-run leaves the good run's ``.hydra/`` record alone; ``overwrite=true`` replaces only
the workbench's own files; a SIGKILL mid-fit keeps the pipelines already finished."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from workbench.app.main import run
from workbench.app.outputs import OutputExistsError, load_run

from ..conftest import ROOT

FAST = ["experiment=tiny", "tracking=off", "pipelines=[cluster]"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cmd(run_dir: Path, *overrides: str) -> list[str]:
    return [sys.executable, str(ROOT / "experiments" / "compare.py"), *FAST, f"hydra.run.dir={run_dir}", *overrides]


def _cli(run_dir: Path, *overrides: str) -> subprocess.CompletedProcess:
    return subprocess.run(_cmd(run_dir, *overrides), capture_output=True, text=True, env=ENV, timeout=300)


def _recorded_seed(run_dir: Path) -> int:
    return yaml.safe_load((run_dir / ".hydra" / "config.yaml").read_text())["seed"]


def _overrides(run_dir: Path) -> list[str]:
    return yaml.safe_load((run_dir / ".hydra" / "overrides.yaml").read_text())


def test_two_runs_into_the_same_directory_one_wins_the_other_is_refused(tmp_path):
    out = tmp_path / "run"
    procs = [
        subprocess.Popen(_cmd(out, f"seed={s}"), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
        for s in (1, 2)
    ]
    results = [(p.wait(300), p.stderr.read()) for p in procs]
    codes = sorted(c for c, _ in results)
    assert codes == [0, 2], results
    loser = next(err for c, err in results if c == 2)
    assert "in use by another run" in loser or "not empty" in loser, loser
    got = load_run(out)  # the winner's set, whole
    assert got.summary["status"] == "ok" and list(got.models) == ["cluster"]
    assert _recorded_seed(out) == got.summary["seed"], "the .hydra record is not the run whose outputs are there"
    assert f"seed={got.summary['seed']}" in _overrides(out)


def test_a_refused_rerun_does_not_rewrite_the_good_runs_hydra_record(tmp_path):
    out = tmp_path / "run"
    assert _cli(out, "seed=1").returncode == 0
    before = {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()}
    r = _cli(out, "seed=2")
    assert r.returncode == 2 and "not empty" in r.stderr
    assert {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()} == before
    refused = list((out / "refused").glob("*/.hydra/overrides.yaml"))
    assert len(refused) == 1 and "seed=2" in yaml.safe_load(refused[0].read_text())  # kept, elsewhere


def test_a_failed_rerun_does_not_rewrite_the_good_runs_hydra_record(tmp_path):
    out = tmp_path / "run"
    assert _cli(out, "seed=1").returncode == 0
    before = {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()}
    r = _cli(out, "seed=2", "overwrite=true", "catalog.cluster.selection.criterion=nonsense")
    assert r.returncode == 1, r.stderr[-2000:]
    assert {p.name: p.read_bytes() for p in (out / ".hydra").iterdir()} == before
    assert load_run(out).summary["seed"] == 1
    failed = [p for p in (out / "failed").iterdir() if p.is_dir()]
    assert len(failed) == 1 and "seed=2" in yaml.safe_load((failed[0] / ".hydra" / "overrides.yaml").read_text())


def test_a_successful_overwrite_records_its_own_config(tmp_path):
    out = tmp_path / "run"
    assert _cli(out, "seed=1").returncode == 0
    assert _cli(out, "seed=2", "overwrite=true").returncode == 0
    assert _recorded_seed(out) == 2 == load_run(out).summary["seed"]
    assert not list(out.glob(".wb-hydra.*"))


def test_a_directory_claimed_by_a_live_run_is_refused_in_process(compose_cfg, tmp_path):
    from workbench.app.claims import claim_directory, release_directory

    out = tmp_path / "run"
    holder = subprocess.Popen(
        [sys.executable, "-c", f"import sys; sys.path.insert(0, {str(ROOT)!r})\n"
         "from workbench.app.claims import claim_directory\nimport time\n"
         f"claim_directory({str(out)!r}); print('held', flush=True); time.sleep(60)"],
        stdout=subprocess.PIPE, text=True, env=ENV,
    )  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(OutputExistsError, match=rf"in use by another run \(pid {holder.pid}\)"):
            run(compose_cfg(FAST), output_dir=out)
        assert not (out / "summary.json").exists()
    finally:
        holder.kill()
        holder.wait()
    claim_directory(out)  # free again once the holder is gone (the lock dies with its process)
    release_directory(out)


# -- overwrite replaces only the workbench's own files --------------------------------------------------


def test_overwrite_never_deletes_a_users_file(compose_cfg, tmp_path):
    out = tmp_path / "run"
    run(compose_cfg(FAST), output_dir=out)
    (out / "models" / "important.txt").write_text("my notes")
    (out / "notes.txt").write_text("mine too")
    with pytest.raises(OutputExistsError, match=r"models/important\.txt is not a workbench file"):
        run(compose_cfg(FAST + ["seed=4", "overwrite=true"]), output_dir=out)
    assert (out / "models" / "important.txt").read_text() == "my notes"
    (out / "models" / "important.txt").unlink()
    run(compose_cfg(FAST + ["seed=4", "overwrite=true"]), output_dir=out)
    assert (out / "notes.txt").read_text() == "mine too" and load_run(out).summary["seed"] == 4


# -- SIGKILL mid-fit ------------------------------------------------------------------------------------


def test_sigkill_mid_fit_keeps_the_finished_pipelines(tmp_path):
    """cluster finishes in a second; the RBF then trains for minutes: a SIGKILL during its training must
    leave cluster's model and results on disk, readable as a (partial) set."""
    out = tmp_path / "run"
    cmd = [
        sys.executable,
        str(ROOT / "experiments" / "compare.py"),
        "experiment=tiny",
        "tracking=off",
        "pipelines=[cluster,rbf]",
        "catalog.rbf.one_step.epochs=100000",
        "catalog.rbf.stopping.patience=100000",
        f"hydra.run.dir={out}",
    ]
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    partial = out / "partial"
    try:
        deadline = time.monotonic() + 240
        while not (partial / "summary.json").exists() and time.monotonic() < deadline and p.poll() is None:
            time.sleep(0.2)
        assert (partial / "summary.json").exists(), "no result written after the first pipeline finished"
        time.sleep(1.0)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    got = load_run(partial)
    assert list(got.models) == ["cluster"] and got.summary["status"] == "incomplete"
    assert got.summary["pipelines"]["cluster"]["status"] == "ok"
    assert got.summary["pipelines"]["cluster"]["validation"], "the finished pipeline's metrics are missing"
    assert "rbf" not in got.summary["pipelines"] or got.summary["pipelines"]["rbf"]["status"] != "ok"


def test_a_finished_run_leaves_no_partial_set(compose_cfg, tmp_path):
    run(compose_cfg(["experiment=tiny", "tracking=off", "pipelines=[cluster,sem]"]), output_dir=tmp_path)
    assert not (tmp_path / "partial").exists() and set(load_run(tmp_path).models) == {"cluster", "sem"}


def test_partial_summary_is_written_after_every_pipeline(compose_cfg, tmp_path, monkeypatch):
    from workbench.app import outputs

    seen = []
    real = outputs.write_partial

    def spy(report, out, written):
        real(report, out, written)
        seen.append(sorted(json.loads((out / "partial" / "summary.json").read_text())["pipelines"]))
        assert sorted(written) == seen[-1]  # each finished model written once, the summary names their checksums
        assert sorted(p.stem for p in (out / "partial" / "models").iterdir()) == seen[-1]

    monkeypatch.setattr(outputs, "write_partial", spy)
    run(compose_cfg(["experiment=tiny", "tracking=off", "pipelines=[cluster,sem]"]), output_dir=tmp_path)
    assert seen == [["cluster"], ["cluster", "sem"]]
