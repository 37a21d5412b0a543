"""rerun recordings: read back with RrdReader and the rerun CLI; content, not only that they are written."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from workbench.tracking import APPLICATION_ID, TrackingOptions, write_recording  # noqa: E402
from workbench.tracking import blueprint as bp  # noqa: E402
from workbench.tracking import paths as P  # noqa: E402

FAST = ["catalog.rbf.one_step.epochs=20", "catalog.rbf.free_run.epochs=5"]
RERUN = Path(sys.executable).with_name("rerun")


def _cli(*args: str) -> subprocess.CompletedProcess:
    exe = str(RERUN) if RERUN.exists() else shutil.which("rerun")
    if exe is None:
        pytest.skip("rerun CLI not installed")
    env = {**os.environ, "RERUN_ANALYTICS": "0"}
    return subprocess.run([exe, *args], capture_output=True, text=True, env=env, timeout=120)


def _run(compose_cfg, out: Path, extra=()):
    from workbench.app.main import run

    cfg = compose_cfg([*FAST, f"output_dir={out}", *extra])
    return run(cfg)


def _rows(path: Path) -> dict[str, dict[str, int]]:
    """entity -> {"static": rows, "temporal": rows, <component>: 1 if present}."""
    out: dict[str, dict[str, int]] = {}
    for ch in RrdReader(path).stream():
        d = out.setdefault(ch.entity_path, {"static": 0, "temporal": 0})
        d["static" if ch.is_static else "temporal"] += ch.num_rows
        for name in ch.to_record_batch().schema.names:
            d[name] = 1
    return out


def _scalars(path: Path, entity: str) -> np.ndarray:
    vals, ks = [], []
    for ch in RrdReader(path).stream().filter(content=entity, is_static=False):
        rb = ch.to_record_batch()
        ks += rb.column(P.SAMPLE).to_pylist()
        vals += [v[0] for v in rb.column("Scalars:scalars").to_pylist()]
    order = np.argsort(ks, kind="stable")
    return np.asarray(vals)[order]


@pytest.fixture(scope="module")
def runs(compose_cfg, tmp_path_factory):
    root = tmp_path_factory.mktemp("tracking")
    a = _run(compose_cfg, root / "a")
    a2 = _run(compose_cfg, root / "a2")
    return root, a, a2


def test_recording_identity_blueprint_and_atomic_write(runs):
    root, a, _ = runs
    path = Path(a.files["recording"])
    assert path == root / "a" / "recording.rrd"
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".recording.rrd")]  # no temp file left
    reader = RrdReader(path)
    (store,) = reader.recordings()
    assert store.application_id == APPLICATION_ID
    assert store.recording_id == a.run_id
    assert reader.blueprints(), "the default blueprint is saved in the file"
    assert a.summary.get("recording_error") is None
    # the blueprint is activated, not only offered as the default: in the file the recording's store comes
    # first, and the viewer keeps the heuristic layout it built for it over a default blueprint
    printed = _cli("rrd", "print", str(path)).stdout
    (command,) = [ln for ln in printed.splitlines() if ln.startswith("BlueprintActivationCommand(")]
    assert "make_active: true" in command and "make_default: true" in command, command


def test_entity_layout_and_row_counts(runs):
    _, a, _ = runs
    path = Path(a.files["recording"])
    rows = _rows(path)
    val = a.data.validation
    for set_name, ds in val.items():
        n = len(ds)
        assert rows[P.data_output(set_name)]["temporal"] == n
        for name in ds.input_names:
            assert rows[P.data_input(set_name, name)]["temporal"] == n
        for plane in P.PLANES:
            assert "LineStrips2D:strips" in rows[P.loop(set_name, plane, P.MEASURED)]
    for pipe, run in a.runs.items():
        assert run.ok
        for set_name, sr in run.sets.items():
            n = len(sr.simulation.y)
            assert n == len(val[set_name])
            assert rows[P.simulated(pipe, set_name)]["temporal"] == n
            assert rows[P.error(pipe, set_name)]["temporal"] == n
            assert "SeriesLines:names" in rows[P.error(pipe, set_name)]  # style logged, static
            for plane in P.PLANES:
                assert "LineStrips2D:strips" in rows[P.loop(set_name, plane, pipe)]
        assert rows[P.equilibria(pipe, "loading", "stable")]["static"] == 1
        assert rows[P.equilibria(pipe, "unloading", "stable")]["static"] == 1
        assert "TextDocument:text" in rows[P.model(pipe)]
    for pipe in ("classical", "cluster"):
        sel = a.runs[pipe].fitted.steps.selection
        assert "BarChart:values" in rows[P.selection_err(pipe)]
        assert rows[P.selection_criterion(pipe)]["temporal"] == len(sel.criteria[sel.criterion])
    ev = a.runs["cluster"].fitted.steps.evolution
    hist = np.asarray(ev.history)
    for j, cl in enumerate(ev.clusters):  # one row per nested model in which the cluster is present
        n = int(np.isfinite(hist[:, j]).sum())
        assert rows.get(P.cluster_coefficient("cluster", str(cl)), {"temporal": 0})["temporal"] == n
    hist = a.runs["rbf"].fitted.loss_history_
    assert rows[P.training_loss("rbf", "heldout")]["temporal"] == len(hist["epoch"])
    assert "TextDocument:text" in rows[P.SUMMARY]


def test_values_are_the_reports(runs):
    _, a, _ = runs
    path = Path(a.files["recording"])
    set_name = "sine_1hz"
    ds = a.data.validation[set_name]
    s = a.data.scaling.scale("F")
    y = a.runs["cluster"].sets[set_name].simulation.y
    np.testing.assert_allclose(_scalars(path, P.simulated("cluster", set_name)), y * s)
    np.testing.assert_allclose(_scalars(path, P.error("cluster", set_name)), (ds.output - y) * s)
    np.testing.assert_allclose(_scalars(path, P.data_output(set_name)), ds.output * s)
    # ERR bars are the selection's ERR, in selection order
    (ch,) = list(RrdReader(path).stream().filter(content=P.selection_err("classical")))
    tensor = ch.to_record_batch().column("BarChart:values").to_pylist()[0][0]
    buf = tensor["buffer"]
    bars = next(v for v in buf.values() if v is not None) if isinstance(buf, dict) else buf
    np.testing.assert_allclose(np.asarray(bars, dtype=float), a.runs["classical"].fitted.steps.selection.err)
    (doc,) = list(RrdReader(path).stream().filter(content=P.SUMMARY))
    text = doc.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    # the comparison table minus the wall-clock column (so the same run gives the same recording)
    assert "fit s" not in text and "| RRSE sine_1hz |" in text or "RRSE sine_1hz" in text
    for pipe, entry in a.summary["pipelines"].items():
        assert f"{entry['validation']['sine_1hz']['rrse']:.4f}" in text


def test_rrd_verify_and_same_run_twice_compares_equal(runs):
    _, a, a2 = runs
    p1, p2 = a.files["recording"], a2.files["recording"]
    assert a.run_id == a2.run_id
    v = _cli("rrd", "verify", p1, p2)
    assert v.returncode == 0, v.stderr[-2000:]
    c = _cli("rrd", "compare", "--unordered", p1, p2)
    assert c.returncode == 0, (c.stdout + c.stderr)[-3000:]


def test_failed_pipeline_is_recorded(compose_cfg, tmp_path, monkeypatch):
    import dataclasses

    import workbench.runs.runner as ex

    real = ex.run_pipeline

    def failing(entry, bundle, analysis, timeout):
        if entry.name == "cluster":
            entry = dataclasses.replace(entry, pipeline=None, error="injected failure")
        return real(entry, bundle, analysis, timeout)

    monkeypatch.setattr(ex, "run_pipeline", failing)
    # one process: the injected failure patches this process's runner (a worker would fit cluster unpatched)
    rep = _run(compose_cfg, tmp_path, ["pipelines=[classical,cluster]", "pipeline_jobs=1"])
    assert rep.runs["cluster"].status == "failed"
    path = Path(rep.files["recording"])
    assert _cli("rrd", "verify", str(path)).returncode == 0
    rows = _rows(path)
    assert P.simulated("classical", "sine_1hz") in rows
    assert not any(e.startswith("/pipelines/cluster/") for e in rows)
    (doc,) = list(RrdReader(path).stream().filter(content=P.SUMMARY))
    text = doc.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    assert "cluster failed" in text and "injected failure" in text
    (doc,) = list(RrdReader(path).stream().filter(content=P.model("cluster")))
    assert "injected failure" in doc.to_record_batch().column("TextDocument:text").to_pylist()[0][0]


def test_blueprint_is_pure_and_has_a_tab_per_set():
    layout = bp.RunLayout(
        pipelines=("classical", "rbf"),
        sets=("a", "b"),
        ok={"classical": ("a", "b"), "rbf": ("a",)},
        loop_set="b",
        equilibria=("classical",),
        selection=("classical",),
        training=("rbf",),
    )
    b1, b2 = bp.run_blueprint(layout), bp.run_blueprint(layout)
    root1, root2 = b1.root_container, b2.root_container
    assert root1.id == root2.id
    names = [t.name for t in root1.contents]
    assert names[:2] == ["a", "b"] and "bounding structures" in names and "summary & models" in names
    assert root1.active_tab == 1  # the loop set
    # rbf was not simulated on b: its curves are not in b's views
    tab_b = root1.contents[1]
    loops = tab_b.contents[0].contents[0]
    assert P.loop("b", "F-x", "classical") in loops.contents and P.loop("b", "F-x", "rbf") not in loops.contents


def test_write_recording_honours_options(runs, tmp_path):
    _, a, _ = runs
    path = write_recording(a, tmp_path / "r.rrd", TrackingOptions(log_data=False, log_selection=False))
    rows = _rows(path)
    assert not any(e.startswith("/data/") and rows[e]["temporal"] for e in rows)
    assert not any(e.startswith("/selection/") for e in rows)
    assert P.simulated("classical", "sine_1hz") in rows


def test_sweep_recording(runs, compose_cfg, tmp_path):
    from workbench.runs.sweep import collect
    from workbench.tracking import write_sweep_recording

    root, a, _ = runs
    b = _run(compose_cfg, root / "b", ["seed=1"])
    multi = tmp_path / "multi"
    for job, (src, seed) in enumerate([(root / "a", 0), (root / "b", 1)]):
        shutil.copytree(src, multi / str(job))
        (multi / str(job) / ".hydra").mkdir()
        (multi / str(job) / ".hydra" / "overrides.yaml").write_text(f"- seed={seed}\n")
    (multi / "2" / ".hydra").mkdir(parents=True)  # a job that died before writing anything
    (multi / "2" / ".hydra" / "overrides.yaml").write_text("- seed=2\n")
    table = collect(multi)
    path = write_sweep_recording(table, multi / "sweep.rrd")
    assert _cli("rrd", "verify", str(path)).returncode == 0
    reader = RrdReader(path)
    assert reader.blueprints()
    rows = _rows(path)
    for rep in (a, b):
        for pipe, run in rep.runs.items():
            for set_name, sr in run.sets.items():
                assert rows[P.run_error(rep.run_id, set_name, pipe)]["temporal"] == len(sr.simulation.y)
                assert "LineStrips2D:strips" in rows[P.run_loop(rep.run_id, set_name, "F-x", pipe)]
        names = [
            ch.to_record_batch().column("SeriesLines:names").to_pylist()[0][0]
            for ch in reader.stream().filter(content=P.run_error(rep.run_id, "sine_1hz", "cluster"), is_static=True)
        ]
        # labels lead with the swept values, then the pipeline; the run id is in the entity path only
        assert names and names[0].startswith(f"seed={rep.config['seed']} · cluster") and rep.run_id not in names[0]
    for pipe in a.runs:
        assert rows[P.metric("rrse", "sine_1hz", pipe, "runs")]["temporal"] == 2
    # metric values are the jobs' summary values
    vals = _scalars(path, P.metric("rrse", "sine_1hz", "cluster", "runs"))
    expect = sorted(
        json.loads((multi / j / "summary.json").read_text())["pipelines"]["cluster"]["validation"]["sine_1hz"]["rrse"]
        for j in ("0", "1")
    )
    # the metric is shown as log10 where its bounded values span 1.5 decades over every pipeline and set
    # (tracking.sweep.metric_scales): the linear baselines' ~2 on loading_unloading beside the nonlinear models' ~0.03 do
    from workbench.tracking.ranges import spans_decades

    every = [
        v["rrse"]
        for j in ("0", "1")
        for p in json.loads((multi / j / "summary.json").read_text())["pipelines"].values()
        for v in (p.get("validation") or {}).values()
        if v.get("rrse") is not None
    ]
    np.testing.assert_allclose(sorted(vals), np.log10(expect) if spans_decades(every, 1.5) else expect)
    (doc,) = list(reader.stream().filter(content=P.SUMMARY))
    text = doc.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    assert "job 2" in text
    assert f"| seed=1 | ok | `{b.run_id}` |" in text  # the run table maps labels to run ids
    # the error views' fixed x range ends at the records' last sample (every run here is bounded)
    from workbench.tracking.sweep import _job_recordings, record_ends

    jobs, _ = _job_recordings(table)
    assert record_ends(table, jobs) == {s: len(ds) - 1 for s, ds in a.data.validation.items()}


def test_refined_model_overlays_its_free_run_before_refinement(runs):
    """The cluster pipeline refines by default: its set results carry the start model's free run, which the
    recording logs beside the refined one (the before/after overlay) and the summary reports as RRSE."""
    root, a, _ = runs
    run = a.runs["cluster"]
    rec = run.fitted.steps.refinement
    assert rec is not None
    for set_name, sr in run.sets.items():
        if not rec.result.improved:
            assert sr.unrefined is None
            continue
        ds = a.data.validation[set_name]
        start = rec.result.start
        expect = start.simulate(ds.input_matrix, ds.output[: start.max_lag], bound=sr.simulation.bound).y
        np.testing.assert_array_equal(sr.unrefined.y, expect)
        n = sr.unrefined.diverged_at if sr.unrefined.diverged else len(ds)
        k = a.data.scaling.scale(ds.output_name)
        np.testing.assert_allclose(
            _scalars(Path(a.files["recording"]), P.unrefined("cluster", set_name)), expect[:n] * k, rtol=1e-12
        )
        assert (
            a.summary["pipelines"]["cluster"]["validation"][set_name]["rrse_unrefined"] is not None
            or sr.unrefined.diverged
        )
    assert all(sr.unrefined is None for sr in a.runs["classical"].sets.values())  # classical does not refine


def test_sem_selection_history_is_recorded(compose_cfg, tmp_path):
    """Terms added/pruned and the free-run MSE of every step of the simulation-error selection."""
    a = _run(compose_cfg, tmp_path / "sem", ["pipelines=[sem]", "catalog.sem.selection.n_max=4"])
    sem = a.runs["sem"].fitted.steps.sem
    path = Path(a.files["recording"])
    mse = np.array([h.mse for h in sem.history])
    np.testing.assert_allclose(_scalars(path, P.sem_history("sem", "mse")), mse[np.isfinite(mse)], rtol=1e-12)
    added = [h.mse for h in sem.history if h.action == "added" and np.isfinite(h.mse)]
    np.testing.assert_allclose(_scalars(path, P.sem_history("sem", "added")), added, rtol=1e-12)
    (doc,) = list(RrdReader(path).stream().filter(content=P.sem_history("sem", "table")))
    text = doc.to_record_batch().column("TextDocument:text").to_pylist()[0][0]
    assert all(f"`{h.term}`" in text for h in sem.history if h.term is not None)
