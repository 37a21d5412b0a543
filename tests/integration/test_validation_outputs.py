"""Model validation end to end (experiment=tiny): residual tests, k-step RRSE and uncertainty land in
summary.json, summary.md, the saved models and the recording, consistent with the run's own metrics."""

import json

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from workbench.app.main import run  # noqa: E402
from workbench.narx import PolynomialNARX  # noqa: E402
from workbench.tracking import paths as P  # noqa: E402


@pytest.fixture(scope="module")
def tiny(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("validation")
    return run(compose_cfg(["experiment=tiny", f"output_dir={out}"]))


def test_summary_holds_every_validation_result(tiny):
    s = json.loads((tiny.output_dir / "summary.json").read_text())
    for name, p in s["pipelines"].items():
        for set_name, v in p["validation"].items():
            ks = v["k_step_rrse"]
            assert {"1", "5", "20", "free"} <= set(ks)
            assert ks["1"] == pytest.approx(v["one_step_rrse"], rel=1e-12)  # k = 1 is the one-step predictor
            assert ks["free"] == pytest.approx(v["rrse"], rel=1e-12)  # k = ∞ the free run
        preds = [a["predictor"] for a in p["residual_tests"]]
        assert preds == (["one-step"] if name == "rbf" else preds) and preds
        for a in p["residual_tests"]:
            assert set(a["functions"]) == {"xi_xi", "u_xi", "xi_xiu", "u2_xi", "u2_xi2"}
            assert a["functions"]["u2_xi"] is not None  # E and v are not multi-valued
            na = [t for t in a["tests"] if t["passed"] is None]
            assert {t["input"] for t in na} == {"sign(v)"}  # sign(v)² = 1: the (u²)' tests do not apply
        if name in ("rbf", "neural_ss"):  # no parameter covariance for the networks
            assert p["uncertainty"] is None
        else:
            unc = p["uncertainty"]
            assert list(unc["parameters"]) == [str(t) for t in tiny.runs[name].fitted.model.terms]
            assert all(v["se"] > 0 for v in unc["parameters"].values())
    md = (tiny.output_dir / "summary.md").read_text()
    assert "k-step-ahead prediction RRSE" in md and "Residual correlation tests" in md and "parameters (± 95 %)" in md


def test_the_coverage_split_recomposes_each_free_run_rrse(tiny):
    """inside² f_in + outside² f_out = RRSE² (the split shares the record's denominator), for every model and set;
    summary.md's coverage table has a row per pipeline."""
    s = json.loads((tiny.output_dir / "summary.json").read_text())
    for name, p in s["pipelines"].items():
        for set_name, v in p["validation"].items():
            if v["diverged"]:
                assert v["coverage"] is None
                continue
            c = v["coverage"]
            f_out = c["outside_fraction"]
            parts = [(1 - f_out, c["rrse_inside"]), (f_out, c["rrse_outside"])]
            total = sum(f * r**2 for f, r in parts if r is not None)
            assert np.sqrt(total) == pytest.approx(v["rrse"], rel=1e-9), (name, set_name)
    md = (tiny.output_dir / "summary.md").read_text()
    table = md.split("identification inputs' coverage")[1].split("\n\n")[1]
    assert len(table.splitlines()) == 2 + len(s["pipelines"])


def test_saved_models_carry_their_covariance(tiny):
    doc = json.loads((tiny.output_dir / "models" / "cluster.json").read_text())
    model = PolynomialNARX.from_dict(doc["model"])
    fitted = tiny.runs["cluster"].fitted
    np.testing.assert_array_equal(model.covariance, fitted.model.covariance)
    assert model.standard_errors.shape == (len(model.terms),)


def test_recording_draws_the_correlation_bars_and_the_band(tiny):
    path = tiny.files["recording"]
    a = tiny.runs["cluster"].residual_tests[0]
    t = next(t for t in a.tests if t.function == "u_xi")
    from workbench.tracking.validation import test_key

    ent = f"{P.residual_test('cluster', a.predictor, test_key(t))}/lines"
    (ch,) = list(RrdReader(path).stream().filter(content=ent))
    strips = ch.to_record_batch().column("LineStrips2D:strips").to_pylist()[0]
    # two axes, band, bound and the grid at φ = ±s (two lines each), one bar per lag
    assert len(strips) == 8 + len(t.lags)
    # the tick values: the lags under the axis, φ = s, 0, −s on the left (issue 34 item 7)
    (lab,) = list(RrdReader(path).stream().filter(content=ent.replace("/lines", "/labels")))
    texts = lab.to_record_batch().column("Points2D:labels").to_pylist()[0]
    L = int(max(t.lags))
    assert texts[:5] == [f"−{L}", f"−{L / 2:g}", "τ = 0", f"{L / 2:g}", f"{L}"] and texts[-1] == "φ"
    assert {"0"} <= set(texts[5:-1]) and len(texts[5:-1]) in (3, 5)
    assert list(RrdReader(path).stream().filter(content=P.k_step("sine_1hz", "cluster")))
    if tiny.runs["cluster"].equilibria is not None:
        assert list(RrdReader(path).stream().filter(content=P.equilibria("cluster", "loading", "band")))


def test_summary_states_the_stability_verdict_and_the_held_out_choice(tiny):
    """Issue 31: `stable` is the free run and the k-step predictions (every k ≤ the horizon) bounded on every set,
    with the largest excursion; each polynomial pipeline says which part it held out and both sizes."""
    s = json.loads((tiny.output_dir / "summary.json").read_text())
    md = (tiny.output_dir / "summary.md").read_text()
    for name, p in s["pipelines"].items():
        st = p["stability"]
        assert st["horizon"] == 100 and st["excursion_limit"] == 2.0
        sets = p["validation"].values()
        bounded = all(v["k_step_stability"]["bounded"] for v in sets)
        assert p["stable"] == (p["stable_in_free_run"] and bounded)
        worst = max(v["k_step_stability"]["excursion"] or float("inf") for v in sets)
        assert (st["largest_excursion"] or float("inf")) == worst
        for v in sets:  # the reported horizons are a subset of the profile's every k
            assert v["k_step_stability"]["max_rrse"] is None or v["k_step_stability"]["max_rrse"] >= max(
                x for k, x in v["k_step_rrse"].items() if k != "free" and x is not None
            )
        if name in ("rbf", "neural_ss"):
            assert st["lag_part"] is None and "choice" not in p["selection"]
            continue
        assert st["lag_part"]["spectral_radius"] >= 0
        if name in ("arx", "oe"):  # the linear baselines choose their orders (not a size) on the same part
            assert p["selection"]["orders"]["chosen"] and "choice" not in p["selection"]
            continue
        ch = p["selection"]["choice"]
        assert ch["record"] == "the last 20% of the identification record (samples 400..499)"
        assert ch["samples"] == [400, 500] and ch["chosen_size"] == p["n_terms"]
        assert "criterion_size" in ch and p["selection"]["chosen_by"] == "validation free-run RRSE"
        assert f"size chosen by validation free-run RRSE on {ch['record']}: {ch['chosen_size']} terms" in md
    assert "Stable: the free run bounded on every set and the k-step predictions for every k = 1..100" in md
    assert "| stable, k-step excursion |" in md
