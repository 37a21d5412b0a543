"""Model integrity: every model file carries a REQUIRED checksum, and ``load_run`` checks each model
against the checksum the summary records; hostile JSON (deep nesting) is a clear error."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from workbench.app.main import run
from workbench.app.outputs import load_model, load_run
from workbench.core.io import document_checksum, read_checked_json, read_json, write_checked_json

BOTH = ["experiment=tiny", "tracking=off", "pipelines=[cluster,rbf]"]


@pytest.fixture(scope="module")
def good_run(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("integrity")
    run(compose_cfg(BOTH), output_dir=out)
    return out


def _copy(good_run: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(good_run, dst)
    return dst


def _edit_first_parameter(doc: dict) -> None:
    """Change one coefficient of a polynomial model document, or one RBF weight."""
    if "parameters" in doc:
        doc["parameters"]["weight"][0] += 1.0
    else:
        doc["model"]["theta"][0] += 1e-3


@pytest.mark.parametrize("pipeline", ["cluster", "rbf"])
def test_every_model_file_carries_a_checksum(good_run, pipeline):
    doc = json.loads((good_run / "models" / f"{pipeline}.json").read_text())
    assert doc["checksum"] == document_checksum(doc)


@pytest.mark.parametrize("pipeline", ["cluster", "rbf"])
def test_an_edited_coefficient_is_refused(good_run, tmp_path, pipeline):
    run_dir = _copy(good_run, tmp_path)
    f = run_dir / "models" / f"{pipeline}.json"
    doc = json.loads(f.read_text())
    _edit_first_parameter(doc)
    f.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=rf"{pipeline}\.json: does not match its checksum"):
        load_model(f)


@pytest.mark.parametrize("pipeline", ["cluster", "rbf"])
def test_deleting_the_checksum_does_not_skip_it(good_run, tmp_path, pipeline):
    run_dir = _copy(good_run, tmp_path)
    f = run_dir / "models" / f"{pipeline}.json"
    doc = json.loads(f.read_text())
    _edit_first_parameter(doc)
    doc.pop("checksum")
    f.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=rf"{pipeline}\.json: carries no checksum"):
        load_model(f)


def test_load_run_checks_models_against_the_summary(good_run, tmp_path):
    """A model edited and re-checksummed consistently is still not the run's model: the summary records
    each model's checksum."""
    run_dir = _copy(good_run, tmp_path)
    summary = json.loads((run_dir / "summary.json").read_text())
    assert set(summary["model_checksums"]) == {"cluster", "rbf"}
    f = run_dir / "models" / "cluster.json"
    doc = json.loads(f.read_text())
    _edit_first_parameter(doc)
    write_checked_json(f, doc)
    load_model(f)  # a consistent file on its own
    with pytest.raises(ValueError, match=r"cluster\.json: checksum .* differs from the one .*summary\.json records"):
        load_run(run_dir)
    assert set(load_run(good_run).models) == {"cluster", "rbf"}


def test_deeply_nested_json_is_a_clear_error(tmp_path):
    f = tmp_path / "deep.json"
    f.write_text("[" * 200_000 + "]" * 200_000)
    with pytest.raises(ValueError, match=r"deep\.json: JSON nested 200000 levels deep, above the limit of 64"):
        read_json(f)
    with pytest.raises(ValueError, match="nested"):
        load_model(f)


def test_checked_json_round_trip(tmp_path):
    f = tmp_path / "d.json"
    c = write_checked_json(f, {"a": [1.0, 0.1, 1e-300], "b": {"c": "x"}})
    assert read_checked_json(f)["checksum"] == c
    f.write_text(f.read_text().replace("0.1", "0.10000000000000002"))
    with pytest.raises(ValueError, match="does not match its checksum"):
        read_checked_json(f)
