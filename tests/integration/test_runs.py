"""Finding and comparing runs across days (experiments/runs.py): real runs, a real sweep, one index."""

import json
import os
import shutil
import subprocess
import sys

import pytest

from workbench.app.runs import main as runs_main

from ..conftest import ROOT

TINY = ["experiment=tiny", "pipelines=[classical,cluster]"]


def _compare(env, *args, rc=0):
    p = subprocess.run(
        [
            sys.executable,
            "experiments/compare.py",
            *(a for a in args if a == "-m"),
            *TINY,
            *(a for a in args if a != "-m"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
        env=env,
    )
    assert p.returncode == rc, p.stderr[-3000:]
    return p


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Two single runs on different days with different output noise (recordings on) and a two-job
    sweep on a third day, all recorded in one index ``outputs/runs.sqlite``."""
    root = tmp_path_factory.mktemp("runs")
    index = root / "outputs" / "runs.sqlite"
    env = {**os.environ, "WORKBENCH_RUN_INDEX": str(index)}
    singles = [root / "outputs" / "2026-12-01" / "10-00-00-aaaa", root / "outputs" / "2026-12-03" / "15-20-00-bbbb"]
    for d, noise in zip(singles, (0.05, 0.1)):
        _compare(env, f"hydra.run.dir={d}", f"data.output_noise={noise}")
    sweep = root / "multirun" / "2026-12-02" / "09-00-00-cccc"
    _compare(env, "-m", "tracking=off", f"hydra.sweep.dir={sweep}", "data.output_noise=0.02,0.08")
    return {"root": root, "index": index, "singles": singles, "sweep": sweep}


def runs(world, *args, capsys):
    rc = runs_main(["--index", str(world["index"]), *args])
    out, err = capsys.readouterr()
    return rc, out, err


def test_two_days_of_singles_and_a_sweep_all_appear(world, capsys):
    rc, out, err = runs(
        world, "list", "--format", "json", "--columns", "time,data,sweep,job,data.output_noise", capsys=capsys
    )
    assert rc == 0, err
    rows = json.loads(out)
    assert sorted((r["time"][:10], r["data.output_noise"]) for r in rows) == [
        ("2026-12-01", 0.05),
        ("2026-12-02", 0.02),
        ("2026-12-02", 0.08),
        ("2026-12-03", 0.1),
    ]
    assert {r["data"] for r in rows} == {"mr_damper"}  # the Hydra choice, from .hydra/hydra.yaml
    assert sorted(r["job"] for r in rows if r["sweep"]) == ["0", "1"]
    rc, out, _ = runs(world, "list", capsys=capsys)  # the terminal table: newest first
    assert rc == 0 and out.index("2026-12-03") < out.index("2026-12-02") < out.index("2026-12-01")


def _summary(d):
    return json.loads((d / "summary.json").read_text())


def test_filters_agree_with_the_summaries(world, capsys):
    s = [_summary(d) for d in world["singles"]]
    cut = (
        s[0]["pipelines"]["cluster"]["validation"]["random"]["rrse"]
        + s[1]["pipelines"]["cluster"]["validation"]["random"]["rrse"]
    ) / 2
    expected = {x["run_id"] for x in s if x["pipelines"]["cluster"]["validation"]["random"]["rrse"] < cut}
    rc, out, err = runs(
        world,
        "list",
        "--where",
        "data=mr_damper",
        "--where",
        f"cluster.random.rrse<{cut!r}",
        "--where",
        "sweep=null",
        "--columns",
        "run_id",
        "--format",
        "json",
        capsys=capsys,
    )
    assert rc == 0, err
    assert {r["run_id"] for r in json.loads(out)} == expected and len(expected) == 1
    rc, out, _ = runs(
        world, "list", "--sort=-data.output_noise", "--columns", "data.output_noise", "--format", "csv", capsys=capsys
    )
    assert out.split() == ["data.output_noise", "0.1", "0.08", "0.05", "0.02"]


def test_compare_of_two_singles_gives_their_summaries_numbers(world, capsys):
    a, b = world["singles"]
    rc, out, err = runs(world, "compare", str(a), "2026-12-03/15-20-00-bbbb", "--format", "json", capsys=capsys)
    assert rc == 0, err
    doc = json.loads(out)
    assert doc["swept"] == ["data.output_noise"]  # the only config difference
    by = {(r["data.output_noise"], r["pipeline"], r["set"]): r for r in doc["rows"]}
    n = 0
    for d, noise in ((a, "0.05"), (b, "0.1")):
        for p, entry in _summary(d)["pipelines"].items():
            for s, v in entry["validation"].items():
                row = by[(noise, p, s)]
                assert (row["rrse_mean"], row["nrmse_mean"], row["one_step_rrse_mean"]) == (
                    v["rrse"],
                    v["nrmse"],
                    v["one_step_rrse"],
                )
                assert (row["runs"], row["failed"], row["rrse_std"]) == (1, 0, 0.0)
                n += 1
    assert n == len(doc["rows"]) == 2 * 2 * 4
    rc, md, _ = runs(world, "compare", str(a), str(b), capsys=capsys)  # sweep.md's table, same numbers
    v = _summary(b)["pipelines"]["cluster"]["validation"]["random"]["rrse"]
    assert f"| 0.1 | cluster | {v:.4f} ± 0.0000 |" in md and "# Comparison of 2 runs" in md


def test_compare_recording_has_the_sweep_views(world, tmp_path, capsys):
    from rerun.chunk import RrdReader

    a, b = world["singles"]
    rrd = tmp_path / "compare.rrd"
    rc, out, err = runs(world, "compare", str(a), str(b), "--recording", str(rrd), capsys=capsys)
    assert rc == 0, err and f"recording: {rrd}" in out
    entities = {c.entity_path for c in RrdReader(rrd).store().stream()}
    assert "/metrics/rrse/random/cluster/runs" in entities
    assert any(e.startswith("/runs/") and e.endswith("/error") for e in entities)


def test_rebuild_after_deleting_the_index_gives_the_same_rows(world, tmp_path, capsys):
    index = tmp_path / "outputs" / "runs.sqlite"  # a copy of the world, to delete and rebuild
    shutil.copytree(world["root"] / "outputs", tmp_path / "outputs", ignore=shutil.ignore_patterns("runs.sqlite*"))
    shutil.copytree(world["root"] / "multirun", tmp_path / "multirun")
    w = {"index": index}
    assert runs(w, "index", "--rebuild", capsys=capsys)[0] == 0
    rc, before, _ = runs(
        w,
        "list",
        "--format",
        "json",
        "--columns",
        "ref,time,status,run_id,data,commit,cluster.random.rrse",
        capsys=capsys,
    )
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(f"{index}{suffix}"):
            os.remove(f"{index}{suffix}")
    rc, out, err = runs(w, "index", "--rebuild", capsys=capsys)
    assert rc == 0 and "4 runs" in out, err
    assert (
        runs(
            w,
            "list",
            "--format",
            "json",
            "--columns",
            "ref,time,status,run_id,data,commit,cluster.random.rrse",
            capsys=capsys,
        )[1]
        == before
    )
    assert len(json.loads(before)) == 4


@pytest.mark.parametrize(
    "args, named",
    [
        (["list", "--where", "nope=1"], "unknown key 'nope'"),
        (["list", "--where", "cluster.random.rrsee<0.05"], "unknown metric 'rrsee'"),
        (["list", "--where", "cluster.random.rrse"], "malformed filter 'cluster.random.rrse'"),
        (["list", "--columns", "ref,cluster.nowhere.rrse"], "unknown validation set 'nowhere'"),
        (["show", "0123456789"], "no run '0123456789'"),
        (["compare", "deadbeef", "feedface"], "no run 'deadbeef'"),
    ],
)
def test_bad_input_is_one_line_naming_it(world, capsys, args, named):
    rc, out, err = runs(world, *args, capsys=capsys)
    assert rc == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("error: ") and named in err


def test_a_corrupt_index_is_named_moved_aside_and_rebuilt(world, tmp_path, capsys):
    shutil.copytree(world["root"] / "outputs", tmp_path / "outputs", ignore=shutil.ignore_patterns("runs.sqlite*"))
    shutil.copytree(world["root"] / "multirun", tmp_path / "multirun")
    index = tmp_path / "outputs" / "runs.sqlite"
    index.write_text("SQLite format 3\0 but torn" * 100)
    rc, out, err = runs({"index": index}, "list", "--format", "json", capsys=capsys)
    assert rc == 0 and len(json.loads(out)) == 4  # rebuilt from outputs/ and multirun/
    assert err.count("\n") == 1 and str(index) in err and "corrupt" in err and "moved aside to" in err
    aside = [p for p in index.parent.iterdir() if p.name.startswith("runs.sqlite.corrupt-")]
    assert len(aside) == 1 and aside[0].read_text().startswith("SQLite format 3")


def test_an_index_that_cannot_be_written_is_reported_and_the_run_goes_on(tmp_path):
    blocked = tmp_path / "runs.sqlite"
    blocked.mkdir()  # a directory where the index file should be
    out = tmp_path / "run"
    p = _compare({**os.environ, "WORKBENCH_RUN_INDEX": str(blocked)}, "tracking=off", f"hydra.run.dir={out}")
    assert "run index not updated" in p.stdout + p.stderr and str(blocked) in p.stdout + p.stderr
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"


def test_prune_is_a_dry_run_first(world, tmp_path, capsys):
    env = {**os.environ, "WORKBENCH_RUN_INDEX": str(tmp_path / "runs.sqlite")}
    sweep = tmp_path / "bad"
    bad = sweep / "0"  # a sweep's job refused by a configuration error: a failed run, a row of its sweep
    _compare(env, "-m", "tracking=off", f"hydra.sweep.dir={sweep}", "data.output_noise=-1", rc=2)
    w = {"index": tmp_path / "runs.sqlite"}
    rc, out, _ = runs(w, "prune", "--failed", capsys=capsys)
    assert rc == 0 and "would remove" in out and "dry run: 1 run(s)" in out and (bad / "summary.json").exists()
    rc, out, _ = runs(w, "prune", "--failed", "--yes", capsys=capsys)
    assert rc == 0 and "removed 1 run(s)" in out and not bad.exists()
    assert json.loads(runs(w, "list", "--format", "json", capsys=capsys)[1]) == []


@pytest.mark.slow
@pytest.mark.launcher
def test_a_joblib_sweep_and_two_runs_at_once_all_reach_the_index(tmp_path, capsys):
    """The real thing: a joblib sweep (2 workers, 4 jobs) and two separate compare.py processes at the same
    time, one index: every job and run is a row, none failed on a locked database."""
    pytest.importorskip("hydra_plugins.hydra_joblib_launcher", reason="extra 'joblib' not installed")
    index = tmp_path / "outputs" / "runs.sqlite"
    env = {**os.environ, "WORKBENCH_RUN_INDEX": str(index)}
    common = [sys.executable, "experiments/compare.py"]
    tiny = ["experiment=tiny", "pipelines=[cluster]", "tracking=off"]
    sweep = [*common, "-m", *tiny, f"hydra.sweep.dir={tmp_path / 'multirun' / 's'}", "seed=0,1,2,3"]
    sweep += ["hydra/launcher=joblib", "hydra.launcher.n_jobs=2"]
    singles = [
        [*common, *tiny, f"hydra.run.dir={tmp_path / 'outputs' / f'single{k}'}", f"seed={10 + k}"] for k in range(2)
    ]
    procs = [
        subprocess.Popen(c, cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for c in (sweep, *singles)
    ]
    outs = [p.communicate(timeout=900)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0, 0], [o[-2000:] for o in outs]
    assert not any("run index not updated" in o or "locked" in o for o in outs)
    rc, out, _ = runs({"index": index}, "list", "--format", "json", "--columns", "seed,status,sweep", capsys=capsys)
    rows = json.loads(out)
    assert sorted(r["seed"] for r in rows) == [0, 1, 2, 3, 10, 11] and {r["status"] for r in rows} == {"ok"}
    assert sum(1 for r in rows if r["sweep"]) == 4
