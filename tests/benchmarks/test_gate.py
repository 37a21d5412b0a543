"""Tests of the benchmark gate (``gate.py``) itself; ordinary tests, part of the default run.

Unit tests: the statuses (missing fails, optional-and-absent is named as
skipped, accuracy held to 1e-6, memory), re-measurement (best value kept, at
most ``remeasure`` re-runs, deterministic metrics not re-run), the command line
(exit codes, ``--refresh`` keeping the optional list).

End to end (subprocesses, one small benchmark -- FROLS on 1497 x 416
interleaved with its lstsq, 5 rounds): a baseline is measured, then

- the unchanged tree passes the gate while two busy-loop processes occupy
  both cores during the measurement (and the gate's re-measurements);
- a real 2x slowdown (``frols`` monkeypatched, by a pytest plugin loaded in
  the subprocess, to run twice) fails the gate, after a re-measurement (one
  here, to keep the test short; CI allows two).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import gate as G
import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
NODE = "tests/benchmarks/test_bench_narx.py::test_bench_frols_all_criteria"
TINY = ["--benchmark-min-rounds=5"]
TOL = G.Tolerances()


def entry(**metrics):
    return {"metrics": dict(metrics), "info": {}}


def statuses(rows):
    return {(r.benchmark, r.metric): r.status for r in rows}


# -- statuses -----------------------------------------------------------------------------


def test_renamed_benchmarks_fail_as_missing() -> None:
    """The issue's '0 ok, 0 regressed, 15 missing, 64 new -- PASSED' is a failure now."""
    base = {f"t.py::old{i}": entry(ratio_to_lstsq=1.0) for i in range(3)}
    cur = {f"t.py::new{i}": entry(ratio_to_lstsq=1.0) for i in range(3)}
    res = G.gate(cur, base, TOL, runner=None)
    assert res.count("MISSING") == 3 and res.count("NEW") == 3 and res.compared == 0
    assert not res.passed


def test_nothing_compared_fails_even_without_missing() -> None:
    res = G.gate({"t.py::a": entry(ratio_to_x=1.0)}, {}, TOL)
    assert res.count("NEW") == 1 and not res.failures and not res.passed


def test_missing_metric_fails() -> None:
    res = G.gate({"t.py::a": entry(ratio_to_x=1.0)}, {"t.py::a": entry(ratio_to_x=1.0, rrse_val=0.1)}, TOL)
    assert statuses(res.rows)[("t.py::a", "rrse_val")] == "MISSING" and not res.passed


def test_optional_benchmark_is_skipped_only_when_its_requirement_is_absent() -> None:
    base = {"t.py::a": entry(ratio_to_x=1.0), "t.py::peer": entry(speedup_x=100.0)}
    cur = {"t.py::a": entry(ratio_to_x=1.0)}
    absent = {"t.py::peer": {"requires": ["no_such_module_xyz"], "reason": "peer extra"}}
    res = G.gate(cur, base, TOL, optional=absent)
    row = next(r for r in res.rows if r.benchmark == "t.py::peer")
    assert row.status == "SKIPPED" and "no_such_module_xyz not installed" in row.note and res.passed
    present = {"t.py::peer": {"requires": ["json"], "reason": "installed here"}}
    assert not G.gate(cur, base, TOL, optional=present).passed  # installed but did not run: missing


@pytest.mark.parametrize(
    ("cur", "status"),
    [
        (0.1, "OK"),
        (0.1 * (1 + 1e-8), "OK"),
        (0.1 * (1 + 1e-5), "REGRESSED"),
        (0.05, "IMPROVED"),
        (float("inf"), "REGRESSED"),
        (float("nan"), "REGRESSED"),
    ],
)
def test_accuracy_is_held_tight(cur, status) -> None:
    assert G.compare_metric("rrse_val", 0.1, cur, TOL)[0] == status


@pytest.mark.parametrize(
    ("key", "base", "cur", "status"),
    [
        ("ratio_to_lstsq", 1.0, 1.49, "OK"),
        ("ratio_to_lstsq", 1.0, 1.51, "REGRESSED"),
        ("ratio_to_lstsq", 1.0, 0.6, "IMPROVED"),
        ("speedup_whole_fit", 100.0, 67.0, "OK"),
        ("speedup_whole_fit", 100.0, 66.0, "REGRESSED"),
        ("bytes_per_sample", 96.0, 110.0, "OK"),
        ("bytes_per_sample", 96.0, 121.0, "REGRESSED"),
        ("diverged_val", False, True, "REGRESSED"),
        ("diverged_val", True, False, "IMPROVED"),
    ],
)
def test_timing_memory_and_flags(key, base, cur, status) -> None:
    assert G.compare_metric(key, base, cur, TOL)[0] == status


def test_diverged_at_is_information() -> None:
    assert G.metric_kind("diverged_at_val") is None and G.metric_kind("median_s") is None


# -- re-measurement ------------------------------------------------------------------------


class FakeRunner:
    def __init__(self, values):
        self.values = list(values)
        self.calls: list[list[str]] = []

    def __call__(self, nodes):
        self.calls.append(list(nodes))
        v = self.values.pop(0)
        return {n: entry(ratio_to_lstsq=v, rrse_val=0.2) for n in nodes}


def test_a_noisy_regression_is_remeasured_and_passes_with_the_best_value() -> None:
    base = {"t.py::a": entry(ratio_to_lstsq=1.0, rrse_val=0.2), "t.py::b": entry(ratio_to_lstsq=1.0)}
    cur = {"t.py::a": entry(ratio_to_lstsq=2.5, rrse_val=0.2), "t.py::b": entry(ratio_to_lstsq=1.1)}
    run = FakeRunner([1.8, 1.05, 9.9])
    res = G.gate(cur, base, TOL, runner=run, remeasure=2, log=lambda s: None)
    assert run.calls == [["t.py::a"], ["t.py::a"]]  # only the suspect, stops once it passes
    assert res.passed and cur["t.py::a"]["metrics"]["ratio_to_lstsq"] == 1.05
    row = next(r for r in res.rows if r.metric == "ratio_to_lstsq" and r.benchmark == "t.py::a")
    assert row.status == "OK" and "best of 3 runs" in row.note


def test_a_lasting_regression_fails_after_the_remeasurements() -> None:
    base = {"t.py::a": entry(ratio_to_lstsq=1.0)}
    run = FakeRunner([2.1, 1.9, 0.1])
    res = G.gate({"t.py::a": entry(ratio_to_lstsq=2.0)}, base, TOL, runner=run, remeasure=2, log=lambda s: None)
    assert len(run.calls) == 2 and not res.passed
    assert res.failures[0].current == 1.9


def test_accuracy_regressions_are_not_remeasured() -> None:
    run = FakeRunner([1.0])
    res = G.gate(
        {"t.py::a": entry(ratio_to_lstsq=1.0, rrse_val=0.3)},
        {"t.py::a": entry(ratio_to_lstsq=1.0, rrse_val=0.2)},
        TOL,
        runner=run,
        log=lambda s: None,
    )
    assert run.calls == [] and not res.passed


# -- command line --------------------------------------------------------------------------


def _bench_json(path: Path, benchmarks: dict) -> Path:
    path.write_text(
        json.dumps(
            {
                "machine_info": {},
                "commit_info": {},
                "benchmarks": [
                    {"fullname": n, "name": n.split("::")[-1], "extra_info": m, "stats": {"median": 1.0}}
                    for n, m in benchmarks.items()
                ],
            }
        )
    )
    return path


def test_cli_exit_codes_and_refresh_keeps_optional(tmp_path, capsys) -> None:
    res = _bench_json(tmp_path / "r.json", {"t.py::a": {"ratio_to_lstsq": 1.0, "rrse_val": 0.1, "min_s": 0.2}})
    base = tmp_path / "base.json"
    assert G.main([str(res), str(base)]) == 2  # no baseline: nothing compared is an error
    assert G.main([str(tmp_path / "absent.json"), str(base)]) == 2
    assert G.main(["--refresh", str(res), str(base)]) == 0
    doc = json.loads(base.read_text())
    assert doc["optional"] == G.DEFAULT_OPTIONAL and doc["command"] == "bash .ci/bench --refresh"
    doc["optional"]["t.py::extra"] = {"requires": ["x"], "reason": "kept"}
    base.write_text(json.dumps(doc))
    assert G.main(["--refresh", str(res), str(base)]) == 0
    assert "t.py::extra" in json.loads(base.read_text())["optional"]
    assert G.main([str(res), str(base), "--remeasure", "0"]) == 0
    renamed = _bench_json(tmp_path / "n.json", {"t.py::b": {"ratio_to_lstsq": 1.0}})
    assert G.main([str(renamed), str(base), "--remeasure", "0"]) == 1
    assert "MISSING" in capsys.readouterr().out


# -- end to end: a real slowdown fails, a busy machine does not ---------------------------------

SLOWDOWN_PLUGIN = '''
"""pytest plugin (test_gate.py): workbench.narx.frols does its work twice -- a real 2x slowdown."""
import workbench.narx

_frols = workbench.narx.frols


def frols(*args, **kwargs):
    _frols(*args, **kwargs)
    return _frols(*args, **kwargs)


workbench.narx.frols = frols
'''


def _env(extra_path: Path | None = None) -> dict[str, str]:
    env = dict(os.environ)
    paths = [str(ROOT)] + ([str(extra_path)] if extra_path else []) + [env.get("PYTHONPATH", "")]
    env["PYTHONPATH"] = os.pathsep.join(p for p in paths if p)
    env.pop("PYTEST_ADDOPTS", None)
    return env


def _measure(out: Path, env: dict[str, str]) -> None:
    cmd = [
        sys.executable,
        "-m",
        "pytest",
        NODE,
        "-m",
        "bench",
        "-p",
        "no:cacheprovider",
        "-q",
        "--benchmark-json",
        str(out),
        *TINY,
    ]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=300, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]


def _gate(results: Path, baseline: Path, env: dict[str, str], remeasure: int = 2) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable,
        str(HERE / "gate.py"),
        str(results),
        str(baseline),
        f"--pytest-args={' '.join(TINY)}",
        f"--remeasure={remeasure}",
    ]
    return subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False)


@pytest.fixture(scope="module")
def measured_baseline(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("gate-e2e")
    _measure(d / "base-run.json", _env())
    assert G.main(["--refresh", str(d / "base-run.json"), str(d / "baseline.json")]) == 0
    return d / "baseline.json"


def test_gate_passes_an_unchanged_tree_while_both_cores_are_busy(measured_baseline, tmp_path) -> None:
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        _measure(tmp_path / "busy.json", _env())
        proc = _gate(tmp_path / "busy.json", measured_baseline, _env())
    finally:
        for p in busy:
            p.kill()
            p.wait()
    print(proc.stdout)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "gate: PASSED" in proc.stdout


def test_gate_fails_a_real_2x_slowdown(measured_baseline, tmp_path) -> None:
    (tmp_path / "slowdown_plugin.py").write_text(textwrap.dedent(SLOWDOWN_PLUGIN))
    env = _env(tmp_path)
    env["PYTEST_ADDOPTS"] = "-p slowdown_plugin"  # the gate's re-measurements inherit it too
    _measure(tmp_path / "slow.json", env)
    proc = _gate(tmp_path / "slow.json", measured_baseline, env, remeasure=1)  # one re-run keeps the test short
    print(proc.stdout)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert "REGRESSED" in proc.stdout and "ratio_to_lstsq" in proc.stdout
    assert "re-measuring 1 benchmark" in proc.stdout  # it was re-measured before failing


# -- float32 accuracy across CPUs; a reference of its own kind under load ---------------------------


def test_float32_accuracy_tolerates_another_cpu_and_float64_stays_tight() -> None:
    """The reported case: the RBF's rrse_loading_unloading read 0.17094771 on another CPU against
    0.17094747 (1.4e-6 relative, float32 training); a float64 polynomial result moved by 1e-5 still fails."""
    base = {"rbf": entry(rrse_loading_unloading=0.17094747, rrse_x=0.1), "poly": entry(rrse_x=0.1)}
    cur = {
        "rbf": {"metrics": {"rrse_loading_unloading": 0.17094771, "rrse_x": 0.1 * (1 + 1e-5)},
                "info": {"float32_metrics": ["rrse_loading_unloading", "rrse_x"]}},
        "poly": entry(rrse_x=0.1 * (1 + 1e-5)),
    }  # fmt: skip
    got = statuses(G.compare(cur, base, TOL))
    assert got[("rbf", "rrse_loading_unloading")] == "OK" and got[("rbf", "rrse_x")] == "OK"
    assert got[("poly", "rrse_x")] == "REGRESSED"


@pytest.mark.parametrize("change", [1e-2, 1e-3])
def test_a_real_float32_accuracy_change_still_fails(change) -> None:
    base = {"rbf": entry(rrse_a=0.2)}
    cur = {"rbf": {"metrics": {"rrse_a": 0.2 * (1 + change)}, "info": {"float32_metrics": ["rrse_a"]}}}
    assert statuses(G.compare(cur, base, TOL))[("rbf", "rrse_a")] == "REGRESSED"


def test_the_committed_baseline_perturbed_like_other_hardware_passes() -> None:
    """Every float32 metric of the committed baseline moved by 1e-5 relative (another CPU) passes; the
    same perturbation of a float64 metric fails."""
    baseline = G.load_results(G.DEFAULT_BASELINE)
    f32 = {
        "tests/benchmarks/test_bench_pipelines.py::test_bench_pipeline_fit[rbf]": lambda k: k.startswith("rrse_"),
        "tests/benchmarks/test_bench_experiment.py::test_bench_experiment_reduced": lambda k: k.startswith("rrse_rbf_"),
    }
    current = {}
    for name, b in baseline.items():
        pick = f32.get(name, lambda k: False)
        keys = sorted(k for k in b["metrics"] if pick(k))
        metrics = {k: (v * (1 + 1e-5) if k in keys else v) for k, v in b["metrics"].items()}
        current[name] = {"metrics": metrics, "info": {"float32_metrics": keys}}
    assert sum(len(c["info"]["float32_metrics"]) for c in current.values()) == 8
    rows = G.compare(current, baseline, TOL)
    assert not [r for r in rows if r.status == "REGRESSED"]
    poly = "tests/benchmarks/test_bench_pipelines.py::test_bench_pipeline_fit[classical]"
    current[poly]["metrics"]["rrse_random"] *= 1 + 1e-5
    assert statuses(G.compare(current, baseline, TOL))[(poly, "rrse_random")] == "REGRESSED"


def test_every_timing_benchmark_of_the_candidate_matrix_has_a_python_reference() -> None:
    """The candidate matrix is timed against the same matrix built by a plain Python loop over the
    terms (the same kind of work), not against one element-wise multiply (one C call)."""
    baseline = G.load_results(G.DEFAULT_BASELINE)
    name = "tests/benchmarks/test_bench_narx.py::test_bench_candidate_matrix"
    assert set(baseline[name]["metrics"]) == {"ratio_to_python_terms"}


@pytest.mark.slow
def test_candidate_matrix_passes_the_committed_baseline_while_both_cores_are_busy(tmp_path) -> None:
    """The way it failed: ratio_to_multiply read 15.4-19.7 against 9.5 with both cores busy."""
    node = "tests/benchmarks/test_bench_narx.py::test_bench_candidate_matrix"
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        cmd = [sys.executable, "-m", "pytest", node, "-m", "bench", "-p", "no:cacheprovider", "-q",
               "--benchmark-json", str(tmp_path / "r.json"), *TINY]  # fmt: skip
        proc = subprocess.run(cmd, cwd=ROOT, env=_env(), capture_output=True, text=True, timeout=300, check=False)
        assert proc.returncode == 0, proc.stdout[-3000:]
    finally:
        for p in busy:
            p.kill()
            p.wait()
    results = G.load_results(tmp_path / "r.json")
    baseline = {node: G.load_results(G.DEFAULT_BASELINE)[node]}
    rows = G.compare(results, baseline, TOL)
    assert [r.status for r in rows] in (["OK"], ["IMPROVED"]), [r.cells() for r in rows]
