"""Issue 32, classes 6 and 7: files, the run index and the command line -- results that were silently wrong
and tracebacks, each now a correct result or one clear error naming the key, file or value
(docs/reliability.md, "Reliability 4: silently wrong and tracebacks")."""

from __future__ import annotations

import contextlib
import json
import shutil
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from workbench.app.main import run
from workbench.app.outputs import load_model, load_run
from workbench.core.io import read_json, with_checksum
from workbench.pipelines.polynomial import PolynomialFitted
from workbench.pipelines.rbf import RBFFitted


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
    summary["status"] = "failed\x1b[31m"
    (d / "summary.json").write_text(json.dumps(summary))
    assert _runs(capsys, "--index", index, "index", "--rebuild")[0] == 0
    for argv in (["show", d], ["list", "--columns", "ref,status,error"], ["list", "--format", "csv"]):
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
