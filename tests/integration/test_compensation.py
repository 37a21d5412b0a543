"""experiment=compensation end to end at small sizes: the models inverted to command the damper simulator."""

import json

import pytest

from workbench.app.config import to_run_spec
from workbench.app.main import run
from workbench.runs.compensation import CompensationSettings, Context
from workbench.tracking.compensation import compensation_tabs

SMALL = [
    "experiment=compensation",
    "pipelines=[cluster,sem]",
    "data.n_samples=1600",
    "data.n_identification=1000",
    "data.validation=[random]",
    "compensation.duration=1.2",
    "compensation.rate_limits=[null,50.0]",
    "compensation.static_velocities=21",
    "compensation.static_voltages=10",
]


def test_compensation_run_reports_every_controller_and_beats_the_passive_baselines(compose_cfg, tmp_path):
    report = run(compose_cfg(SMALL), output_dir=tmp_path)
    summary = json.loads((tmp_path / "summary.json").read_text())
    comp = summary["compensation"]
    assert set(comp["demands"]) == {"reference", "sine"} and comp["models"] == {
        "cluster": "polynomial",
        "sem": "polynomial",
    }
    ref = comp["demands"]["reference"]
    for p in ("cluster", "sem"):
        for mode in ("feedback", "feedforward"):
            m = ref["pipelines"][p][mode]
            assert 0.0 <= m["saturated_share"] <= 1.0 and m["rate_limit"] in (None, 50.0)
            assert m["nrmse"] < ref["baselines"]["constant"]["nrmse"]  # a model-based command beats constant E
    assert set(ref["baselines"]) == {"passive_off", "passive_on", "constant", "static_inverse"}
    assert ref["baselines"]["passive_off"]["rms_command"] == 0.0
    assert ref["baselines"]["passive_on"]["rms_command"] == pytest.approx(2.25)
    v = ref["verdict"]
    assert v["best_feedback"] in ("cluster", "sem") and v["improvement_over_passive"] > 1.0
    assert comp["rate_limit_selection"]["cluster"]["feedback"]["candidates"] == [None, 50.0]
    md = (tmp_path / "summary.md").read_text()
    assert "## Compensation" in md and "static inverse" in md
    assert report.compensation.demands["reference"].runs["cluster"]["feedback"].command.shape == (600,)
    # the recording: one tab per demand, its entities written
    assert [t.name for t in compensation_tabs(report.compensation)] == ["compensation: reference", "compensation: sine"]
    rrd = (tmp_path / "recording.rrd").read_bytes()
    for entity in ("/compensation/reference/force/target", "/compensation/sine/command/cluster_feedback"):
        assert entity.encode() in rrd


def test_compensation_settings_errors_name_the_key(compose_cfg):
    spec = to_run_spec(compose_cfg(["experiment=compensation", "compensation.e_max=-1"]))
    assert spec.error is not None and "compensation.e_max" in spec.error
    spec = to_run_spec(compose_cfg(["experiment=compensation", "compensation.modes=[sideways]"]))
    assert "compensation.modes" in spec.error
    assert to_run_spec(compose_cfg([])).compensation is None  # the plain comparison has none


def test_compensation_needs_the_damper_data():
    class Bundle:
        metadata = {"recipe": {"system": "bouc_wen"}}

    with pytest.raises(ValueError, match="data=mr_damper"):
        Context(Bundle(), CompensationSettings(), 1e6)


def test_the_neural_state_space_model_commands_the_damper_through_its_inverse(compose_cfg, tmp_path):
    """``neural_ss`` in the compensation experiment: inverted (kind ``neural_ss``), its commands within the
    actuator's range, its own model output the two-step predictor of the plant's measured forces."""
    tiny = [
        "catalog.neural_ss.training.epochs=2",
        "catalog.neural_ss.training.batches_per_epoch=5",
        "catalog.neural_ss.linear.orders=[2]",
    ]
    over = [o if not o.startswith("pipelines=") else "pipelines=[arx,neural_ss]" for o in SMALL]
    report = run(compose_cfg([*over, *tiny, "tracking=off"]), output_dir=tmp_path)
    comp = json.loads((tmp_path / "summary.json").read_text())["compensation"]
    assert comp["models"] == {"arx": "polynomial", "neural_ss": "neural_ss"}
    run_fb = report.compensation.demands["reference"].runs["neural_ss"]["feedback"]
    first = run_fb.first
    assert ((run_fb.command[first:] >= 0.0) & (run_fb.command[first:] <= 2.25)).all()
    assert first == report.runs["neural_ss"].fitted.max_lag + 2  # the inverse's max_lag (window + 1) + delay 1
    for mode in ("feedback", "feedforward"):
        assert comp["demands"]["reference"]["pipelines"]["neural_ss"][mode]["nrmse"] > 0.0
