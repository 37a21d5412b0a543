"""The systems' declarations (``DataBundle.loops``, ``DataBundle.multi_valued``) and the analyses computed
from them: loop areas against known curves, local memory, bounding structure or why it does not apply."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.core.dataset import Dataset
from workbench.data import DamperSets, MRDamperData
from workbench.runs.summary import bounding_structure_reason, loop_analysis

FAST = dict(
    n_samples=600,
    n_identification=300,
    sets=DamperSets(
        sine_3hz_duration=1.0, sine_1hz_duration=2.0, loading_unloading_period=2.0, loading_unloading_cycles=2.0
    ),
)


def _ellipse(n_cycles: float = 3.0, n: int = 3000) -> Dataset:
    """x = cos θ [input], F = 2 sin θ [output], w = 3 sin θ [aux]; one cycle encloses π·1·2 in the x–F plane."""
    th = np.linspace(0.0, 2 * np.pi * n_cycles, n)
    return Dataset("e", np.arange(n) * 0.01, {"x": np.cos(th)}, 2 * np.sin(th), "F", {"w": 3 * np.sin(th)})


def test_loop_areas_of_known_curves_use_the_free_run_for_the_output() -> None:
    ds = _ellipse()
    areas, why = loop_analysis(ds, ds.output, (("x", "F"), ("x", "w")))
    assert why == {} and list(areas) == ["F-x", "w-x"]
    # the last full cycle of x (between its last two maxima) is sampled at 1000 points: trapezoid error ~1e-5
    assert areas["F-x"] == pytest.approx(2 * np.pi, rel=1e-4)
    assert areas["w-x"] == pytest.approx(3 * np.pi, rel=1e-4)
    half, _ = loop_analysis(ds, 0.5 * ds.output, (("x", "F"), ("x", "w")))  # a model output in place of F
    assert half["F-x"] == pytest.approx(np.pi, rel=1e-4) and half["w-x"] == areas["w-x"]


def test_loops_that_do_not_apply_say_why() -> None:
    ds = _ellipse(n_cycles=0.9)  # no complete cycle of x
    assert loop_analysis(ds, ds.output, (("x", "F"),)) == (
        {},
        {"loop_area": "x holds no complete cycle (fewer than two maxima)"},
    )
    assert loop_analysis(ds, ds.output, ()) == ({}, {"loop_area": "no loop pair declared by the data"})


def test_bounding_structure_reason() -> None:
    assert bounding_structure_reason(("E", "v", "sign(v)"), "sign(v)") is None
    assert bounding_structure_reason(("u",), None) == "no multi-valued input declared: no bounding structure"
    assert "has no input 'sign(v)'" in bounding_structure_reason(("E", "v"), "sign(v)")
    assert "no input besides 'sign(v)'" in bounding_structure_reason(("sign(v)",), "sign(v)")


def test_damper_declares_its_loops_and_multi_valued_input() -> None:
    b = MRDamperData(**FAST).build(0)
    assert b.loops == (("x", "F"), ("v", "F")) and b.multi_valued == "sign(v)"
    b2 = MRDamperData(inputs=["E", "x"], **FAST).build(0)
    assert b2.loops == (("x", "F"),) and b2.multi_valued is None


def test_damper_run_keeps_its_analysis(compose_cfg) -> None:
    from workbench.app.config import to_run_spec
    from workbench.runs import run

    rep = run(to_run_spec(compose_cfg(["experiment=tiny", "tracking=off", "pipelines=[classical]"])))
    p = rep.summary["pipelines"]["classical"]
    assert "not_applicable" not in p and p["equilibria"]["grid_input"] == "v"
    for k, v in p["validation"].items():
        assert list(v["loop_area"]) == ["F-x", "F-v"] and set(v["local_memory"]) == {
            "rmse_near_reversal",
            "rmse_elsewhere",
            "ratio",
        }, k
        assert "not_applicable" not in v and v["unit"] == "N"
    # areas from the declarations equal the direct computation over the last cycle of x
    from workbench.analysis.hysteresis import last_cycle, loop_area

    ds = rep.data.validation["sine_1hz"]
    y = rep.runs["classical"].sets["sine_1hz"].simulation.y
    cyc = last_cycle(ds.aux["x"])
    assert p["validation"]["sine_1hz"]["loop_area"]["F-x"] == loop_area(ds.aux["x"][cyc], y[cyc])
    assert p["validation"]["sine_1hz"]["loop_area"]["F-v"] == loop_area(ds.inputs["v"][cyc], y[cyc])
