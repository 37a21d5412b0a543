"""Issue 32, classes 6 and 7: files, the run index and the command line -- results that were silently wrong
and tracebacks, each now a correct result or one clear error naming the key, file or value
(docs/reliability.md, "Reliability 4: silently wrong and tracebacks")."""

from __future__ import annotations

import json
import shutil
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
