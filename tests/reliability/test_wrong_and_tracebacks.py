"""Issue 32, classes 6 and 7: files, the run index and the command line -- results that were silently wrong
and tracebacks, each now a correct result or one clear error naming the key, file or value
(docs/reliability.md, "Reliability 4: silently wrong and tracebacks")."""

from __future__ import annotations

import contextlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest

from workbench.app.main import exit_code, run
from workbench.app.outputs import load_model, load_run
from workbench.core.io import read_json, with_checksum
from workbench.data import CSVData, CSVFile, save_csv
from workbench.pipelines.polynomial import PolynomialFitted
from workbench.pipelines.rbf import RBFFitted
from workbench.runs.compensation import CompensationSettings

from ..conftest import ROOT

FAST = ["experiment=tiny", "tracking=off", "pipelines=[cluster]"]


@pytest.fixture(scope="module")
def good_run(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("wrong")
    run(compose_cfg(["experiment=tiny", "tracking=off", "pipelines=[cluster,rbf]"]), output_dir=out)
    return out


def _copy(good_run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(good_run, dst)
    return dst


def _doc(good_run: Path, name: str) -> dict:
    return json.loads((good_run / "models" / f"{name}.json").read_text())


# -- model files and summaries ---------------------------------------------------------------------


def test_a_duplicate_json_key_is_refused_naming_it(tmp_path):
    p = tmp_path / "d.json"
    p.write_text('{"a": 1, "b": {"c": 2, "c": 3}}')
    with pytest.raises(ValueError, match=r"d.json: JSON object names the key 'c' twice"):
        read_json(p)


def test_a_model_file_with_a_duplicate_key_is_refused(good_run, tmp_path):
    text = (good_run / "models" / "cluster.json").read_text()
    p = tmp_path / "cluster.json"
    p.write_text(text.replace('"pipeline": ', '"pipeline": "other", "pipeline": ', 1))
    with pytest.raises(ValueError, match="names the key 'pipeline' twice"):
        load_model(p)


def test_a_signals_map_contradicting_the_terms_is_refused(good_run):
    doc = _doc(good_run, "cluster")
    a, b = list(doc["signals"])[:2]
    doc["signals"][a], doc["signals"][b] = doc["signals"][b], doc["signals"][a]
    with pytest.raises(ValueError, match="signals .* contradict the model and its channels"):
        PolynomialFitted.from_dict(doc)


def test_an_output_named_like_an_input_is_refused(good_run):
    doc = _doc(good_run, "cluster")
    doc["output_name"] = doc["channels"][0]
    with pytest.raises(ValueError, match=f"output_name '{doc['channels'][0]}' is named like an input"):
        PolynomialFitted.from_dict(doc)
    rbf = _doc(good_run, "rbf")
    rbf["output_name"] = rbf["input_names"][0]
    rbf["scaling"]["output"] = {rbf["input_names"][0]: 1.0}
    with pytest.raises(ValueError, match="named like an input"):
        RBFFitted.from_dict(with_checksum(rbf))


def test_rbf_regressors_contradicting_the_lags_are_refused(good_run):
    rbf = _doc(good_run, "rbf")
    rbf["regressors"] = list(reversed(rbf["regressors"]))
    with pytest.raises(ValueError, match="regressors .* contradict the input names and lags"):
        RBFFitted.from_dict(with_checksum(rbf))


def test_scaling_none_beside_scales_other_than_one_is_refused(good_run):
    doc = _doc(good_run, "cluster")
    assert doc["scaling"]["kind"] == "maxabs"
    doc["scaling"]["kind"] = "none"
    with pytest.raises(ValueError, match="scaling.kind is 'none' .* not 1"):
        PolynomialFitted.from_dict(doc)


@pytest.mark.parametrize(
    "edit, msg",
    [
        (lambda s: s.__setitem__("schema", "workbench.summary/9"), "unsupported summary schema 'workbench.summary/9'"),
        (lambda s: s.__setitem__("pipelines", list(s["pipelines"])), "'pipelines' must be a JSON object, got a list"),
        (lambda s: s.__setitem__("config", [1]), "'config' must be a JSON object"),
    ],
    ids=["schema 9", "pipelines a list", "config a list"],
)
def test_a_summary_of_another_schema_or_shape_is_refused(good_run, tmp_path, edit, msg):
    d = _copy(good_run, tmp_path)
    summary = json.loads((d / "summary.json").read_text())
    edit(summary)
    (d / "summary.json").write_text(json.dumps(summary))
    with pytest.raises(ValueError, match=msg):
        load_run(d)


@pytest.mark.parametrize(
    "key, value, msg",
    [
        ("theta", lambda t: [str(x) for x in t], "theta must hold JSON numbers, got '"),
        ("theta", lambda t: [True] * len(t), "theta must hold JSON numbers, got True"),
        ("theta", lambda t: [[x] for x in t], "theta must be a list of numbers"),
    ],
    ids=["text", "bools", "nested"],
)
def test_a_model_files_parameters_must_be_numbers(good_run, key, value, msg):
    """Text, true/false or nested lists as θ were converted (true read as 1.0) and the model loaded."""
    doc = _doc(good_run, "cluster")
    doc["model"][key] = value(doc["model"][key])
    with pytest.raises(ValueError, match=msg):
        PolynomialFitted.from_dict(doc)


@pytest.mark.parametrize(
    "edit, msg",
    [
        (lambda d: d.__setitem__("pipeline", ""), "must be names .* got pipeline=''"),
        (lambda d: d.__setitem__("contributions", "x"), r"contributions must be \d+ finite numbers .* got 'x'"),
        (lambda d: d.__setitem__("contributions", [True] * len(d["model"]["theta"])), "contributions must be"),
    ],
    ids=["empty pipeline", "contributions text", "contributions bools"],
)
def test_a_model_files_names_and_contributions_are_checked(good_run, edit, msg):
    doc = _doc(good_run, "cluster")
    edit(doc)
    with pytest.raises(ValueError, match=msg):
        PolynomialFitted.from_dict(doc)


@pytest.mark.parametrize(
    "edit, msg",
    [
        (lambda d: d.__setitem__("x_mean", [str(v) for v in d["x_mean"]]), "x_mean is not an array of numbers"),
        (lambda d: d.__setitem__("x_mean", [True for _ in d["x_mean"]]), "x_mean is not an array of numbers"),
        (lambda d: d["parameters"].__setitem__("weight", [True] * len(d["parameters"]["weight"])), "weight is not"),
        (lambda d: d.__setitem__("name", 7), "name must be the pipeline's name .* got 7"),
        (lambda d: d.__setitem__("hyper", [1, 2]), r"hyper must be a JSON object, got list \[1, 2\]"),
    ],
    ids=["x_mean text", "x_mean bools", "weights bools", "name a number", "hyper a list"],
)
def test_an_rbf_model_files_fields_are_checked(good_run, edit, msg):
    rbf = _doc(good_run, "rbf")
    edit(rbf)
    with pytest.raises(ValueError, match=msg):
        RBFFitted.from_dict(with_checksum(rbf))


@pytest.mark.parametrize(
    "edit, msg",
    [
        (lambda s: s.__setitem__("status", 5), r"status 5 is not a run status \(one of \['ok', 'failed'"),
        (lambda s: s.__setitem__("status", "weird"), "status 'weird' is not a run status"),
        (lambda s: s.__setitem__("run_id", 12345), "'run_id' must be a string, got 12345"),
        (lambda s: s.__setitem__("error", {"a": 1}), "'error' must be a string"),
        (lambda s: s.__setitem__("seed", "zero"), "'seed' must be an integer, got 'zero'"),
        (lambda s: s.__setitem__("failed_pipelines", "cluster"), "'failed_pipelines' must be a list of pipeline names"),
        (lambda s: s["pipelines"].__setitem__("cluster", [1, 2]), r"pipelines\['cluster'\] must be a JSON object"),
        (lambda s: s["environment"].__setitem__("git_commit", 5), "environment.git_commit must be a string, got 5"),
    ],
    ids=[
        "status int",
        "status unknown",
        "run_id int",
        "error object",
        "seed text",
        "failed text",
        "entry list",
        "commit",
    ],
)
def test_a_summarys_fields_of_the_wrong_type_are_refused(good_run, tmp_path, edit, msg):
    """Each was read as is: the index showed status '5', compared a text seed, or raised AttributeError
    ('list' object has no attribute 'get'; 'int' object has no attribute 'removesuffix')."""
    from workbench.runs.records import run_record

    d = _copy(good_run, tmp_path)
    summary = json.loads((d / "summary.json").read_text())
    edit(summary)
    (d / "summary.json").write_text(json.dumps(summary))
    for read in (load_run, run_record):
        with pytest.raises(ValueError, match=msg):
            read(d)


# -- the run index (runs.py) -------------------------------------------------------------------------


def _runs(capsys, *argv):
    from workbench.app.runs import main

    rc = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture
def indexed(good_run, tmp_path, capsys):
    """An index of its own holding a copy of the good run (outputs/runs.sqlite beside outputs/run)."""
    outputs = tmp_path / "outputs"
    outputs.mkdir()
    d = shutil.copytree(good_run, outputs / "run")
    index = outputs / "runs.sqlite"
    rc, out, err = _runs(capsys, "--index", index, "index", "--rebuild")
    assert rc == 0 and "1 runs" in out, (out, err)
    return index, d


@pytest.mark.parametrize(
    "argv, msg",
    [
        (["list", "--where", "status<5"], r"'status' holds text .*'ok'.*, not numbers"),
        (["list", "--where", "data<1"], r"'data' holds text"),
        (["list", "--limit", "-1"], r"--limit must be 0 .* got -1"),
        (["list", "--columns", ",,,"], r"--columns ',,,' names no column"),
        (["prune", "--older-than", "-1"], r"--older-than must be a finite number of days >= 0, got -1.0"),
        (["prune", "--older-than", "nan"], r"--older-than must be .* got nan"),
        (["prune", "--older-than", "inf"], r"--older-than must be .* got inf"),
    ],
)
def test_run_index_arguments_that_selected_wrong_rows_are_refused(indexed, capsys, argv, msg):
    import re

    index, _ = indexed
    rc, out, err = _runs(capsys, "--index", index, *argv)
    assert rc == 2 and out == "" and len(err.strip().splitlines()) == 1 and re.search(msg, err), err


@pytest.mark.parametrize("what", ["", "/", "  "])
def test_an_empty_run_name_names_no_run(indexed, capsys, what):
    """``runs show ''`` said the empty name 'is ambiguous: it matches 1 runs' (every ref starts with '')."""
    index, d = indexed
    for argv in (["show", what], ["compare", what, d]):
        rc, out, err = _runs(capsys, "--index", index, *argv)
        assert rc == 2 and f"run {what!r} names no run" in err, err


def test_a_numeric_filter_still_selects(indexed, capsys):
    index, _ = indexed
    rc, out, _ = _runs(capsys, "--index", index, "list", "--where", "seed<5", "--columns", "ref,seed")
    assert rc == 0 and "1 of 1 runs" in out


@pytest.mark.parametrize("empty", ["zero bytes", "missing"])
def test_an_empty_index_beside_run_directories_says_how_to_rebuild(indexed, capsys, empty):
    index, _ = indexed
    index.unlink()
    for extra in ("-wal", "-shm"):
        Path(f"{index}{extra}").unlink(missing_ok=True)
    if empty == "zero bytes":
        index.write_bytes(b"")
    rc, out, _ = _runs(capsys, "--index", index, "list")
    assert rc == 0 and "0 of 0 runs" in out
    assert "1 run directory lie under" in out and "runs index --rebuild" in out


def test_show_and_list_escape_a_summarys_control_characters(indexed, capsys):
    index, d = indexed
    summary = json.loads((d / "summary.json").read_text())
    summary["error"] = "boom \x1b]0;owned\x07\x1b[2J"
    summary["run_id"] += "\x1b[31m"  # (a status is one of the run statuses: refused by name)
    (d / "summary.json").write_text(json.dumps(summary))
    assert _runs(capsys, "--index", index, "index", "--rebuild")[0] == 0
    for argv in (["show", d], ["list", "--columns", "ref,run_id,status,error"], ["list", "--format", "csv"]):
        rc, out, err = _runs(capsys, "--index", index, *argv)
        assert rc == 0, err
        assert "\x1b" not in out and "\x07" not in out
    assert "\\x1b]0;owned\\x07" in _runs(capsys, "--index", index, "show", d)[1]


@contextlib.contextmanager
def read_only_disk(where: Path, fill: Callable[[Path], None]) -> Iterator[Path]:
    """A tmpfs at ``where`` filled by ``fill`` and then remounted read-only (root only; skips the test where
    mounting is not allowed); unmounted afterwards."""
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=8m", "tmpfs", str(where)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode})")
    try:
        fill(where)
        subprocess.run(["mount", "-o", "remount,ro", str(where)], check=True, capture_output=True)
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_an_index_on_a_read_only_file_system_is_read_and_writes_are_refused_by_name(indexed, tmp_path, capsys):
    index, _ = indexed
    with read_only_disk(tmp_path / "ro", lambda w: shutil.copy(index, w / "runs.sqlite")) as ro:
        rc, out, err = _runs(capsys, "--index", ro / "runs.sqlite", "list")
        assert rc == 0 and "1 of 1 runs" in out, err
        assert not (ro / "runs.sqlite.lock").exists()
        rc, out, err = _runs(capsys, "--index", ro / "runs.sqlite", "index", "--rebuild")
        assert rc == 2 and f"run index {ro / 'runs.sqlite'} is read-only" in err and "Errno" not in err
        rc, out, err = _runs(capsys, "--index", ro / "other.sqlite", "list")
        assert rc == 2 and "read-only file system" in err and "does not exist" in err


# -- configuration ----------------------------------------------------------------------------------


def _refused(compose_cfg, overrides, tmp_path):
    """The error a run records before fitting anything (exit 2 on the command line)."""
    rep = run(compose_cfg(overrides), output_dir=tmp_path / "run")
    assert rep.error and rep.summary["status"] != "ok" and not rep.runs
    assert exit_code(rep.summary) == 2
    return rep.error


def test_a_loop_set_that_names_no_validation_set_is_refused(compose_cfg, tmp_path):
    err = _refused(compose_cfg, [*FAST, "analysis.loop_set=sine_2hz"], tmp_path)
    assert "analysis.loop_set 'sine_2hz' names no validation set" in err and "sine_1hz" in err


@pytest.mark.parametrize("key, value", [("sine_frequency_hz", 250.0), ("reference_cutoff_hz", 400.0)])
def test_a_demand_frequency_above_nyquist_is_refused(compose_cfg, tmp_path, key, value):
    overrides = ["experiment=compensation", "tracking=off", "pipelines=[cluster]", f"compensation.{key}={value}"]
    err = _refused(compose_cfg, overrides, tmp_path)
    assert f"compensation.{key} = {value} Hz is at or above the data's Nyquist frequency 250 Hz" in err


@pytest.mark.parametrize("mean", [-0.1, 2.5, float("nan")])
def test_a_reference_mean_outside_the_actuators_range_is_refused(mean):
    with pytest.raises(ValueError, match=r"compensation.reference_mean must lie in the actuator's range \[0, e_max"):
        CompensationSettings(reference_mean=mean)


def _csv(tmp_path, name="a.csv", n=400):
    rng = np.random.default_rng(0)
    e = rng.uniform(0, 2, n)
    f = np.convolve(e, [0.5, 0.3], mode="same")
    return save_csv(tmp_path / name, {"t": 0.01 * np.arange(n), "E": e, "F": f})


def test_an_identification_file_also_given_as_a_validation_file_is_refused(tmp_path):
    ident = _csv(tmp_path)
    for other in (str(ident), str(tmp_path / "." / "a.csv")):
        data = CSVData(
            identification=str(ident),
            validation={"check": other},
            inputs=["E"],
            output="F",
            file=CSVFile(time_column="t"),
        )
        with pytest.raises(ValueError, match=r"validation.check: .* is the identification file .* too"):
            data.build(0)
    second = _csv(tmp_path, "b.csv")
    data = CSVData(
        identification=str(ident),
        validation={"b": str(second), "c": str(second)},
        inputs=["E"],
        output="F",
        file=CSVFile(time_column="t"),
    )
    with pytest.raises(ValueError, match="validation.c: .* is the file of validation set 'b' too"):
        data.build(0)


def test_units_for_an_unknown_channel_are_refused(tmp_path):
    ident = _csv(tmp_path)
    data = CSVData(
        path=str(ident), inputs=["E"], output="F", file=CSVFile(time_column="t", units={"E": "V", "Fx": "N"})
    )
    with pytest.raises(ValueError, match=r"file.units: unknown channel\(s\) \['Fx'\]"):
        data.build(0)
    ok = CSVData(
        path=str(ident), inputs=["E"], output="F", file=CSVFile(time_column="t", units={"E": "V", "F": "N", "t": "s"})
    )
    assert ok.build(0).identification.units["F"] == "N"


def test_overwrite_replaces_the_previous_runs_figures(compose_cfg, tmp_path):
    out = tmp_path / "run"
    run(compose_cfg(FAST), output_dir=out)
    (out / "figures").mkdir()
    (out / "figures" / "free_run.png").write_bytes(b"old figure")
    rep = run(compose_cfg([*FAST, "overwrite=true", "seed=1"]), output_dir=out)
    assert rep.summary["status"] == "ok" and not (out / "figures").exists()


@pytest.mark.parametrize("fmt, msg", [("", "names no format"), (",", "names no format"), ("pdf,jpgx", "'jpgx'")])
def test_figures_format_that_writes_nothing_is_refused(good_run, tmp_path, capsys, fmt, msg):
    pytest.importorskip("matplotlib")
    from workbench.app.figures import main

    d = _copy(good_run, tmp_path)
    assert main([str(d), "--format", fmt]) == 2
    err = capsys.readouterr().err
    assert f"--format {fmt!r}" in err and msg in err and len(err.strip().splitlines()) == 1
    assert not (d / "figures").exists()


def test_figures_of_a_summary_whose_pipelines_is_a_list(good_run, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from workbench.app.figures import main

    d = _copy(good_run, tmp_path)
    summary = json.loads((d / "summary.json").read_text())
    summary["pipelines"] = list(summary["pipelines"])
    (d / "summary.json").write_text(json.dumps(summary))
    assert main([str(d), "--format", "png"]) == 2
    assert "'pipelines' must be a JSON object, got a list" in capsys.readouterr().err


def test_a_sweep_figures_title_counts_the_runs_it_draws():
    pytest.importorskip("matplotlib")
    from types import SimpleNamespace

    from workbench.figures.sweep import drawn_runs

    rows = [SimpleNamespace(job=str(j), overrides={"seed": j}) for j in range(4)]
    recs = [
        {"job": "0", "rrse": 0.1, "diverged": False},
        {"job": "1", "rrse": None, "diverged": True},
        {"job": "2", "rrse": None, "diverged": False},
    ]
    assert drawn_runs(SimpleNamespace(rows=rows), recs, "rrse") == "2 of 4 runs drawn; mean ± std over 2 seed(s)"
    assert drawn_runs(SimpleNamespace(rows=rows[:1]), recs[:1], "rrse") == "1 runs drawn; mean ± std over 1 seed(s)"


# -- tracebacks of the command line -------------------------------------------------------------------

ENV = {**os.environ, "PYTHONPATH": str(ROOT), "WORKBENCH_RUN_INDEX": "off"}


@pytest.mark.parametrize("delay", [0.2, 0.7])
def test_ctrl_c_during_the_first_imports_is_one_line_and_exit_130(tmp_path, delay):
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), *FAST, f"hydra.run.dir={tmp_path / 'run'}"]
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
    time.sleep(delay)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    assert "Traceback" not in err and err.strip().splitlines()[-1].startswith("interrupted")


@pytest.mark.parametrize(
    "override, msg",
    [
        ("seed=1.5", "Error merging override seed=1.5; Value '1.5' of type 'float' could not be converted to Integer"),
        ("overwrite=maybe", "Value 'maybe' is not a valid bool"),
    ],
)
def test_a_value_of_the_wrong_type_is_one_line_without_omegaconfs_template(tmp_path, override, msg):
    """The line repeated OmegaConf's unfilled template: "...; Value '$VALUE' of type '$VALUE_TYPE' could not
    be converted to Integer"."""
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), *FAST, override, f"output_dir={tmp_path / 'r'}"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, timeout=300)
    errors = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert r.returncode == 2 and len(errors) == 1 and msg in errors[0], r.stderr[-2000:]
    assert "$VALUE" not in r.stderr and "Traceback" not in r.stderr


def test_a_read_only_working_directory_is_reported_as_read_only(tmp_path):
    with read_only_disk(tmp_path / "ro", lambda w: None) as ro:
        cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), *FAST]
        r = subprocess.run(cmd, capture_output=True, text=True, env=ENV, cwd=ro, timeout=120)
    assert r.returncode == 2
    assert "Read-only file system: 'outputs'" in r.stderr and f"in the working directory {ro}" in r.stderr
    assert "No such file" not in r.stderr and "Traceback" not in r.stderr


def test_a_memory_limit_is_reported_as_one_and_not_as_a_missing_library():
    code = "from workbench.core.lazy import import_module\nimport_module('workbench.narx._compiled')\n"

    def limit():
        resource.setrlimit(resource.RLIMIT_AS, (1_500_000_000, resource.RLIM_INFINITY))

    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, env=ENV, preexec_fn=limit, timeout=120
    )
    if r.returncode == 0:
        pytest.skip("numba loads within 1.5 GB of address space on this machine")
    assert "MemoryError" in r.stderr and "ulimit -v 1464843 kB" in r.stderr, r.stderr[-2000:]


#: what OmegaConf's cleanup raises on a half-built node when a Ctrl-C lands inside it
CLEANUP_ERROR = "'NoneType' object has no attribute '_invalidate_flags_cache'"


def compose_raising(monkeypatch, composition) -> None:
    """``hydra.main`` replaced by one whose composition runs ``composition()`` (which raises), argv as the
    command's."""
    import hydra

    def main(**_):
        return lambda task: composition

    monkeypatch.setattr(hydra, "main", main)
    monkeypatch.setattr("sys.argv", ["experiments/compare.py"])


def test_an_error_raised_while_handling_ctrl_c_is_the_interruption(monkeypatch, capsys):
    """Ctrl-C during Hydra's composition once ended in OmegaConf's cleanup raising AttributeError on a half-built
    node (a traceback, exit 1, on a loaded machine): an exception whose context is a KeyboardInterrupt is the
    interruption, one line and exit 130."""
    from workbench.app import main as app_main

    def composition():
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt:
            raise AttributeError(CLEANUP_ERROR) from None

    compose_raising(monkeypatch, composition)
    assert app_main._hydra_main("compare", lambda cfg, status: None) == 130
    assert capsys.readouterr().err.strip() == "interrupted"
    assert not app_main.interrupted_by_ctrl_c(ValueError("x"))


def test_an_error_after_a_received_sigint_is_the_interruption_even_without_the_chain(monkeypatch, capsys):
    """OmegaConf can re-raise its own error without the KeyboardInterrupt in the chain (a fresh clone's CI: Ctrl-C
    0.7 s into the command, a traceback and exit 1): the SIGINT the entry point's handler saw decides."""
    from workbench.app import entry
    from workbench.app import main as app_main

    monkeypatch.setitem(entry._SIGINT, "received", False)
    with pytest.raises(KeyboardInterrupt):  # the handler launch installs: Python's behaviour, remembered
        entry._on_sigint(signal.SIGINT, None)
    assert entry.ctrl_c_received()

    def composition():
        raise AttributeError(CLEANUP_ERROR)

    compose_raising(monkeypatch, composition)
    assert app_main._hydra_main("compare", lambda cfg, status: None) == 130
    assert capsys.readouterr().err.strip() == "interrupted"
    monkeypatch.setitem(entry._SIGINT, "received", False)  # without the signal the same error is a bug: shown
    with pytest.raises(AttributeError):
        app_main._hydra_main("compare", lambda cfg, status: None)
