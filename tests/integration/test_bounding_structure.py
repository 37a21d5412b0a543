"""experiments/bounding_structure.py: the paper's examples and model (19), end to end."""

import json

import pytest
from hydra import compose, initialize_config_dir

from workbench.app.reproduction import run

from ..conftest import CONF


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    from workbench.app.schema import register

    register()
    out = tmp_path_factory.mktemp("bs")
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(
            "bounding_structure", overrides=["n_random_models=10", "data.n_samples=1500", "data.n_identification=500"]
        )
    return run(cfg, output_dir=out), out


def test_examples_match_the_paper(result):
    s, out = result
    e31, e32 = s["example_3_1"], s["example_3_2"]
    assert e31["equilibria"] == {"loading": pytest.approx([5.0] * 3), "unloading": pytest.approx([-5.0] * 3)}
    assert e32["equilibria"]["loading"] == pytest.approx([10.0, 12.5, 15.0])
    assert e32["equilibria"]["unloading"] == pytest.approx([0.0, 2.5, 5.0], abs=1e-12)
    for e in (e31, e32):
        assert all(lp["fraction_inside_H"] == 1.0 for lp in e["loops"])  # loops confined by H for ω = 1, 0.1
        assert e["rih"]["converges"] and e["rih"]["area_persists"]
    assert e31["rih"]["area"][-1] == pytest.approx(20.0, rel=0.02)  # H encloses (5 - (-5)) * 2
    assert json.loads((out / "bounding_structure.json").read_text())["schema"] == "workbench.bounding_structure/1"
    assert "## Example 3.1" in (out / "bounding_structure.md").read_text()


def test_model_19_analysis(result):
    s, _ = result
    m = s["model_19"]
    lo, hi = m["stability_interval_x2x3"]
    assert lo == pytest.approx(-0.14640 / 0.4407, rel=1e-4) and hi == pytest.approx(1.8536 / 0.4407, rel=1e-4)
    # on the damper x2*x3 = |v| >= 0, so every record lies in the stability domain
    assert set(m["operating_range"].values()) == {1.0}
    assert s["propositions"]["max_rel_error_32"] < 1e-12 and s["propositions"]["stability_agrees"]
    areas = m["family"]["loop_areas"]
    assert areas == sorted(areas)  # a weaker cross term (closer to 0) widens the loop monotonically


def test_recording_holds_the_structures(result):
    from rerun.chunk import RrdReader

    _, out = result
    entities = {ch.entity_path for ch in RrdReader(out / "recording.rrd").stream()}
    for e in (
        "/paper/example_3_1/H/loading",
        "/paper/example_3_2/H/unloading",
        "/paper/example_3_1/loops/omega_0.1",
        "/paper/model_19/H/loading/stable",
        "/paper/model_19/family/-0.4407",
        "/paper/summary",
    ):
        assert e in entities, sorted(entities)


BAD_INPUTS = [
    ("model_19.family.term=bogus", "model_19.family.term: 'bogus' is not a term of model (19)"),
    ("model_19.family.term='x1(k-1)'", "model_19.family.term: 'x1(k-1)' is not a term of model (19)"),
    ("n_random_models=-1", "n_random_models must be an integer >= 1, got -1"),
    ("n_random_models=0", "n_random_models must be an integer >= 1, got 0"),
    ("+bogus=1", "unknown top-level key(s) ['bogus']; allowed: seed, output_dir, n_random_models"),
    ("+model_19.bogus=1", "model_19: unknown key(s) model_19.bogus; allowed: local_memory_window, family"),
    ("+model_19.family.sett=x", "model_19.family: unknown key(s) model_19.family.sett; allowed: term, values, set"),
    ("+examples.omega=1", "examples: unknown key(s) examples.omega"),
    ("examples.omegas=[0]", "examples.omegas[0] must be a positive finite number, got 0.0"),
    ("model_19.family.values=[]", "model_19.family.values must not be empty"),
    ("model_19.local_memory_window=0", "model_19.local_memory_window must be an integer >= 1, got 0"),
    ("model_19.family.set=nope", "model_19.family.set: 'nope' is not a validation record of the data"),
    ("+data.nope=1", "data: unknown key(s) data.nope"),
]


@pytest.mark.parametrize("override, message", BAD_INPUTS)
def test_bad_inputs_fail_by_name_before_computing(override, message, tmp_path, monkeypatch):
    """Each mistake is a ConfigError naming the key; nothing is written (the examples are not computed)."""
    from workbench.app.schema import register
    from workbench.runs import reproduction as experiment
    from workbench.runs.errors import ConfigError

    register()
    monkeypatch.setattr(experiment, "example_results", lambda *a: pytest.fail("computed before the check"))
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose(
            "bounding_structure",
            overrides=["tracking=off", "data.n_samples=600", "data.n_identification=300", override],
        )
    with pytest.raises(ConfigError) as err:
        run(cfg, output_dir=tmp_path / "out")
    assert message in str(err.value) and "\n" not in str(err.value)
    assert not (tmp_path / "out").exists()


def test_a_mistyped_key_fails_at_composition():
    from hydra.errors import ConfigCompositionException

    from workbench.app.schema import register

    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        with pytest.raises(ConfigCompositionException, match="model_19.bogus"):
            compose("bounding_structure", overrides=["model_19.bogus=1"])
        with pytest.raises(ConfigCompositionException, match="n_random_models"):
            compose("bounding_structure", overrides=["n_random_models=many"])


@pytest.mark.slow
def test_results_doc_shows_what_the_default_config_prints(tmp_path):
    """docs/results.md quotes ``bounding_structure.md`` of the default config: every line of it is there verbatim."""
    from workbench.app.schema import register

    register()
    with initialize_config_dir(config_dir=str(CONF), version_base="1.3"):
        cfg = compose("bounding_structure", overrides=["tracking=off"])
    md = run(cfg, output_dir=tmp_path)["markdown"]
    doc = (CONF.parent / "docs" / "results.md").read_text()
    body = [ln for ln in md.splitlines() if ln.strip() and not ln.startswith("#")]
    assert len(body) > 15
    missing = [ln for ln in body if ln not in doc.splitlines()]
    assert missing == [], missing
