"""Reliability 4, class 2: nothing read from a run directory, a model file or the command line runs code.

A config names classes of the closed list ``workbench.app.schema.TARGETS``; a ``_target_`` string is looked
up there, never imported. Each test plants what a hostile ``summary.json`` or override would carry and
checks that nothing ran (the victim file's bytes, a marker file) and that the error names the key.
"""

from __future__ import annotations

import json
import os
import pickle

import pytest

from workbench.app.config import build_pipeline, build_pipelines, data_builder, to_run_spec
from workbench.runs import ConfigError


class _Plant:
    """A pickle that creates a directory when unpickled (what ``torch.load(weights_only=False)`` would do)."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __reduce__(self):
        return (os.mkdir, (self.marker,))


def _summary_run(tmp_path, data: dict) -> str:
    run = tmp_path / "run"
    run.mkdir()
    summary = {
        "schema": "workbench.summary/1",
        "run_id": "x",
        "status": "ok",
        "config": {"seed": 0, "data": data},
        "data": {"fingerprint": "f"},
        "pipelines": {},
    }
    (run / "summary.json").write_text(json.dumps(summary))
    return str(run)


@pytest.mark.parametrize("target", ["builtins.open", "workbench.core.io.atomic_write", "io.open"])
def test_figures_never_calls_a_target_from_summary_json(tmp_path, capsys, target):
    pytest.importorskip("matplotlib")
    from workbench.app.figures import main as figures_main

    victim = tmp_path / "notes.txt"
    victim.write_bytes(b"the user's notes\n")
    kwargs = {"file": str(victim), "mode": "w"} if "open" in target else {"path": str(victim), "data": ""}
    run = _summary_run(tmp_path, {"_target_": target, **kwargs})
    assert figures_main([run]) == 2
    assert victim.read_bytes() == b"the user's notes\n"
    err = capsys.readouterr().err
    assert "data._target_" in err and target in err


def test_a_pickle_named_by_summary_json_is_never_loaded(tmp_path, capsys):
    pytest.importorskip("matplotlib")
    from workbench.app.figures import main as figures_main

    marker = tmp_path / "code-ran"
    blob = tmp_path / "weights.pt"
    blob.write_bytes(pickle.dumps(_Plant(str(marker))))
    run = _summary_run(tmp_path, {"_target_": "torch.load", "f": str(blob), "weights_only": False})
    assert figures_main([run]) == 2
    assert not marker.exists()
    assert "torch.load" in capsys.readouterr().err


@pytest.mark.parametrize(
    "data, key",
    [
        ({"_target_": "workbench.data.CSVData", "path": {"_target_": "builtins.open", "file": "VICTIM", "mode": "w"}},
         "data.path._target_"),
        ({"_target_": "workbench.data.CSVData", "inputs": [{"_target_": "builtins.open", "file": "VICTIM",
                                                            "mode": "w"}]}, "data.inputs[0]._target_"),
        ({"_target_": "builtins.open", "_partial_": True, "file": "VICTIM", "mode": "w"}, "data._target_"),
        ({"_target_": "workbench.data.MRDamperData", "_args_": ["VICTIM", "w"]}, "data._args_"),
        ({"_target_": "workbench.data.MRDamperData", "_partial_": True}, "data._partial_"),
    ],
)  # fmt: skip
def test_nested_or_hydra_special_keys_in_a_recorded_data_config_are_refused(tmp_path, data, key):
    victim = tmp_path / "notes.txt"
    victim.write_bytes(b"keep\n")
    data = json.loads(json.dumps(data).replace("VICTIM", str(victim)))
    with pytest.raises(ConfigError, match=key.replace("[", r"\[").replace("]", r"\]")):
        data_builder({"data": data})
    assert victim.read_bytes() == b"keep\n"


def test_a_command_line_target_is_looked_up_not_imported(compose_cfg, tmp_path):
    victim = tmp_path / "notes.txt"
    victim.write_bytes(b"keep\n")
    cfg = compose_cfg(["experiment=tiny", "tracking=off", "data._target_=builtins.print"])
    spec = to_run_spec(cfg)
    assert spec.error is not None and "data._target_='builtins.print'" in spec.error
    assert "workbench.data.MRDamperData" in spec.error  # the allowed classes are listed


def test_a_pipeline_or_part_target_outside_the_closed_list_never_runs(tmp_path):
    marker = tmp_path / "code-ran"
    with pytest.raises(ConfigError, match=r"catalog\.evil\._target_='os\.mkdir'"):
        build_pipeline({"_target_": "os.mkdir", "path": str(marker)}, "catalog.evil")
    node = {
        "_target_": "workbench.pipelines.cluster.ClusterPipeline",
        "refinement": {"_target_": "os.mkdir", "path": str(marker)},
    }
    with pytest.raises(ConfigError, match=r"catalog\.cluster\.refinement\._target_='os\.mkdir'"):
        build_pipeline(node, "catalog.cluster")
    cfg = {"pipelines": ["evil"], "catalog": {"evil": {"_target_": "os.mkdir", "path": str(marker)}}}
    with pytest.raises(ConfigError, match=r"catalog\.evil\._target_"):
        build_pipelines(cfg)
    assert not marker.exists()


def test_the_registered_conf_groups_still_build(compose_cfg):
    for data in ("mr_damper", "bouc_wen"):
        system = "noel_schoukens_2016" if data == "bouc_wen" else "leva_piroddi_2002"
        spec = to_run_spec(compose_cfg(["experiment=tiny", "tracking=off", f"data={data}", f"system={system}"]))
        assert spec.error is None, spec.error
        assert type(spec.data).__name__ in ("MRDamperData", "BoucWenData")
    spec = to_run_spec(compose_cfg(["tracking=off", "pipelines=[classical,cluster,sem,rbf,cluster_bic]"]))
    assert spec.error is None, spec.error
    assert [not isinstance(p.pipeline, Exception) for p in spec.pipelines] == [True] * 5
