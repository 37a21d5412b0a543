"""The Bouc–Wen benchmark end to end (experiment=bouc_wen): physical-unit metrics, the oscillator's
loops, "not applicable" analyses, and the CSV round trip through data=csv giving the same results.

The full-size experiment (the issue's targets) is ``slow``: ``pytest -m slow tests/integration/test_bouc_wen.py``.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from workbench.app.main import run
from workbench.data import BoucWenData, Multisine, Sweep, save_csv

SIZES = {"multisine": {"samples_per_period": 1024, "n_periods": 3}, "sweep": {"rate": 50.0}}
TINY = [
    "experiment=bouc_wen",
    "tracking=off",
    "pipelines=[classical,cluster,rbf]",
    *(f"data.{part}.{k}={v}" for part, values in SIZES.items() for k, v in values.items()),
    "catalog.classical.selection.n_terms=12",
    # the 12 terms the criterion takes (the held-out choice keeps fewer, none of them sign(Δy)/|Δy| on this
    # short record): the output-driven model whose bounding structure this test checks
    "catalog.classical.selection.choice=criterion",
    "catalog.classical.ylag=4",
    "catalog.classical.xlag=4",
    "catalog.cluster.selection.n_order=12",
    "catalog.rbf.one_step.epochs=3",
    "catalog.rbf.free_run.epochs=1",
    "catalog.rbf.network.n_centers=6",
    "catalog.rbf.runtime.log_every=1000",
    "analysis.path_points=20",
]
SETS = ["validation", "multisine_test", "sine_sweep"]


@pytest.fixture(scope="module")
def tiny(compose_cfg, tmp_path_factory):
    out = tmp_path_factory.mktemp("bw")
    return run(compose_cfg(TINY), output_dir=out / "run")


def test_tiny_experiment_reports_metres_and_the_oscillator_loops(tiny) -> None:
    s = tiny.summary
    assert s["status"] == "ok", s["error"] or s["failed_pipelines"]
    d = s["data"]
    assert d["output"] == "y" and d["units"] == {"u": "N", "y": "m", "z": "N"}
    assert d["loops"] == [["u", "y"], ["y", "z"]] and d["multi_valued"] is None
    assert list(d["validation"]) == SETS
    for k in SETS:  # measured loops u–y and y–z; the Bouc–Wen force z encloses area against y
        area = d["validation"][k]["loop_area"]
        assert list(area) == ["y-u", "z-y"] and all(np.isfinite(v) and v > 0 for v in area.values())
    bundle = tiny.data
    scale = bundle.scaling.scale("y")
    driven = []  # models with sign(Δy)/|Δy| terms: their own bounding structure (docs/design.md)
    for name, p in s["pipelines"].items():
        run_ = tiny.runs[name]
        if getattr(getattr(run_.fitted, "model", None), "output_driven", False):
            driven.append(name)
            assert "not_applicable" not in p
            eq = p["equilibria"]
            assert (
                eq["phi"] == "sign_dy" and eq["grid_input"] == "u" and set(eq["branches"]) == {"loading", "unloading"}
            )
            assert np.isfinite(p["validation"]["sine_sweep"]["branch_distance"])
        else:
            assert p["not_applicable"] == {
                "bounding_structure": "no multi-valued input declared: no bounding structure"
            }
            assert p["equilibria"] is None
        for k in SETS:
            v = p["validation"][k]
            assert v["unit"] == "m"
            assert v["rmse_physical"] == pytest.approx(scale * v["rmse"], rel=1e-12)
            # the same from the physical arrays: measured y [m] against the free run in metres
            skip = run_.fitted.max_lag
            y = bundle.unscaled(k).output[skip:]
            yhat = scale * run_.sets[k].simulation.y[skip:]
            assert v["rmse_physical"] == pytest.approx(float(np.sqrt(np.mean((y - yhat) ** 2))), rel=1e-9)
            assert v["mae_physical"] == pytest.approx(float(np.mean(np.abs(y - yhat))), rel=1e-9)
            assert (v["local_memory"] is None) == ("local_memory" in (v.get("not_applicable") or {}))
    md = tiny.summary_markdown
    assert "Free-run error in physical units (output y [m])" in md
    assert driven and "rbf" not in driven  # the oscillator's pools hold sign(Δy), |Δy|; ERR picks some
    rest = ", ".join(n for n in s["pipelines"] if n not in driven)
    assert f"not applicable: bounding structure ({rest}): no multi-valued input declared" in md
    assert "| pipeline | y–u loop area | z–y loop area |" in md


def _write(bundle, root: Path) -> dict[str, str]:
    files = {}
    for name, ds in bundle.datasets.items():
        files[name] = str(
            save_csv(root / f"{name}.csv", {"t": ds.t, "u": ds.inputs["u"], "y": ds.output, "z": ds.aux["z"]})
        )
    return files


def test_csv_round_trip_through_data_csv_gives_the_same_results(tiny, compose_cfg, tmp_path: Path) -> None:
    raw = BoucWenData(multisine=Multisine(**SIZES["multisine"]), sweep=Sweep(**SIZES["sweep"]), scaling="none").build(
        0
    )  # the physical records of seed 0
    files = _write(raw, tmp_path)
    val = ",".join(f"{k}:'{v}'" for k, v in files.items() if k != "identification")
    over = [o for o in TINY if not o.startswith("data.")] + [
        "data=csv",
        f"data.identification='{files['identification']}'",
        f"data.validation={{{val}}}",
        "data.inputs=[u]",
        "data.output=y",
        "data.aux=[z]",
        "data.file.time_column=t",
        "data.file.units={u: N, y: m, z: N}",
        "data.loops=[[u, y], [y, z]]",
    ]
    rep = run(compose_cfg(over), output_dir=tmp_path / "run")
    a, b = tiny.summary, rep.summary
    assert b["status"] == "ok", b["error"]
    assert b["data"]["fingerprint"] == a["data"]["fingerprint"]
    for name, p in a["pipelines"].items():
        q = b["pipelines"][name]
        assert q["model"] == p["model"]
        for k in SETS:
            for m in ("rmse", "rrse", "nrmse", "rmse_physical", "mae_physical", "one_step_rrse"):
                assert q["validation"][k][m] == pytest.approx(p["validation"][k][m], rel=1e-12, abs=0), (name, k, m)


@pytest.fixture()
def slow_selected(request) -> None:
    if "slow" not in (request.config.getoption("markexpr") or ""):
        pytest.skip("full-size benchmark run: select it with -m slow")


@pytest.mark.slow
def test_full_experiment_meets_the_issue_targets(slow_selected, compose_cfg, tmp_path: Path) -> None:
    t0 = time.perf_counter()
    rep = run(compose_cfg(["experiment=bouc_wen", "tracking=off"]), output_dir=tmp_path / "run")
    wall = time.perf_counter() - t0
    s = rep.summary
    assert s["status"] == "ok", s["error"] or s["failed_pipelines"]
    # with sign(Δy)/|Δy| candidates (docs/design.md, "Output-driven hysteresis") and the searched settings (≤ 90
    # terms; docs/results.md, "Settings searches"): seed 0 gives 2.34e-5 m, issue 31's median target is 2.5e-5
    c = s["pipelines"]["classical"]
    assert c["n_terms"] <= 90
    assert c["validation"]["multisine_test"]["rmse_physical"] <= 2.5e-5
    cl = s["pipelines"]["cluster"]  # a hysteretic cluster genuine, 2x better than the former ARX model (1.49e-4 m)
    assert any("dy" in k and v == "genuine" for k, v in cl["selection"]["cluster_verdicts"].items())
    assert cl["validation"]["multisine_test"]["rmse_physical"] <= 1.49e-4 / 2
    assert wall <= 300.0, f"experiment=bouc_wen took {wall:.0f} s"
