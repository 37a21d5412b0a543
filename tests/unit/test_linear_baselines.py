"""The linear baselines (``arx``, ``oe``) and every model's free-run error as a ratio to the best of them."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import yaml

from workbench.core.dataset import Dataset
from workbench.data import MRDamperData
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.linear import ARXPipeline, OEPipeline, holdout_split, input_lag_range
from workbench.pipelines.parts import Estimator, FROLSSelection, Refinement
from workbench.runs import PipelineSpec, RunSpec, run
from workbench.runs.baselines import add_linear_ratios, best_linear, ratio, ratio_text, set_ratio_text

from ..conftest import ROOT

ARX = "workbench.pipelines.linear.ARXPipeline"
OE = "workbench.pipelines.linear.OEPipeline"
#: y(k) = 1.5 y(k-1) - 0.7 y(k-2) + b1 u(k-1) + b2 u(k-2) + c1 s(k-1) + c2 s(k-2): poles of modulus 0.84
TRUE = {"y(k-1)": 1.5, "y(k-2)": -0.7, "x1(k-1)": 0.8, "x1(k-2)": 0.3, "x2(k-1)": -0.5, "x2(k-2)": 0.2}


def _inputs(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A white Gaussian input u (n,) and a ±1 input s (n,) that switches every ~10 samples (as sign(v))."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    s = np.sign(np.convolve(rng.standard_normal(n), np.ones(10) / 10, mode="same"))
    s[s == 0] = 1.0
    return u, s


def _arx2(u: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The noise-free output (n,) of the known ARX system of :data:`TRUE`."""
    y = np.zeros(len(u))
    for k in range(2, len(u)):
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.8 * u[k - 1] + 0.3 * u[k - 2] - 0.5 * s[k - 1] + 0.2 * s[k - 2]
    return y


def _dataset(u: np.ndarray, s: np.ndarray | None, y: np.ndarray) -> Dataset:
    U = np.column_stack([u] if s is None else [u, s])
    return Dataset.from_arrays(
        U, y, inputs=["u"] if s is None else ["u", "s"], output="y", dt=1.0, name="identification"
    )


def test_arx_recovers_the_orders_and_coefficients_of_a_noise_free_linear_system():
    u, s = _inputs(3000, 0)
    fitted = ARXPipeline(ylag=4, xlag=4).fit(_dataset(u, s, _arx2(u, s)))
    search = fitted.steps.orders
    assert search.chosen_orders == (2, 2) and len(search.orders) == 16
    assert search.rrse[search.chosen] < 1e-9
    m = fitted.model
    got = {str(t): v for t, v in zip(m.terms, m.theta)}
    assert set(got) == {*TRUE, "1"}
    for term, value in TRUE.items():
        assert got[term] == pytest.approx(value, abs=1e-8), term
    assert abs(got["1"]) < 1e-8
    # every order too small to hold the system is judged worse by its held-out free run; a larger one fits exactly,
    # or (both orders above the true ones: y(k-1) is then a combination of the other regressors) is rank-deficient,
    # recorded and skipped
    for (na, nb), r in zip(search.orders, search.rrse):
        if na < 2 or nb < 2:
            assert r > 1e-3, (na, nb, r)
        elif na > 2 and nb > 2:
            assert r == math.inf and any(n.startswith(f"ylag {na}, xlag {nb}: rank-deficient") for n in search.notes)
        else:
            assert r < 1e-9, (na, nb, r)
    assert "last 20% of the identification record" in search.selection_on


def _output_error_data(seed: int, noise: float) -> tuple[Dataset, dict[str, float]]:
    """y = G u + e, G(q) = (q^-1 + 0.5 q^-2) / (1 - 1.5 q^-1 + 0.7 q^-2), e white with std ``noise`` × std(Gu)."""
    u, _ = _inputs(4000, seed)
    y0 = np.zeros(len(u))
    for k in range(2, len(u)):
        y0[k] = 1.5 * y0[k - 1] - 0.7 * y0[k - 2] + 1.0 * u[k - 1] + 0.5 * u[k - 2]
    y = y0 + noise * np.std(y0) * np.random.default_rng(seed + 100).standard_normal(len(u))
    return _dataset(u, None, y), {"y(k-1)": 1.5, "y(k-2)": -0.7, "x1(k-1)": 1.0, "x1(k-2)": 0.5}


def _error(fitted, truth: dict[str, float]) -> float:
    """max |θ − θ_true| over the true terms (a missing term counts its whole value)."""
    got = {str(t): v for t, v in zip(fitted.model.terms, fitted.model.theta)}
    return max(abs(got.get(t, 0.0) - v) for t, v in truth.items())


def test_oe_is_closer_than_arx_to_an_output_error_system():
    """Least squares is biased under output noise (the equation error is coloured); the simulation-error
    refinement is not: on 4000 samples with noise of 30 % of the output's std, OE lies within 0.06 of every true
    parameter (its largest error over noise draws 1-3: 0.006, 0.019, 0.047) and at least 5 times closer than ARX,
    whose AR part shrinks towards zero (errors 0.64-0.66, a1 ≈ 0.88 for 1.5)."""
    train, truth = _output_error_data(1, 0.3)
    arx = ARXPipeline(ylag=2, xlag=2, constant=False).fit(train)
    oe = OEPipeline(ylag=2, xlag=2, constant=False).fit(train)
    assert arx.steps.orders.chosen_orders == oe.steps.orders.chosen_orders == (2, 2)
    assert oe.steps.refinement is not None and oe.steps.refinement.result.improved
    e_arx, e_oe = _error(arx, truth), _error(oe, truth)
    assert e_oe < 0.06, e_oe
    assert e_arx > 5 * e_oe, (e_arx, e_oe)


def test_oe_refuses_mode_none_and_arx_checks_its_keys():
    with pytest.raises(ValueError, match=r"oe: refinement.mode must be 'simulation'"):
        OEPipeline(refinement=Refinement(mode="none")).fit(_output_error_data(0, 0.0)[0])
    assert input_lag_range({"min": 0, "max": 6}) == (0, 6) and input_lag_range(3) == (1, 3)
    with pytest.raises(ValueError, match=r"^xlag: one largest lag"):
        input_lag_range([1, 2])
    with pytest.raises(ValueError, match=r"^holdout must be in \(0, 1\)"):
        ARXPipeline(holdout=1.0).check_params()
    sig = {"y": np.zeros(40), "x1": np.zeros(40)}
    with pytest.raises(ValueError, match=r"^holdout: 0.2 of 40 identification samples leaves 32"):
        holdout_split(sig, 0.2, 4)


def _entry(target: str, **rrse: float | None) -> dict:
    """A summary entry with free-run RRSE per set (None: diverged)."""
    val = {s: {"rrse": math.inf if r is None else r, "diverged": r is None} for s, r in rrse.items()}
    return {"target": target, "status": "ok", "validation": val}


def test_the_ratio_is_the_rrse_over_the_smaller_bounded_baseline():
    pipes = {
        "arx": _entry(ARX, a=0.5, b=0.8),
        "oe": _entry(OE, a=0.4, b=None),  # oe diverges on b: arx is the baseline there
        "classical": _entry("workbench.pipelines.classical.ClassicalPipeline", a=0.164, b=0.8),
        "rbf": _entry("workbench.pipelines.rbf.RBFPipeline", a=None, b=0.2),
    }
    best = add_linear_ratios(pipes)
    assert best == {
        "a": {"pipeline": "oe", "label": "OE", "rrse": 0.4},
        "b": {"pipeline": "arx", "label": "ARX", "rrse": 0.8},
    }
    c = pipes["classical"]["validation"]
    assert c["a"]["ratio_to_linear"] == pytest.approx(0.41, abs=1e-12) and c["a"]["linear_baseline"] == "oe"
    assert c["b"]["ratio_to_linear"] == 1.0 and c["b"]["linear_label"] == "ARX"
    assert pipes["classical"]["no_better_than_linear"] == ["b"]  # equal to the baseline: no better
    assert pipes["rbf"]["validation"]["a"]["ratio_to_linear"] == math.inf and pipes["rbf"]["no_better_than_linear"] == [
        "a"
    ]
    assert pipes["rbf"]["validation"]["b"]["ratio_to_linear"] == pytest.approx(0.25)
    assert pipes["arx"]["validation"]["a"]["ratio_to_linear"] == pytest.approx(1.25)
    assert pipes["arx"]["linear_baseline"] is True and "no_better_than_linear" not in pipes["arx"]
    assert set_ratio_text(c["a"]) == "0.41× OE" and ratio_text(None, "ARX") == "∞× ARX"
    assert ratio(0.0, 0.0) == 1.0 and ratio(0.1, 0.0) == math.inf
    # no baseline bounded, or none run: no ratio at all
    assert best_linear({"classical": pipes["classical"]}) == {}


@pytest.fixture(scope="module")
def small_report():
    data = MRDamperData(n_samples=900, n_identification=500, validation=["random", "sine_3hz"])
    pipes = [
        PipelineSpec("arx", ARX, ARXPipeline()),
        PipelineSpec("oe", OE, OEPipeline()),
        PipelineSpec(
            "classical",
            "workbench.pipelines.classical.ClassicalPipeline",
            ClassicalPipeline(selection=FROLSSelection(n_terms=12), estimator=Estimator(n_noise_terms=2)),
        ),
    ]
    return run(RunSpec(data, pipes, seed=0))


def test_the_summary_and_summary_md_show_each_model_s_ratio(small_report):
    s = small_report.summary
    for set_name in ("random", "sine_3hz"):
        lin = {p: s["pipelines"][p]["validation"][set_name]["rrse"] for p in ("arx", "oe")}
        base = min(lin, key=lin.get)
        assert s["linear_baselines"][set_name]["pipeline"] == base
        v = s["pipelines"]["classical"]["validation"][set_name]
        assert v["ratio_to_linear"] == pytest.approx(v["rrse"] / lin[base], rel=1e-12)
        assert v["ratio_to_linear"] < 1  # the nonlinear model beats the linear one on the damper
        cell = f"{v['rrse']:.4f} ({v['ratio_to_linear']:.2f}× {base.upper()})"
        row = next(line for line in small_report.summary_markdown.splitlines() if line.startswith("| classical |"))
        assert cell in row
    assert s["pipelines"]["classical"]["no_better_than_linear"] == []
    orders = s["pipelines"]["arx"]["selection"]["orders"]
    assert orders["selection_on"].startswith("the last 20% of the identification record (samples 400..499")
    assert "chosen among 16 by free-run RRSE" in small_report.summary_markdown
    assert s["pipelines"]["oe"]["selection"]["refinement"]["free_run_rrse_after"] <= orders["selection_rrse"] + 1


def test_summary_md_flags_a_model_no_better_than_linear(small_report):
    from workbench.runs.summary_markdown import summary_markdown

    s = {**small_report.summary, "pipelines": {k: dict(v) for k, v in small_report.summary["pipelines"].items()}}
    s["pipelines"]["classical"]["no_better_than_linear"] = ["random"]
    md = summary_markdown(s)
    row = next(line for line in md.splitlines() if line.startswith("| classical |"))
    assert "**no better than linear**" in row.split("|")[6]  # the random column only
    assert "- **classical is no better than linear** on random (" in md
    assert small_report.summary["pipelines"]["classical"]["polynomial_degree"] == 3
    assert small_report.summary["pipelines"]["arx"]["polynomial_degree"] == 1
    assert "itself linear" not in md
    s["pipelines"]["classical"]["polynomial_degree"] = 1  # e.g. a cluster model whose genuine clusters are y and u
    assert "- **classical's model is itself linear** (every term of degree 1)" in summary_markdown(s)


def test_the_default_pipeline_list_of_every_experiment_holds_both_baselines():
    compare = yaml.safe_load((ROOT / "conf" / "compare.yaml").read_text())
    assert compare["pipelines"][:2] == ["arx", "oe"]
    assert {"pipeline@catalog.arx": "arx"} in compare["defaults"] and {"pipeline@catalog.oe": "oe"} in compare[
        "defaults"
    ]
    for path in sorted((ROOT / "conf" / "experiment").glob("*.yaml")):
        lists = yaml.safe_load(path.read_text()).get("pipelines")
        assert lists is None or {"arx", "oe"} <= set(lists), path.name
    from workbench.app.schema import CompareConf

    assert CompareConf().pipelines == compare["pipelines"]


def test_the_recording_s_error_table_and_the_sweep_tables_read_the_ratio(small_report, tmp_path):
    from workbench.runs.records import run_record
    from workbench.runs.runquery import default_columns
    from workbench.runs.sweep import aggregate, collect, job_line, to_markdown
    from workbench.tracking.tables import errors_markdown

    v = small_report.summary["pipelines"]["classical"]["validation"]["random"]
    text = set_ratio_text(v)
    assert f"| random | classical | {v['rrse']:.4f} | {text} |" in errors_markdown(small_report)
    assert f"classical rrse {v['rrse']:.3g} ({text})" in job_line(small_report.summary)
    # a sweep of two jobs holding this summary: the mean ratio and the "no better than linear" counts
    for job in ("0", "1"):
        (tmp_path / job).mkdir()
        (tmp_path / job / "summary.json").write_text(json.dumps(small_report.summary))
    table = collect(tmp_path)
    rows = {(r["pipeline"], r["set"]): r for r in aggregate(table)}
    assert rows[("classical", "random")]["ratio_to_linear_mean"] == pytest.approx(v["ratio_to_linear"], rel=1e-12)
    assert rows[("classical", "random")]["no_better_than_linear"] == 0
    assert rows[("classical", "random")]["compared_with_linear"] == 2
    assert rows[("arx", "random")]["compared_with_linear"] == 0
    md = to_markdown(table, list(rows.values()))
    assert f"| classical | {v['ratio_to_linear']:.2f} ± 0.00 |" in md and "| arx |" in md
    # the run index: the ratio is a metric of every set, and a default column for the models that are not baselines
    rec = run_record(tmp_path / "0")
    metrics = {(p, s, m): x for p, s, m, x in rec.metrics}
    assert metrics[("classical", "random", "ratio_to_linear")] == pytest.approx(v["ratio_to_linear"], rel=1e-12)
    assert metrics[("arx", "", "linear_baseline")] == 1.0 and metrics[("classical", "", "linear_baseline")] == 0.0
    row = {"metrics": {k: x for k, x in metrics.items()}, "config": {}, "choices": {}, "pipelines": rec.pipelines}
    cols = default_columns([row])
    assert "classical.random.ratio_to_linear" in cols and "arx.random.ratio_to_linear" not in cols
