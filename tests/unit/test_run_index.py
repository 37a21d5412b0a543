"""The run index (workbench.runs.index): concurrent writers, rebuild, corruption, filters."""

import json
import os
import sqlite3
import subprocess
import sys
import textwrap

import pytest

from workbench.runs.index import open_index, record_run
from workbench.runs.records import run_record
from workbench.runs.runquery import Keys, matches, parse_filter, select, sort_rows

from ..conftest import ROOT


def fake_run(directory, i, status="ok"):
    """A run directory with a small but complete summary: noise i/100, cluster RRSE i/1000 on two sets."""
    directory.mkdir(parents=True, exist_ok=True)
    summary = {
        "schema": "workbench.summary/1",
        "run_id": f"cfg{i:04d}-s0",
        "status": status,
        "error": None if status == "ok" else "data: output_noise must be >= 0",
        "config": {"seed": 0, "data": {"_target_": "workbench.data.MRDamperData", "output_noise": i / 100}},
        "data": {"fingerprint": f"fp{i}"},
        "pipelines": {
            "cluster": {
                "status": "ok",
                "error": None,
                "n_parameters": 5 + i % 3,
                "validation": {
                    "random": {"rrse": i / 1000, "diverged": False, "loop_area": {"F-x": 1.5}},
                    "sine_1hz": {"rrse": "inf", "diverged": True, "diverged_at": 17},
                },
            }
        },
        "environment": {"git_commit": "abc123+dirty"},
    }
    (directory / "summary.json").write_text(json.dumps(summary))
    return directory


def rows_without_index_time(path):
    con = sqlite3.connect(path)
    try:
        runs = sorted(con.execute("SELECT * FROM runs").fetchall())
        cols = [d[0] for d in con.execute("SELECT * FROM runs").description]
        k = cols.index("indexed_at")
        runs = [r[:k] + r[k + 1 :] for r in runs]
        metrics = sorted(con.execute("SELECT * FROM metrics").fetchall())
        pipes = sorted(con.execute("SELECT * FROM pipelines").fetchall())
    finally:
        con.close()
    return runs, metrics, pipes


def test_record_reads_every_metric_and_the_commit(tmp_path):
    rec = run_record(fake_run(tmp_path / "outputs" / "2026-12-01" / "10-00-00-aa", 7))
    assert rec.time == "2026-12-01 10:00:00"  # Hydra's DATE/TIME layout
    assert (rec.git_commit, rec.dirty, rec.data) == ("abc123", True, "MRDamperData")
    m = {(p, s, k): v for p, s, k, v in rec.metrics}
    assert m[("cluster", "random", "rrse")] == 0.007
    assert m[("cluster", "random", "loop_area.F-x")] == 1.5
    assert m[("cluster", "sine_1hz", "rrse")] == float("inf") and m[("cluster", "sine_1hz", "diverged")] == 1.0
    assert m[("cluster", "", "n_parameters")] == 6.0


_WRITER = textwrap.dedent(
    """
    import sys
    from workbench.runs.index import record_run
    index, dirs = sys.argv[1], sys.argv[2:]
    errors = [e for d in dirs if (e := record_run(d, index))]
    print("\\n".join(errors))
    sys.exit(1 if errors else 0)
    """
)


def _joblib_job(index, dirs):
    from workbench.runs.index import record_run

    return [e for d in dirs if (e := record_run(d, index))]


def test_eight_concurrent_jobs_and_two_processes_lose_no_row(tmp_path):
    """joblib (2 workers x 4 jobs) and two separate processes record 12 runs each at the same time."""
    joblib = pytest.importorskip("joblib", reason="extra 'joblib' not installed")
    index = str(tmp_path / "outputs" / "runs.sqlite")
    dirs = [str(fake_run(tmp_path / "outputs" / f"run{i:03d}", i)) for i in range(8 * 12 + 2 * 12)]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _WRITER, index, *dirs[96 + 12 * k : 108 + 12 * k]],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for k in range(2)
    ]
    chunks = [dirs[12 * j : 12 * (j + 1)] for j in range(8)]
    errors = joblib.Parallel(n_jobs=2, backend="loky")(joblib.delayed(_joblib_job)(index, c) for c in chunks)
    outs = [p.communicate(timeout=300)[0] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], outs
    assert all(not e for e in errors), errors
    assert not any("locked" in o for o in outs)
    with open_index(index) as idx:
        rows = idx.rows()
    assert len(rows) == len(dirs)
    assert sorted(r["path"] for r in rows) == sorted(str(os.path.realpath(d)) for d in dirs)
    assert all(len(r["metrics"]) == 7 for r in rows)  # every metric row of every run (1 + 3 + 3)
    con = sqlite3.connect(index)
    assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
    con.close()


def test_rebuild_after_deleting_the_index_gives_the_same_rows(tmp_path):
    out = tmp_path / "outputs"
    index = out / "runs.sqlite"
    for i in range(3):
        assert record_run(fake_run(out / f"2026-12-0{i + 1}" / "09-00-00-x", i), str(index)) is None
    sweep = tmp_path / "multirun" / "2026-12-05" / "08-00-00-y"
    (sweep).mkdir(parents=True)
    (sweep / "multirun.yaml").write_text("hydra: {}\n")
    for j in range(2):
        assert record_run(fake_run(sweep / str(j), 10 + j, "ok" if j else "failed"), str(index)) is None
    before = rows_without_index_time(index)
    assert len(before[0]) == 5
    for suffix in ("", "-wal", "-shm"):
        if os.path.exists(f"{index}{suffix}"):
            os.remove(f"{index}{suffix}")
    with open_index(index) as idx:  # default roots: outputs/ and the multirun/ beside it
        n, skipped = idx.rebuild()
    assert (n, skipped) == (5, [])
    assert rows_without_index_time(index) == before
    with open_index(index) as idx:
        jobs = sorted((r["sweep"], r["job"], r["status"]) for r in idx.rows() if r["sweep"])
    assert jobs == [(str(sweep.resolve()), "0", "failed"), (str(sweep.resolve()), "1", "ok")]


def test_a_corrupt_index_is_moved_aside_and_rebuilt(tmp_path):
    out = tmp_path / "outputs"
    index = out / "runs.sqlite"
    for i in range(2):
        record_run(fake_run(out / f"r{i}", i), str(index))
    for suffix in ("-wal", "-shm"):
        if os.path.exists(f"{index}{suffix}"):
            os.remove(f"{index}{suffix}")
    index.write_bytes(b"this is not an SQLite database, but it has the right name" * 50)
    with open_index(index) as idx:
        assert idx.recovery is not None and "not a database" in idx.recovery.reason
        assert idx.recovery.rebuilt == 2 and len(idx.rows()) == 2
        aside = idx.recovery.moved_to
    assert aside.read_bytes().startswith(b"this is not an SQLite")  # kept for inspection, never reused
    assert str(index) in idx.recovery.message(index) and str(aside) in idx.recovery.message(index)
    with open_index(index) as idx:  # the rebuilt index is sound: no second recovery
        assert idx.recovery is None


def test_a_table_of_another_program_is_not_reused(tmp_path):
    index = tmp_path / "runs.sqlite"
    con = sqlite3.connect(index)
    con.execute("CREATE TABLE something (x)")
    con.commit()
    con.close()
    with open_index(index, roots=[]) as idx:
        assert "not a run index" in idx.recovery.reason


def test_an_index_that_cannot_be_written_never_fails_the_run(tmp_path):
    run = fake_run(tmp_path / "run", 1)
    blocked = tmp_path / "a-directory"
    blocked.mkdir()
    why = record_run(run, str(blocked))
    assert why is not None and str(blocked) in why and "the run's files are complete" in why
    assert record_run(run, "off") is None  # off: nothing to write, nothing to report


def _rows(tmp_path, n=4):
    index = tmp_path / "runs.sqlite"
    for i in range(n):
        record_run(fake_run(tmp_path / f"r{i}", i), str(index))
    with open_index(index) as idx:
        return idx.rows()


def test_filters_on_config_values_and_metrics(tmp_path):
    rows = _rows(tmp_path)
    keys = Keys(rows)
    assert {r["run_id"] for r in select(rows, ["data.output_noise>=0.02"], keys)} == {"cfg0002-s0", "cfg0003-s0"}
    assert {r["run_id"] for r in select(rows, ["cluster.random.rrse<0.0015"], keys)} == {"cfg0000-s0", "cfg0001-s0"}
    assert len(select(rows, ["cluster.sine_1hz.diverged=1", "commit=abc*", "dirty=true"], keys)) == 4
    assert [r["run_id"] for r in select(rows, ["cluster.n_parameters=7", "status=ok"], keys)] == ["cfg0002-s0"]
    ordered = sort_rows(rows, ["-cluster.random.rrse"], keys)
    assert [r["run_id"] for r in ordered] == ["cfg0003-s0", "cfg0002-s0", "cfg0001-s0", "cfg0000-s0"]


@pytest.mark.parametrize(
    "bad, named",
    [
        ("cluster.random.rrsee<0.05", "'rrsee'"),
        ("cluster.randm.rrse<0.05", "'randm'"),
        ("nope=1", "'nope'"),
        ("cluster.random.rrse", "malformed filter 'cluster.random.rrse'"),
        ("cluster.random.rrse<small", "needs a number, got 'small'"),
        ("cluster.random=1", "names a validation set"),
    ],
)
def test_bad_filters_are_named(tmp_path, bad, named):
    rows = _rows(tmp_path, 1)
    with pytest.raises(ValueError) as err:
        select(rows, [bad])
    assert named in str(err.value)


def test_equality_is_numeric_for_numbers_and_textual_otherwise():
    assert matches(0.05, parse_filter("x=0.050"))
    assert not matches(0.05, parse_filter("x!=5e-2"))
    assert matches(["classical", "cluster"], parse_filter("x=[classical,cluster]"))
    assert matches("csv_damper", parse_filter("x=csv_*"))
    assert not matches(None, parse_filter("x!=3"))  # a run without the value matches no filter on it


def test_prune_old_and_missing_runs_dry_run_first(tmp_path, capsys):
    import shutil
    import time

    from workbench.app.runs import main

    out = tmp_path / "outputs"
    index = str(out / "runs.sqlite")
    old = fake_run(out / "2020-01-01" / "00-00-00-old", 1)
    new = fake_run(out / time.strftime("%Y-%m-%d") / "00-00-00-new", 2)
    gone = fake_run(out / time.strftime("%Y-%m-%d") / "00-00-01-gone", 3)
    for d in (old, new, gone):
        assert record_run(d, index) is None
    shutil.rmtree(gone)  # deleted by hand: its row stays until pruned
    assert main(["--index", index, "prune", "--older-than", "30"]) == 0
    out_text = capsys.readouterr().out
    assert "would remove" in out_text and "2020-01-01" in out_text and "dry run: 1 run(s)" in out_text and old.exists()
    assert main(["--index", index, "prune", "--older-than", "30", "--missing", "--yes"]) == 0
    assert "removed 2 run(s)" in capsys.readouterr().out and not old.exists() and new.exists()
    with open_index(index) as idx:
        assert [r["path"] for r in idx.rows()] == [str(new.resolve())]
    assert main(["--index", index, "prune"]) == 2
    assert "choose what to prune" in capsys.readouterr().err
