"""No setting silently ignored or meaningless; output names checked before computing; clear messages
instead of tracebacks. Every case is refused by name (one line, exit 2, nothing computed) or works."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import workbench.app.main as app_main
from workbench.app.main import aggregate_main, run
from workbench.app.outputs import OutputLocationError
from workbench.data import CSVData, CSVFile, save_csv
from workbench.runs.sweep import SWEEP_ID, collect

from ..conftest import ROOT

FAST = ["experiment=tiny", "tracking=off", "pipelines=[cluster]"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _cli(tmp_path: Path, *overrides: str, multirun: bool = False) -> subprocess.CompletedProcess:
    where = f"hydra.sweep.dir={tmp_path / 'm'}" if multirun else f"hydra.run.dir={tmp_path / 'run'}"
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), *(["-m"] if multirun else []), *overrides, where]
    return subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=300)


@pytest.fixture
def no_compute(monkeypatch):
    monkeypatch.setattr(app_main, "run_experiment", lambda spec: pytest.fail("computed before the check"))


def _refused(compose_cfg, overrides, tmp_path):
    """The error a run records without computing (spec.error) or raises before computing."""
    rep = run(compose_cfg(overrides), output_dir=tmp_path / "run")
    assert rep.error and rep.summary["status"] != "ok" and not rep.runs
    return rep.error


# -- 3. silently ignored or meaningless settings -----------------------------------------------------


def test_a_nonexistent_experiment_fails_by_name(tmp_path):
    r = _cli(tmp_path, "experiment=tinyy", "tracking=off")
    assert r.returncode == 2, r.stderr[-1500:]
    assert "experiment=tinyy: no such experiment; available:" in r.stderr and "tiny" in r.stderr
    assert not (tmp_path / "run" / "summary.json").exists() and "fitting" not in r.stderr


@pytest.mark.parametrize("key", ["phi_input", "velocity_input"])
def test_removed_analysis_keys_are_refused_by_name(compose_cfg, key):
    with pytest.raises(Exception, match=key):
        compose_cfg([*FAST, f"analysis.{key}=v"])


def _sign_csv(tmp_path: Path) -> Path:
    t = np.arange(400) * 0.01
    u = np.sin(2 * np.pi * t)
    y = np.cumsum(u) * 0.01
    return save_csv(tmp_path / "d.csv", {"t": t, "u": u, "s": np.sign(u), "y": y})


def test_a_continuous_multi_valued_channel_is_refused(tmp_path):
    path = _sign_csv(tmp_path)
    data = CSVData(str(path), inputs=["u", "s"], output="y", file=CSVFile(time_column="t"), multi_valued="u")
    with pytest.raises(ValueError, match=r"multi_valued: 'u' must take only the values -1, 0 and \+1"):
        data.build(0)
    CSVData(str(path), inputs=["u", "s"], output="y", file=CSVFile(time_column="t"), multi_valued="s").build(
        0
    )  # a sign: fine


def test_no_inputs_is_refused(compose_cfg, tmp_path):
    assert "inputs: empty list" in _refused(compose_cfg, [*FAST, "data.inputs=[]"], tmp_path)


@pytest.mark.parametrize(
    "override, msg",
    [
        ("pipeline_timeout_s=-1", "pipeline_timeout_s must be a number of seconds > 0"),
        ("blas_threads=0", "blas_threads must be an integer >= 1"),
        ("catalog.cluster.name=other", "catalog.cluster.name: 'other' is not used"),
        ("analysis.divergence_factor=1e-300", "analysis.divergence_factor must be >= 1"),
        ("data.params=spencer_1997", "data.params='spencer_1997' but system='leva_piroddi_2002'"),
    ],
)
def test_ignored_or_meaningless_settings_are_refused_by_name(compose_cfg, tmp_path, override, msg):
    import re

    err = _refused(compose_cfg, [*FAST, override], tmp_path)
    assert re.search(msg, err), err


def test_system_selects_the_parameter_set_and_the_summary_records_it(compose_cfg, tmp_path):
    rep = run(compose_cfg([*FAST, "system=spencer_1997"]), output_dir=tmp_path)
    assert rep.summary["config"]["system"]["name"] == "spencer_1997"
    assert rep.data.identification.metadata["recipe"]["params"]["k0"] == 46.9  # the data used that set


def test_a_variant_pipeline_keeps_the_files_name(compose_cfg, tmp_path):
    """``+pipeline@catalog.mine=cluster`` carries the file's ``name: cluster``: not a user's setting."""
    rep = run(compose_cfg([*FAST[:2], "+pipeline@catalog.mine=cluster", "pipelines=[mine]"]), output_dir=tmp_path)
    assert rep.summary["pipelines"]["mine"]["status"] == "ok"


# -- 3. aggregate folds in only this sweep's jobs ------------------------------------------------------


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep") / "m"
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), "-m", *FAST, "seed=0,1", f"hydra.sweep.dir={root}"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return root


def test_a_job_copied_from_another_sweep_is_not_folded_in(sweep, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    shutil.copytree(sweep, a)
    shutil.copytree(sweep, b)
    (b / SWEEP_ID).write_text("another-sweep")
    summary = json.loads((b / "1" / "summary.json").read_text())
    assert summary["sweep_id"] == (a / SWEEP_ID).read_text()  # every job records its sweep
    summary["sweep_id"] = "another-sweep"
    (b / "1" / "summary.json").write_text(json.dumps(summary))
    shutil.copytree(b / "1", a / "2")  # a job of sweep b, copied into sweep a
    table = collect(a)
    row = next(r for r in table.rows if r.job == "2")
    assert row.status == "failed" and "belongs to another sweep" in row.error and row.summary is None
    assert [r.status for r in table.rows if r.job != "2"] == ["ok", "ok"]
    assert any("2/ belongs to another sweep" in m for m in table.messages)


# -- 4. output names ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "name",
    ["/tmp/elsewhere.rrd", "../up.rrd", "summary.json", "summary.md", "compare.log", "models/rec.rrd", ".hidden.rrd"],
)
def test_the_recording_name_is_a_plain_file_name_in_the_run_directory(compose_cfg, tmp_path, no_compute, name):
    cfg = compose_cfg(["experiment=tiny", "tracking=rerun", "pipelines=[cluster]", f"tracking.recording={name}"])
    with pytest.raises(OutputLocationError, match=r"tracking.recording=.* must be a plain file name ending in \.rrd"):
        run(cfg, output_dir=tmp_path / "run")
    assert not (tmp_path / "run" / "summary.json").exists()


def test_a_recording_onto_the_summary_cannot_claim_complete_outputs(compose_cfg, tmp_path):
    """The reported case: ``tracking.recording=summary.json`` made the summary claim complete outputs."""
    cfg = compose_cfg(["experiment=tiny", "tracking=rerun", "pipelines=[cluster]", "tracking.recording=summary.json"])
    with pytest.raises(OutputLocationError):
        run(cfg, output_dir=tmp_path / "run")


# -- 6. tracebacks and unclear messages -------------------------------------------------------------------


def test_aggregate_of_a_job_whose_summary_is_a_list(sweep, tmp_path, capsys):
    root = shutil.copytree(sweep, tmp_path / "m")
    (root / "1" / "summary.json").write_text("[1, 2, 3]")
    assert aggregate_main([str(root), "--no-recording"]) == 0
    row = next(r for r in collect(root).rows if r.job == "1")
    assert row.status == "failed" and "a JSON list, not an object" in row.error


def test_aggregate_with_sweep_csv_a_directory(sweep, tmp_path, capsys):
    root = shutil.copytree(sweep, tmp_path / "m")
    (root / "sweep.csv").unlink(missing_ok=True)
    (root / "sweep.csv").mkdir()
    assert aggregate_main([str(root), "--no-recording"]) == 2
    err = capsys.readouterr().err
    assert "sweep.csv is not a file" in err and "Traceback" not in err


@pytest.mark.parametrize(
    "override, key",
    [
        ("data.simulation.e_std=-1", "data.simulation.e_std must be a non-negative finite number"),
        ("data.simulation.x_std=-1", "data.simulation.x_std must be a non-negative finite number"),
        ("+data.x_std=1", "data.x_std (moved to data.simulation.x_std)"),
    ],
)
def test_messages_name_the_config_key(compose_cfg, tmp_path, override, key):
    assert key in _refused(compose_cfg, [*FAST, override], tmp_path)


def test_an_unknown_group_option_is_named_not_called_a_write_failure(tmp_path):
    r = _cli(tmp_path, "data=nonexistent")
    assert r.returncode == 2
    assert "cannot write" not in r.stderr and "Could not find 'data/nonexistent'" in r.stderr
    assert "available options: bouc_wen, csv" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_launcher_without_its_extra_gets_an_install_hint():
    from hydra.errors import MissingConfigException

    exc = MissingConfigException("In 'hydra/config': Could not find 'hydra/launcher/joblib'\n\nAvailable options"
                                 " in 'hydra/launcher':\n\tbasic", missing_cfg_file="hydra/launcher/joblib")  # fmt: skip
    msg = app_main._user_error(exc)
    assert "pip install -e '.[joblib]'" in msg and "cannot write" not in msg


def test_readme_says_channel_expressions_need_quoting():
    text = (ROOT / "README.md").read_text()
    assert "'data.inputs=[E,v,sign(v)]'" in text and "quote" in text.lower()
