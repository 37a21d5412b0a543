"""The side-by-side comparison end to end, at tiny sizes (experiment=tiny)."""

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from hydra.errors import ConfigCompositionException
from hydra.utils import instantiate

from workbench.app.main import run
from workbench.pipelines.base import Pipeline

from ..conftest import ROOT

TINY = ["experiment=tiny", "tracking=off"]


@pytest.mark.parametrize("data", ["mr_damper", "mr_damper_sine"])
@pytest.mark.parametrize("system", ["leva_piroddi_2002", "spencer_1997"])
def test_every_config_composes_and_instantiates(compose_cfg, data, system):
    cfg = compose_cfg([f"data={data}", f"system={system}"])
    for name, node in cfg.catalog.items():
        pipe = instantiate(node, _convert_="all")
        assert isinstance(pipe, Pipeline) and pipe.name == name
    builder = instantiate(cfg.data, _convert_="all")
    assert builder.params["k0"] == {"leva_piroddi_2002": 15.0, "spencer_1997": 46.9}[system]


def test_csv_config_requires_a_path(compose_cfg, tmp_path):
    cfg = compose_cfg(["data=csv_damper", f"data.path={tmp_path / 'rec.csv'}"])
    assert instantiate(cfg.data, _convert_="all").path.endswith("rec.csv")


@pytest.mark.parametrize(
    "override, key",
    [
        ("catalog.cluster.foo=1", "catalog.cluster.foo"),
        ("data.nope=1", "data.nope"),
        ("tracking.enabled=maybe", "tracking.enabled"),
    ],
)
def test_schema_rejects_unknown_keys_and_wrong_types(compose_cfg, override, key):
    with pytest.raises(ConfigCompositionException, match=key.split(".")[-1]):
        compose_cfg([override])


@pytest.fixture(scope="module")
def tiny_report(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("tiny")
    return run(compose_cfg(TINY), output_dir=out)


def test_end_to_end_summary(tiny_report):
    out = tiny_report.output_dir
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "ok" and list(s["pipelines"]) == [
        "arx",
        "oe",
        "classical",
        "cluster",
        "sem",
        "rbf",
        "neural_ss",
    ]
    fps = {p["data_fingerprint"] for p in s["pipelines"].values()}
    assert fps == {s["data"]["fingerprint"]}  # every pipeline saw the same data
    for name, p in s["pipelines"].items():
        assert p["n_parameters"] > 0
        assert set(p["validation"]) == {"random", "sine_3hz", "sine_1hz", "loading_unloading"}
        for v in p["validation"].values():
            if not v["diverged"]:
                assert math.isfinite(v["rrse"]) and v["rrse"] > 0
        assert (out / "models" / f"{name}.json").exists()
        loop = p["validation"]["sine_1hz"]
        assert 0 <= loop["branch_distance"] < 1 and 0 <= loop["measured_branch_distance"] < 2
    # the markdown table lists every pipeline with its RRSE on every set
    md = (out / "summary.md").read_text()
    for name in ("classical", "cluster", "rbf"):
        assert f"| {name} | ok |" in md
    assert "| pipeline | F–x loop area |" in md
    assert s["environment"]["versions"]["numpy"] == np.__version__


def test_metrics_match_an_independent_computation(tiny_report):
    r = tiny_report.runs["cluster"]
    ds = tiny_report.data.validation["sine_1hz"]
    sim = r.fitted.simulate(ds).y
    L = r.fitted.max_lag
    e = ds.output[L:] - sim[L:]
    expect = np.sqrt(np.sum(e**2) / np.sum((ds.output[L:] - ds.output[L:].mean()) ** 2))
    assert r.sets["sine_1hz"].metrics["rrse"] == pytest.approx(expect, rel=1e-12)


def test_saved_models_reload_and_reproduce(tiny_report):
    from workbench.pipelines.polynomial import PolynomialFitted

    doc = json.loads((tiny_report.output_dir / "models" / "cluster.json").read_text())
    m = PolynomialFitted.from_dict(doc)
    ds = tiny_report.data.validation["random"]
    np.testing.assert_array_equal(m.simulate(ds).y, tiny_report.runs["cluster"].fitted.simulate(ds).y)


def test_one_failing_pipeline_does_not_stop_the_others(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + ["catalog.cluster.selection.criterion=nonsense", "pipelines=[cluster,classical]"])
    rep = run(cfg, output_dir=tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert rep.failed and s["status"] == "failed" and s["failed_pipelines"] == ["cluster"]
    assert "catalog.cluster.selection.criterion must be one of" in s["pipelines"]["cluster"]["error"]
    assert s["pipelines"]["classical"]["status"] == "ok"
    assert s["pipelines"]["classical"]["validation"]["random"]["rrse"] is not None


def test_timeout_is_recorded_as_failure(compose_cfg, tmp_path):
    cfg = compose_cfg(TINY + ["pipelines=[rbf,cluster]", "pipeline_timeout_s=0.05"])
    s = run(cfg, output_dir=tmp_path).summary
    assert s["pipelines"]["rbf"]["status"] == "timeout"
    assert "pipeline_timeout_s=0.05" in s["pipelines"]["rbf"]["error"]


def test_two_variants_side_by_side(compose_cfg, tmp_path):
    s = run(compose_cfg(TINY + ["pipelines=[cluster,cluster_bic]"]), output_dir=tmp_path).summary
    assert s["pipelines"]["cluster"]["selection"]["criterion"] == "aic"
    assert s["pipelines"]["cluster_bic"]["selection"]["criterion"] == "bic"


def _cli(*args, cwd=ROOT):
    return subprocess.run(
        [sys.executable, "experiments/compare.py", *args], cwd=cwd, capture_output=True, text=True, timeout=300
    )


@pytest.mark.parametrize(
    "override, message",
    [
        (
            "pipelines=[classical,foo]",
            "unknown pipeline(s) ['foo']; allowed: ['arx', 'classical', 'cluster', 'cluster_bic', 'neural_ss', 'oe', 'rbf', 'sem']",
        ),
        ("data.output_noise=-0.1", "noise fraction for 'F' must be >= 0"),
    ],
)
def test_config_mistakes_give_one_line_and_nonzero_exit(tmp_path, override, message):
    p = _cli(*TINY, f"output_dir={tmp_path}", override)
    assert p.returncode == 2
    assert message in p.stderr and "Traceback" not in p.stderr + p.stdout


def test_unknown_key_fails_at_composition(tmp_path):
    p = _cli(*TINY, f"output_dir={tmp_path}", "data.nope=1")
    assert p.returncode != 0 and "Could not override 'data.nope'" in p.stderr and "Traceback" not in p.stderr


def test_missing_csv_is_a_one_line_error(tmp_path):
    p = _cli("tracking=off", f"output_dir={tmp_path}", "data=csv_damper", f"data.path={tmp_path / 'missing.csv'}")
    assert p.returncode == 2 and "missing.csv" in p.stderr and "Traceback" not in p.stderr


def test_experiment_presets_override_the_primary_config(compose_cfg):
    cfg = compose_cfg(["experiment=cluster_thresholds"])
    assert list(cfg.pipelines) == ["arx", "oe", "cluster"]  # the linear baselines beside it
    assert compose_cfg(["experiment=cluster_thresholds", "pipelines=[rbf]"]).pipelines == ["rbf"]  # CLI wins
    tiny = compose_cfg(["experiment=tiny"])
    assert tiny.data.n_samples == 900 and tiny.catalog.rbf.one_step.epochs == 8
