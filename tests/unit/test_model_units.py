"""Physical units of a fitted model (``ChannelScales``), the equation printer, the honest ``poor`` status,
the library API (arrays, repr, exports, version) and the BLAS thread limit as a context."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

import workbench
from workbench.core.dataset import Dataset
from workbench.core.scales import ChannelScales
from workbench.core.threads import blas_threads
from workbench.narx.equation import coefficient_unit
from workbench.narx.model import PolynomialNARX
from workbench.pipelines.polynomial_fitted import PolynomialFitted
from workbench.runs.quality import POOR_RRSE, poor_reason

from ..conftest import ROOT

#: y(k) = 0.5 y(k-1) + 2 x1(k-1)·x2(k-1) - 0.25 x2(k-2)^2 + 0.1 in normalised units
TERMS = ["y(k-1)", "x1(k-1)*x2(k-1)", "x2(k-2)^2", "1"]
THETA = [0.5, 2.0, -0.25, 0.1]
SCALES = {"E": 2.0, "v": 4.0, "F": 10.0}


@pytest.fixture
def fitted() -> PolynomialFitted:
    model = PolynomialNARX("y", ["x1", "x2"], TERMS, THETA)
    sc = ChannelScales(
        ("E", "v"), "F", (SCALES["E"], SCALES["v"]), SCALES["F"], "maxabs", {"E": "V", "v": "cm/s", "F": "N"}
    )
    return PolynomialFitted("test", model, ("E", "v"), "F", scales=sc, contributions=(3.0, 4.0, 1.0, 0.5))


def test_physical_coefficients_and_units_are_theta_times_the_scales(fitted):
    # θ·s_F/Π s^p: 0.5; 2·10/(2·4) = 2.5; -0.25·10/4² = -0.15625; 0.1·10 = 1
    assert fitted.equation(width=10**9, digits=6) == (
        "F(k) = 2.5 [N/(V·(cm/s))] E(k-1)·v(k-1) + 0.5 F(k-1) - 0.15625 [N/((cm/s)^2)] v(k-2)^2 + 1 [N]"
    )  # ordered by contribution: 4, 3, 1, 0.5
    assert fitted.equation(scaled=True, width=10**9) == ("F(k) = 2 E(k-1)·v(k-1) + 0.5 F(k-1) - 0.25 v(k-2)^2 + 0.1")
    lines = fitted.equation(width=30).splitlines()
    assert len(lines) == 4 and lines[0].startswith("F(k) =   2.5") and lines[1].lstrip().startswith("+ 0.5 F(k-1)")
    tex = fitted.equation(latex=True, width=10**9)
    assert tex.startswith(r"F_{k} = 2.5\,\mathrm{[N/(V\cdot (cm/s))]}\,E_{k-1}\,v_{k-1}")
    assert r"\begin{aligned}" in fitted.equation(latex=True, width=30)


def test_the_physical_equation_is_the_model_on_raw_values(fitted):
    """An independent recursion of the printed physical coefficients equals ``simulate`` on raw inputs."""
    rng = np.random.default_rng(0)
    U = np.column_stack([rng.uniform(0, 2, 300), rng.uniform(-4, 4, 300)])  # E [V], v [cm/s]
    y0 = [3.0, -2.0]
    y = np.zeros(300)
    y[:2] = y0
    for k in range(2, 300):
        y[k] = 2.5 * U[k - 1, 0] * U[k - 1, 1] + 0.5 * y[k - 1] - 0.15625 * U[k - 2, 1] ** 2 + 1.0
    np.testing.assert_allclose(fitted.simulate(U, y0).y, y, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fitted.predict_one_step(U, y), y, rtol=1e-12, atol=1e-12)
    sim_n = fitted.simulate(U / [2.0, 4.0], np.array(y0) / 10.0, scaled=True)
    np.testing.assert_allclose(sim_n.y * 10.0, y, rtol=1e-12)


def test_equilibria_in_physical_units_are_the_closed_form_and_the_free_runs_limit(fitted):
    """F̄ = (2.5 Ē v̄ − 0.15625 v̄² + 1) / (1 − 0.5) from the physical equation; the free run on constant raw
    inputs settles there; ``scaled=True`` is the same point in normalised units."""
    E, v = 1.0, 2.0
    (eq,) = fitted.equilibria({"E": E, "v": v}, scaled=False)
    assert eq.y == pytest.approx(2 * (2.5 * E * v - 0.15625 * v**2 + 1.0), rel=1e-12) and eq.stable
    assert eq.u == pytest.approx((E, v)) and eq.spectral_radius == pytest.approx(0.5)
    run = fitted.simulate(np.tile([E, v], (200, 1)), [0.0, 0.0]).y
    assert run[-1] == pytest.approx(eq.y, rel=1e-12)
    (norm,) = fitted.equilibria({"E": E / 2.0, "v": v / 4.0})
    assert norm.y * 10.0 == pytest.approx(eq.y, rel=1e-12) and norm.u == pytest.approx((0.5, 0.5))


def test_a_dataset_says_its_own_units(fitted):
    U = np.ones((20, 2))
    phys = Dataset.from_arrays(U, np.ones(20), dt=0.01, inputs=["E", "v"], output="F")
    scaled = phys.replace(
        inputs={"E": U[:, 0] / 2, "v": U[:, 1] / 4},
        output=np.ones(20) / 10,
        metadata={"scaled": True, "scaling": {"kind": "maxabs", "scales": SCALES}},
    )
    np.testing.assert_allclose(fitted.simulate(scaled).y * 10, fitted.simulate(phys).y, rtol=1e-12)
    other = scaled.replace(metadata={"scaled": True, "scaling": {"kind": "maxabs", "scales": {**SCALES, "F": 5.0}}})
    with pytest.raises(ValueError, match="scaled with other scales than the model's"):
        fitted.simulate(other)


def test_model_files_round_trip_units_scales_and_order(fitted, tmp_path):
    path = workbench.save_model(fitted, tmp_path / "m.json")
    back = workbench.load_model(path)
    assert back.equation() == fitted.equation() and back.scales == fitted.scales
    assert back.to_dict()["version"] == 2 and back.to_dict()["signals"] == {"x1": "E", "x2": "v", "y": "F"}


def test_coefficient_units_cancel_and_group():
    assert coefficient_unit("N", [("N", 1)]) == ""
    assert coefficient_unit("N", []) == "N"
    assert coefficient_unit("N", [("N", 1), ("cm/s", 1)]) == "1/(cm/s)"
    assert coefficient_unit("m", [("N", 2)]) == "m/N^2"
    assert coefficient_unit("N", [("V", 1), ("", 2)]) == "N/V"  # sign(v): dimensionless


# -- poor status ---------------------------------------------------------------------------------------------


def test_poor_is_no_better_than_the_mean_or_blind_to_the_inputs(fitted):
    assert poor_reason(fitted, {"a": 0.3, "b": 0.99}) is None
    why = poor_reason(fitted, {"a": 0.3, "b": POOR_RRSE, "c": float("inf")})
    assert why.startswith("free run diverged on c; free-run RRSE >= 1 (no better than the mean output) on b (1)")
    two = poor_reason(fitted, {"other": float("inf"), "x": None})  # a set named "other" reads as a set
    assert two == "free run diverged on other, x"
    assert "explains < 10 % of the output" in poor_reason(fitted, {"a": 0.96, "b": 0.999})
    assert poor_reason(fitted, {"a": 0.96, "b": 0.5}) is None  # useful somewhere
    blind = PolynomialFitted("c", PolynomialNARX("y", ["x1"], ["y(k-1)"], [-0.1436]), ("u",), "y")
    assert "no term holds an input" in poor_reason(blind, {"a": 0.5})


def test_a_poor_model_is_reported_as_poor_and_the_run_stays_ok(compose_cfg, tmp_path):
    """White-noise output unrelated to the input: every model is no better than the mean."""
    from workbench.app.main import run
    from workbench.data.recorded import save_csv
    from workbench.runs.sweep import aggregate, collect, to_markdown
    from workbench.tracking.documents import model_markdown

    rng = np.random.default_rng(0)
    n = 600
    save_csv(tmp_path / "noise.csv", {"t": 0.01 * np.arange(n), "u": rng.normal(size=n), "y": rng.normal(size=n)})
    over = ["experiment=tiny", "tracking=off", "data=csv", f"data.path={tmp_path / 'noise.csv'}", "data.inputs=[u]"]
    over += ["data.output=y", "data.file.time_column=t", "pipelines=[classical,rbf]"]
    out = tmp_path / "run" / "0"
    rep = run(compose_cfg(over), output_dir=out)
    s = rep.summary
    assert s["status"] == "ok" and not rep.failed  # a result, not an error: exit code 0
    for name in ("classical", "rbf"):
        p = s["pipelines"][name]
        assert p["status"] == "poor" and "free-run RRSE" in p["poor"], p
        assert p["validation"]["recorded"]["rrse"] > 0.95
        assert f"| {name} | poor |" in rep.summary_markdown and f"**{name} is poor**" in rep.summary_markdown
        assert "poor model" in model_markdown(rep.runs[name])
    table = collect(tmp_path / "run")
    rows = aggregate(table)
    assert {r["poor"] for r in rows} == {1} and {r["failed"] for r in rows} == {0}
    md = to_markdown(table, rows)
    assert "| params | diverged | poor | failed |" in md and "| 1/1 | 0/1 |" in md


# -- library API ----------------------------------------------------------------------------------------------


def test_estimators_and_models_print_readably(fitted):
    from workbench.pipelines import ClassicalPipeline, ClusterPipeline, RBFPipeline, SEMPipeline
    from workbench.rbf.parts import Network

    assert repr(ClassicalPipeline()) == "ClassicalPipeline()"
    assert repr(SEMPipeline(ylag=2)) == "SEMPipeline(ylag=2)"
    assert repr(RBFPipeline(network=Network(n_centers=8), seed=3)) == (
        "RBFPipeline(network=Network(n_centers=8, width_init=2.0, linear=True, ridge=1e-06, kmeans_points=10000), seed=3)"
    )
    assert repr(ClusterPipeline(name="c2")).startswith("ClusterPipeline(name='c2'")
    r = repr(fitted)
    assert r.startswith("PolynomialFitted('test', 4 terms, ['E', 'v'] -> 'F'") and "2.5 [N/(V·(cm/s))]" in r
    assert repr(ChannelScales.identity(["u"], "y")) == "ChannelScales(none; u: 1 -> y: 1)"


def test_package_exports_version_and_type_marker():
    from importlib import import_module

    import workbench.pipelines as wp

    for cls in ("ClassicalPipeline", "ClusterPipeline", "SEMPipeline", "RBFPipeline"):
        assert getattr(wp, cls).__name__ == cls
    for name in wp.PIPELINES.values():
        assert hasattr(wp, name)
    assert workbench.__version__ == "0.1.0" and (ROOT / "workbench" / "py.typed").is_file()
    assert 'version = { attr = "workbench.__version__" }' in (ROOT / "pyproject.toml").read_text()
    assert import_module("workbench.app.outputs").load_model is workbench.load_model  # the app keeps calling it


def test_import_workbench_and_reading_a_polynomial_model_stay_light(fitted, tmp_path):
    path = workbench.save_model(fitted, tmp_path / "m.json")
    code = f"import sys, workbench; m = workbench.load_model({str(path)!r}); print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "False"


def test_a_config_error_on_the_command_line_imports_neither_torch_nor_scipy_signal(tmp_path):
    """The app composes and validates the whole config (the RBF schema included) without the ~2 s torch
    and ~1 s scipy.signal imports: a mistake is reported before they would be needed."""
    code = (
        "import sys, runpy; sys.argv = ['compare.py', 'analysis.grid_points=0', f'hydra.run.dir={sys.argv[1]}']\n"
        "try:\n    runpy.run_path('experiments/compare.py', run_name='__main__')\n"
        "except SystemExit as e:\n    print(e.code, 'torch' in sys.modules, 'scipy.signal' in sys.modules)"
    )
    env = {**os.environ, "PYTHONPATH": str(ROOT), "RERUN_ANALYTICS": "0"}
    out = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "run")], capture_output=True, text=True, cwd=ROOT, env=env
    )
    assert "analysis.grid_points must be an integer >= 2" in out.stderr, out.stderr[-2000:]
    assert out.stdout.split()[-3:] == ["2", "False", "False"], (out.stdout, out.stderr[-2000:])


def _threads() -> set[int]:
    return {i["num_threads"] for i in threadpool_info() if i["user_api"] == "blas"}


def test_fit_and_simulate_limit_blas_threads_as_a_context(fitted):
    from workbench.pipelines import SEMPipeline

    seen = []

    class Probe(SEMPipeline):  # a subclass implements fit_dataset; the base class's fit limits the threads
        def fit_dataset(self, train):
            seen.append(_threads())
            return super().fit_dataset(train)

    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 300)
    y = np.zeros(300)
    for k in range(1, 300):
        y[k] = 0.6 * y[k - 1] + u[k - 1]
    with threadpool_limits(limits=2):
        Probe().fit(u, y)
        assert _threads() == {2}  # restored: no global side effect
    assert seen == [{1}]
    with blas_threads(2):  # an outer choice wins over the library's default
        Probe().fit(u, y)
    assert seen[-1] == {2}


def test_free_run_windows_of_a_short_record_never_fail():
    """A training part shorter than two windows with a random offset past the last whole window used to
    raise in torch.arange; now the window starts at the first sample."""
    import torch

    from workbench.rbf.training import window_starts

    gen = torch.Generator().manual_seed(0)
    for _ in range(200):
        starts, W = window_starts(240, 1, 150, 64, gen)
        assert W == 150 and starts.numel() >= 1 and int(starts.max()) + W <= 240


def test_output_increment_factors_print_in_physical_units():
    """sign(ΔF) is dimensionless; |ΔF| carries the output's scale and unit (10 N here)."""
    model = PolynomialNARX("y", ["x1"], ["y(k-1)", "abs_dy(k-1)", "sign_dy(k-1)*x1(k-1)"], [0.5, 0.2, 0.1])
    sc = ChannelScales(("E",), "F", (2.0,), 10.0, "maxabs", {"E": "V", "F": "N"})
    fitted = PolynomialFitted("od", model, ("E",), "F", scales=sc, contributions=(3.0, 2.0, 1.0))
    assert fitted.equation(width=10**9) == "F(k) = 0.5 F(k-1) + 0.2 |ΔF|(k-1) + 0.5 [N/V] sign(ΔF)(k-1)·E(k-1)"


def test_printed_terms_use_the_channel_names_and_reduce_odd_powers_of_a_sign():
    """The parameter tables and the equation name E, v, sign(v), F (not x1, x2, x3, y); sign(v)³ is printed
    sign(v) (it takes only −1, 0, +1), sign(v)² and v³ keep their powers; the values are the model's."""
    model = PolynomialNARX(
        "y", ["x1", "x2", "x3"], ["y(k-1)", "x1(k-1)*x3(k-1)^3", "x2(k-1)^3", "x3(k-2)^2*x2(k-1)"], [0.8, 0.5, 0.1, 0.2]
    )
    fitted = PolynomialFitted("c", model, ("E", "v", "sign(v)"), "F", multi_valued=("sign(v)",))
    assert fitted.term_labels() == {
        "y(k-1)": "F(k-1)",
        "x1(k-1)*x3(k-1)^3": "E(k-1)·sign(v)(k-1)",
        "x2(k-1)^3": "v(k-1)^3",
        "x2(k-1)*x3(k-2)^2": "v(k-1)·sign(v)(k-2)^2",
    }
    eq = fitted.equation()
    assert "0.5 E(k-1)·sign(v)(k-1)" in eq and "sign(v)(k-1)^3" not in eq and "0.1 v(k-1)^3" in eq
    table = fitted.describe().markdown
    assert "| `E(k-1)·sign(v)(k-1)` | `x1(k-1)*x3(k-1)^3` |" in table
