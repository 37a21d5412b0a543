"""No silently wrong results, no tracebacks for user mistakes, sizes guarded up front
(issue 15, items 5, 6 and 7)."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.app.main import exit_code, run
from workbench.data import MRDamperData, make_dataset
from workbench.narx import candidate_terms
from workbench.pipelines.classical import ClassicalPipeline
from workbench.pipelines.cluster import ClusterPipeline
from workbench.pipelines.polynomial import MAX_CANDIDATE_BYTES, candidate_count, check_pool_size, pool_size
from workbench.runs import AnalysisSettings

from ..conftest import ROOT

TINY = ["experiment=tiny", "tracking=off"]
FAST = TINY + ["pipelines=[cluster]"]


# -- 5. no silently wrong results -----------------------------------------------------------------


def test_no_validation_set_is_not_evaluated_rather_than_stable(compose_cfg, tmp_path):
    rep = run(compose_cfg(FAST + ["data.validation=[]"]), output_dir=tmp_path)
    p = rep.summary["pipelines"]["cluster"]
    assert p["status"] == "ok" and p["stable_in_free_run"] is None and p["validation_sets_evaluated"] == 0
    row = next(ln for ln in rep.summary_markdown.splitlines() if ln.startswith("| cluster |"))
    assert "| not evaluated |" in row and "yes" not in row


def test_a_free_run_done_still_says_yes_or_no(compose_cfg, tmp_path):
    rep = run(compose_cfg(FAST + ["data.validation=[sine_1hz]"]), output_dir=tmp_path)
    assert rep.summary["pipelines"]["cluster"]["stable_in_free_run"] in (True, False)
    assert rep.summary["pipelines"]["cluster"]["validation_sets_evaluated"] == 1


DUPLICATE_INPUTS = [
    ["E", "E", "v"],
    ["v", "E", "v"],
    ["sign(v)", "v", "sign(v)"],
    ["E", " E", "v"],
    ["F", "v"],
    ["E", "v", "F"],
]


@pytest.mark.parametrize("inputs", DUPLICATE_INPUTS)
def test_repeated_or_output_input_channel_is_an_error(inputs):
    with pytest.raises(ValueError, match="inputs: "):
        MRDamperData(n_samples=300, n_identification=200, inputs=inputs).build(0)
    t = np.arange(10) * 0.1
    with pytest.raises(ValueError, match="inputs: "):
        make_dataset("d", t, {"E": t, "v": t, "F": t}, inputs=inputs, output="F")


@pytest.mark.parametrize(
    "key, value, msg",
    [
        ("grid_points", 0, "grid_points must be an integer >= 2"),
        ("grid_points", 1, "grid_points"),
        ("grid_points", -5, "grid_points"),
        ("grid_points", 2.5, "grid_points"),
        ("grid_points", True, "grid_points"),
        ("path_points", 0, "path_points"),
        ("path_points", 1, "path_points"),
        ("local_memory_window", 0, "local_memory_window"),
        ("divergence_factor", 0.0, "divergence_factor"),
        ("divergence_factor", -1.0, "divergence_factor"),
        ("divergence_factor", math.inf, "divergence_factor"),
        ("divergence_factor", math.nan, "divergence_factor"),
        ("loop_set", "", "loop_set"),
        ("equilibria", "yes", "equilibria"),
    ],
)
def test_analysis_settings_are_validated(key, value, msg):
    with pytest.raises(ValueError, match=f"analysis.{msg}"):
        AnalysisSettings(**{key: value})


# -- 6. configuration mistakes: one clear line, recorded, nothing computed ---------------------------

CONFIG_MISTAKES = [
    ("+data.unknown=1", "data: unknown key(s) data.unknown; allowed: params, dt, n_samples"),
    ("+data.n_sample=10", "data.n_sample; allowed"),
    ("+catalog.cluster.n_ordr=5", "catalog.cluster: unknown key(s) catalog.cluster.n_ordr; allowed: name, ylag"),
    ("+analysis.grid=3", "analysis: unknown key(s) analysis.grid; allowed: loop_set"),
    ("+tracking.enable=true", "tracking: unknown key(s) tracking.enable"),
    ("+system.parms={}", "system: unknown key(s) system.parms; allowed: name, params"),
    ("+seeds=3", "unknown top-level key(s) ['seeds']; allowed: seed, pipelines"),
    ("+outputdir=x", "unknown top-level key(s) ['outputdir']"),
    ("analysis.grid_points=0", "analysis.grid_points must be an integer >= 2, got 0"),
    ("analysis.grid_points=1", "analysis.grid_points must be an integer >= 2, got 1"),
    ("analysis.path_points=0", "analysis.path_points"),
    ("analysis.local_memory_window=0", "analysis.local_memory_window"),
    ("analysis.divergence_factor=0", "analysis.divergence_factor"),
    ("analysis.divergence_factor=-3", "analysis.divergence_factor"),
    ("analysis.loop_set=''", "analysis.loop_set"),
    ("data.inputs=[E,E,v]", "inputs: channel 'E' appears more than once in ['E', 'E', 'v']"),
    ("data.inputs=[v,v]", "inputs: channel 'v' appears more than once"),
    ("data.inputs=[E,F]", "inputs: 'F' is the output channel"),
    ("data.inputs=[E,w]", "unknown channel 'w'"),
    ("data.validation=[random,random]", "validation sets repeated"),
    ("data.validation=[nope]", "unknown validation set(s) ['nope']"),
    ("data.n_identification=5000", "split longer than the record"),
    ("data.n_samples=1", "n_samples must be an integer >= 2"),
    ("data.dt=0", "dt must be positive"),
    ("data.dt=-0.1", "dt must be positive"),
    ("data.scaling=minmax", "scaling"),
    ("data.output_noise=-0.1", "noise fraction for 'F' must be >= 0"),
    ("data.simulation.transient=-1", "data.simulation.transient must be >= 0 seconds"),
    ("data.simulation.cutoff_hz=1000", "cutoff"),
    ("pipelines=[]", "pipelines: empty list"),
    ("pipelines=[foo]", "unknown pipeline(s) ['foo']"),
    ("pipelines=[cluster,cluster]", "repeated entries"),
]


@pytest.mark.parametrize("override, message", CONFIG_MISTAKES)
def test_configuration_mistakes_are_one_clear_message(compose_cfg, tmp_path, override, message):
    rep = run(compose_cfg(FAST + [override]), output_dir=tmp_path)
    assert rep.error is not None and message in rep.error, rep.error
    assert "\n" not in rep.error and "Traceback" not in rep.error
    assert rep.runs == {} and exit_code(rep.summary) == 2  # nothing was fitted
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["status"] == "failed" and s["error"] == rep.error


PIPELINE_MISTAKES = [
    ("catalog.cluster.selection.criterion=nonsense", "catalog.cluster.selection.criterion must be one of"),
    ("catalog.cluster.selection.rule=sometimes", "catalog.cluster.selection.rule must be one of"),
    ("catalog.cluster.degree=0", "catalog.cluster.degree must be an integer >= 1, got 0"),
    ("catalog.cluster.ylag=0", "catalog.cluster.ylag must be an integer >= 1, got 0"),
    ("catalog.cluster.selection.n_order=0", "catalog.cluster.selection.n_order must be an integer >= 1, got 0"),
    ("catalog.cluster.selection.zero_rtol=2", "catalog.cluster.selection.zero_rtol must be in [0, 1)"),
    (
        "catalog.cluster.refinement.mode=yes",
        "catalog.cluster.refinement.mode must be one of ['none', 'simulation'], got 'yes'",
    ),
    (
        "catalog.cluster.estimator.method=gls",
        "catalog.cluster.estimator.method must be one of ['ls', 'els'], got 'gls'",
    ),
    ("catalog.cluster.refinement.stress=-1", "catalog.cluster.refinement.stress must be a finite number >= 0"),
    (
        "+catalog.cluster.refinement.strss=1",
        "catalog.cluster.refinement: unknown key(s) catalog.cluster.refinement.strss; allowed: mode",
    ),
    ("catalog.cluster.max_candidate_bytes=0", "catalog.cluster.max_candidate_bytes must be a positive number"),
    ("catalog.cluster.max_candidate_bytes=1000", "above max_candidate_bytes"),
    ("catalog.cluster.degree=10", "646,646 candidate terms"),
]


@pytest.mark.parametrize("override, message", PIPELINE_MISTAKES)
def test_pipeline_mistakes_fail_that_pipeline_with_a_clear_message(compose_cfg, tmp_path, override, message):
    rep = run(compose_cfg(FAST + [override]), output_dir=tmp_path)
    p = rep.summary["pipelines"]["cluster"]
    assert p["status"] == "failed" and message in p["error"] and exit_code(rep.summary) == 1


def _cli(*args, **kw):
    return subprocess.Popen(
        [sys.executable, "experiments/compare.py", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        **kw,
    )


_SLOW = pytest.mark.slow  # each case starts a Python process (seconds); the in-process tests cover the rest
CLI_MISTAKES = [
    (["+data.unknown=1"], "error: data: unknown key(s) data.unknown; allowed: params"),
    pytest.param(["analysis.grid_points=0"], "error: analysis.grid_points must be an integer >= 2, got 0", marks=_SLOW),
    pytest.param(["data.nope=1"], "Could not override 'data.nope'", marks=_SLOW),
    (["hydra.run.dir={logdir}"], "error: cannot write Hydra's run directory or log: [Errno 21] Is a directory"),
    pytest.param(["hydra.run.dir={blocked}"], "error: cannot write Hydra's run directory or log", marks=_SLOW),
    pytest.param(["output_dir={used}"], "is not empty", marks=_SLOW),
]


@pytest.mark.parametrize("args, message", CLI_MISTAKES)
def test_command_line_mistakes_are_one_line_on_stderr_and_exit_2(tmp_path, args, message):
    (tmp_path / "file").write_text("x")
    (tmp_path / "logdir" / "compare.log").mkdir(parents=True)
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "summary.json").write_text("{}")
    fill = {"blocked": tmp_path / "file" / "run", "logdir": tmp_path / "logdir", "used": tmp_path / "used"}
    args = [a.format(**fill) for a in args]
    extra = [] if any(a.startswith("hydra.run.dir") for a in args) else [f"hydra.run.dir={tmp_path / 'h'}"]
    out, err = _cli(*FAST, *extra, *args).communicate(timeout=300)
    assert message in err and "Traceback" not in err + out, err
    lines = [ln for ln in err.splitlines() if not ln.startswith("[")]  # log records start with a timestamp
    assert len(lines) == 1, err


@pytest.mark.slow
def test_ctrl_c_is_one_line_exit_130_and_keeps_the_finished_fits(tmp_path):
    """SIGINT while the RBF trains (after the cluster pipeline finished)."""
    out = tmp_path / "run"
    p = _cli(
        *TINY,
        "pipelines=[cluster,rbf]",
        f"output_dir={out}",
        f"hydra.run.dir={tmp_path / 'h'}",
        "catalog.rbf.one_step.epochs=100000",
        "catalog.rbf.stopping.patience=100000",
        "catalog.rbf.free_run.epochs=0",
        "catalog.rbf.runtime.log_every=1",
    )
    deadline = time.monotonic() + 240
    log = tmp_path / "h" / "compare.log"
    while not (log.exists() and "fitting rbf" in log.read_text()):
        assert p.poll() is None and time.monotonic() < deadline, p.stderr.read()[-2000:]
        time.sleep(0.2)
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err[-2000:]
    lines = [ln for ln in err.splitlines() if not ln.startswith("[")]
    assert lines == [f"interrupted: during pipeline 'rbf'; finished results in {out}"] and "Traceback" not in err
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "interrupted" and s["pipelines"]["cluster"]["status"] == "ok"
    assert (out / "models" / "cluster.json").exists()


# -- 7. sizes guarded up front ------------------------------------------------------------------------


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 3), st.integers(0, 3), st.integers(0, 3), st.integers(1, 3))
def test_candidate_count_closed_form_matches_the_generated_pool(ylag, n_inputs, xlag, degree):
    inputs = [f"x{i + 1}" for i in range(n_inputs)]
    n = ylag + n_inputs * xlag
    assert (
        candidate_count(n, degree)
        == len(candidate_terms("y", inputs, ylag, xlag, degree))
        == math.comb(n + degree, degree)
    )
    assert candidate_count(n, degree, constant=False) == len(candidate_terms("y", inputs, ylag, xlag, degree, False))


def _ds(n=600):
    t = np.arange(n) * 0.01
    return make_dataset("d", t, {"E": np.sin(t), "v": np.cos(3 * t), "F": np.sin(2 * t)}, inputs=["E", "v"], output="F")


def test_pool_size_estimate_is_the_matrix_that_would_be_built():
    from workbench.pipelines.polynomial import full_pool

    ds = _ds()
    count, rows, nbytes = pool_size(ds, 2, 2, 2)
    pool = full_pool(ds, 2, 2, 2)
    assert count == pool.n_generated == math.comb(6 + 2, 2) and rows == pool.P.shape[0] == 598
    assert nbytes == 8 * rows * count


@pytest.mark.parametrize("cls", [ClassicalPipeline, ClusterPipeline])
@pytest.mark.parametrize("degree, limit", [(10, MAX_CANDIDATE_BYTES), (6, 1e6), (3, 1e4)])
def test_oversized_pool_is_refused_before_it_is_built(cls, degree, limit, monkeypatch):
    import workbench.pipelines.polynomial as poly

    monkeypatch.setattr(poly, "candidate_terms", lambda *a, **k: pytest.fail("pool built before the size check"))
    ds = _ds(200_000) if degree == 10 else _ds()
    with pytest.raises(ValueError, match="above max_candidate_bytes") as exc:
        cls(degree=degree, max_candidate_bytes=limit).fit(ds)
    msg = str(exc.value)
    count = math.comb(3 + 2 * 3 + degree, degree)  # ylag 3, two inputs with lags 3
    assert f"{count:,} candidate terms" in msg and msg.startswith(f"{cls().name}: ")
    assert msg.endswith("or raise max_candidate_bytes") and "catalog." not in msg  # no Hydra path in a pipeline


def test_size_check_passes_the_paper_pool():
    ds = _ds()
    assert check_pool_size(ds, 3, 3, 3, MAX_CANDIDATE_BYTES) == math.comb(9 + 3, 3)
