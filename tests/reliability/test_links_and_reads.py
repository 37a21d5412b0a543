"""Reliability 4, classes 3 and 5: nothing is written through a link or over a user's file, and no read
hangs or runs without bound.

Every hostile file is planted in ``tmp_path``; each test checks the user's file is untouched (bytes equal),
the message names the file, and user mistakes exit 2. Readers that could hang (a FIFO) or read forever
(a link to ``/dev/zero``) run in a subprocess with a timeout and a 3 GiB address-space limit, so that a
regression fails the test instead of blocking the suite or filling the machine's memory.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from workbench.app import claims
from workbench.app.outputs import OutputExistsError, prepare_output_dir
from workbench.core.io import atomic_write, with_checksum
from workbench.narx import PolynomialNARX
from workbench.pipelines.io import load_model, save_model
from workbench.pipelines.polynomial import PolynomialFitted
from workbench.tracking import TrackingOptions

from ..conftest import ROOT
from ._helpers import no_hang

NOTES = b"the user's notes: never to be overwritten\n"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "RERUN_ANALYTICS": "0", "HYDRA_FULL_ERROR": "0"}


def _guarded(code: str, cwd: Path, timeout: float = 60) -> subprocess.CompletedProcess:
    """``code`` in a fresh interpreter with at most 3 GiB of address space and ``timeout`` seconds."""
    prelude = "import resource\nresource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))\n"
    return subprocess.run(
        [sys.executable, "-c", prelude + textwrap.dedent(code)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
        cwd=cwd,
    )


def _script(name: str, *args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(ROOT / "experiments" / name), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=ENV,
        cwd=cwd,
    )


def _notes(tmp_path: Path, name: str = "notes.txt") -> Path:
    p = tmp_path / name
    p.write_bytes(NOTES)
    return p


def _summary(run_id: str, **extra) -> str:
    doc = {"schema": "workbench.summary/1", "run_id": run_id, "status": "ok", "config": {"seed": 0}, "pipelines": {}}
    return json.dumps({**doc, **extra})


# -- class 3: the lock file -------------------------------------------------------------------------------


@pytest.mark.parametrize("plant", ["symlink", "dangling", "hardlink", "user_file", "fifo", "directory"])
def test_the_lock_file_is_never_followed_emptied_or_shared(tmp_path, plant):
    out = tmp_path / "run"
    out.mkdir()
    notes = _notes(tmp_path)
    lock = out / claims.LOCK
    if plant == "symlink":
        lock.symlink_to(notes)
    elif plant == "dangling":
        lock.symlink_to(tmp_path / "created-through-the-link")
    elif plant == "hardlink":
        os.link(notes, lock)
    elif plant == "user_file":
        lock.write_bytes(NOTES)
    elif plant == "fifo":
        os.mkfifo(lock)
    else:
        lock.mkdir()
    with no_hang(10), pytest.raises(claims.OutputExistsError, match=claims.LOCK):
        claims.claim_directory(out)
    assert notes.read_bytes() == NOTES
    assert not (tmp_path / "created-through-the-link").exists()
    assert not claims.holds(out)


def test_a_lock_file_holding_a_pid_is_reused(tmp_path):
    out = tmp_path / "run"
    out.mkdir()
    (out / claims.LOCK).write_text("12345")
    assert claims.claim_directory(out)
    claims.release_directory(out)


@pytest.mark.parametrize("plant", ["lock", "hydra_dir", "log"])
def test_a_run_never_writes_through_a_link_in_its_directory(tmp_path, plant):
    out = tmp_path / "run"
    out.mkdir()
    notes = _notes(tmp_path)
    user_dir = tmp_path / "my_project"
    user_dir.mkdir()
    (user_dir / "config.yaml").write_bytes(NOTES)
    if plant == "lock":
        (out / claims.LOCK).symlink_to(notes)
    elif plant == "hydra_dir":
        (out / ".hydra").symlink_to(user_dir, target_is_directory=True)
    else:
        (out / "compare.log").symlink_to(notes)
    r = _script("compare.py", "experiment=tiny", "tracking=off", "pipelines=[classical]", f"hydra.run.dir={out}",
                cwd=tmp_path)  # fmt: skip
    assert r.returncode == 2, r.stderr[-2000:]
    assert notes.read_bytes() == NOTES and (user_dir / "config.yaml").read_bytes() == NOTES
    assert sorted(p.name for p in user_dir.iterdir()) == ["config.yaml"]
    assert {"symlink", str(out)} <= set(r.stderr.split()) or "symbolic link" in r.stderr
    assert not (out / "summary.json").exists()


@pytest.mark.parametrize("entry", ["summary.md", "partial", "models/cluster.json", "failed"])
def test_overwrite_true_refuses_links_among_the_run_outputs(tmp_path, entry):
    out = tmp_path / "run"
    (out / "models").mkdir(parents=True)
    notes = _notes(tmp_path)
    user_dir = tmp_path / "mine"
    user_dir.mkdir()
    (out / entry).symlink_to(user_dir if entry in ("partial", "failed") else notes)
    with pytest.raises(OutputExistsError, match=Path(entry).name):
        prepare_output_dir(out, TrackingOptions(enabled=False), overwrite=True)
    claims.release_directory(out)
    assert notes.read_bytes() == NOTES and not any(user_dir.iterdir())


# -- class 3: sweeps, the index, recordings, figures, CSV ----------------------------------------------


def test_a_sweep_never_writes_through_a_multirun_yaml_link(tmp_path):
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    notes = _notes(tmp_path)
    (sweep / "multirun.yaml").symlink_to(notes)
    r = _script("compare.py", "-m", "experiment=tiny", "tracking=off", "pipelines=[classical]", "seed=0,1",
                f"hydra.sweep.dir={sweep}", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 2, r.stderr[-2000:]
    assert "multirun.yaml" in r.stderr and "symbolic link" in r.stderr
    assert notes.read_bytes() == NOTES
    assert not (sweep / "0").exists()


def test_aggregate_refuses_a_linked_output_by_name(tmp_path):
    sweep = tmp_path / "sweep"
    (sweep / "0").mkdir(parents=True)
    (sweep / "0" / "summary.json").write_text(_summary("a"))
    notes = _notes(tmp_path)
    (sweep / "sweep.csv").symlink_to(notes)
    r = _script("aggregate.py", str(sweep), "--no-recording", cwd=tmp_path)
    assert r.returncode == 2 and "sweep.csv" in r.stderr and "symbolic link" in r.stderr, r.stderr[-2000:]
    assert (sweep / "sweep.csv").is_symlink() and notes.read_bytes() == NOTES


@pytest.fixture()
def two_indexed_runs(tmp_path):
    for name in ("a", "b"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "summary.json").write_text(_summary(name))
    r = _script("runs.py", "--index", "runs.sqlite", "index", "--rebuild", "--root", ".", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    return tmp_path


@pytest.mark.parametrize("target", ["notes.txt", "runs.sqlite"])
def test_runs_compare_recording_never_replaces_a_file_that_is_not_a_recording(two_indexed_runs, target):
    tmp = two_indexed_runs
    if target == "notes.txt":
        _notes(tmp)
    before = (tmp / target).read_bytes()
    r = _script("runs.py", "--index", "runs.sqlite", "compare", "a", "b", "--recording", target, cwd=tmp)
    assert r.returncode == 2 and target in r.stderr and "not a workbench rerun recording" in r.stderr, r.stderr
    assert (tmp / target).read_bytes() == before
    r = _script("runs.py", "--index", "runs.sqlite", "compare", "a", "b", "--recording", "cmp.rrd", cwd=tmp)
    assert r.returncode == 0 and (tmp / "cmp.rrd").read_bytes()[:3] == b"RRF", r.stderr
    r = _script("runs.py", "--index", "runs.sqlite", "compare", "a", "b", "--recording", "cmp.rrd", cwd=tmp)
    assert r.returncode == 0, r.stderr  # a recording is replaced by a recording


@pytest.mark.parametrize("suffix", ["", "-wal", ".lock"])
def test_the_run_index_is_never_opened_through_a_link(tmp_path, suffix):
    theirs = tmp_path / "their.sqlite"
    theirs.write_bytes(b"")  # an empty file: SQLite would make it a database
    (tmp_path / f"runs.sqlite{suffix}").symlink_to(theirs)
    r = _script("runs.py", "--index", "runs.sqlite", "list", cwd=tmp_path)
    assert r.returncode == 2 and f"runs.sqlite{suffix}" in r.stderr and "symbolic link" in r.stderr, r.stderr
    assert theirs.read_bytes() == b""


def test_atomic_write_refuses_a_link_or_a_fifo_by_name(tmp_path):
    notes = _notes(tmp_path)
    (tmp_path / "summary.md").symlink_to(notes)
    os.mkfifo(tmp_path / "fifo")
    for name in ("summary.md", "fifo"):
        with no_hang(10), pytest.raises(ValueError, match=name):
            atomic_write(tmp_path / name, "new")
    assert notes.read_bytes() == NOTES and (tmp_path / "summary.md").is_symlink()


def test_a_figure_never_replaces_a_users_file_of_another_kind(tmp_path):
    pytest.importorskip("matplotlib")
    from workbench.figures.style import new_figure, save

    notes = _notes(tmp_path, "outputs.pdf")
    fig, _ = new_figure(1, 1)
    with pytest.raises(ValueError, match="outputs.pdf"):
        save(fig, tmp_path, "outputs", ("pdf",))
    assert notes.read_bytes() == NOTES
    (tmp_path / "linked.png").symlink_to(_notes(tmp_path))
    with pytest.raises(ValueError, match="linked.png"):
        save(fig, tmp_path, "linked", ("png",))
    assert save(fig, tmp_path, "fresh", ("png",)) == [tmp_path / "fresh.png"]
    assert save(fig, tmp_path, "fresh", ("png",)) == [tmp_path / "fresh.png"]  # its own figure: replaced


def test_save_csv_never_writes_through_a_link(tmp_path):
    from workbench.data import save_csv

    notes = _notes(tmp_path)
    (tmp_path / "rec.csv").symlink_to(notes)
    with pytest.raises(ValueError, match="rec.csv"):
        save_csv(tmp_path / "rec.csv", {"t": [0.0, 1.0]})
    assert notes.read_bytes() == NOTES


# -- class 5: no hang, no unbounded read -------------------------------------------------------------------


def _plant_reader_trap(p: Path, kind: str) -> None:
    if kind == "fifo":
        os.mkfifo(p)
    else:
        p.symlink_to("/dev/zero")


@pytest.mark.parametrize("kind", ["fifo", "devzero"])
def test_aggregate_never_blocks_on_a_jobs_summary_or_hydra_record(tmp_path, kind):
    sweep = tmp_path / "sweep"
    for job in ("0", "1", "2"):
        (sweep / job / ".hydra").mkdir(parents=True)
    (sweep / "0" / "summary.json").write_text(_summary("a"))
    _plant_reader_trap(sweep / "1" / "summary.json", kind)
    (sweep / "2" / "summary.json").write_text(_summary("c"))
    _plant_reader_trap(sweep / "2" / ".hydra" / "overrides.yaml", kind)
    _plant_reader_trap(sweep / "multirun.yaml", kind)
    r = _guarded(
        f"""
        from workbench.app.main import aggregate_main
        raise SystemExit(aggregate_main([{str(sweep)!r}, "--no-recording"]))
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    md = (sweep / "sweep.md").read_text()
    assert ("FIFO" if kind == "fifo" else "a device") in md and "3 jobs" in md


@pytest.mark.parametrize("kind", ["fifo", "devzero"])
def test_index_rebuild_skips_a_summary_that_would_never_end(tmp_path, kind):
    (tmp_path / "good").mkdir()
    (tmp_path / "good" / "summary.json").write_text(_summary("g"))
    (tmp_path / "trap").mkdir()
    _plant_reader_trap(tmp_path / "trap" / "summary.json", kind)
    r = _guarded(
        """
        from workbench.app.runs import main
        raise SystemExit(main(["--index", "runs.sqlite", "index", "--rebuild", "--root", "."]))
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert "1 runs" in r.stdout and "trap/summary.json" in r.stdout
    assert ("FIFO" if kind == "fifo" else "a device") in r.stdout


@pytest.mark.parametrize("entry", ["json-fifo", "npz-fifo", "npz-devzero"])
def test_a_data_cache_entry_that_would_block_is_regenerated(tmp_path, entry):
    r = _guarded(
        f"""
        import json
        import os
        from pathlib import Path
        from workbench.data import BoucWenData, Multisine, Sweep
        from workbench.data.cache import cached_build, recipe, recipe_key
        b = BoucWenData(multisine=Multisine(samples_per_period=512, n_periods=3), sweep=Sweep(rate=60.0), upsample=20)
        key = recipe_key(recipe(b, 0))
        p = Path("cache") / (key + {".json" if entry.startswith("json") else ".npz"!r})
        p.parent.mkdir()
        if p.suffix == ".npz":  # a record that matches the recipe: the archive itself is read
            rec = {{"recipe": json.loads(json.dumps(recipe(b, 0), default=str)), "sha256": "0", "fingerprint": "0"}}
            p.with_suffix(".json").write_text(json.dumps(rec))
        if {entry.endswith("fifo")!r}:
            os.mkfifo(p)
        else:
            p.symlink_to("/dev/zero")
        bundle, how = cached_build(b, 0, "cache")
        assert bundle.fingerprint == b.build(0).fingerprint
        print(how)
        """,
        tmp_path,
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.split()[-1] in ("regenerated", "stored")
    assert "regenerating" in r.stderr or "could not store" in r.stderr


def _model_file(tmp_path: Path, terms: list[str]) -> Path:
    m = PolynomialNARX("y", ["x1"], ["y(k-1)", "x1(k-1)"], [0.5, 0.1])
    path = save_model(PolynomialFitted("p", m, ("x1",), "y", ()), tmp_path / "p.json")
    doc = json.loads(path.read_text())
    doc["model"]["terms"] = terms
    path.write_text(json.dumps(with_checksum(doc)))
    return path


@pytest.mark.parametrize("term", ["y(k-20000)", "x1(k-1000000000)", "y(k-1)*x1(k-1001)"])
def test_a_model_file_with_a_lag_beyond_the_bound_is_refused(tmp_path, term):
    from workbench.core.validation import MAX_MODEL_LAG

    path = _model_file(tmp_path, ["y(k-1)", term])
    with no_hang(20), pytest.raises(ValueError) as err:
        load_model(path)
    msg = str(err.value)
    assert str(path) in msg and term in msg and str(MAX_MODEL_LAG) in msg


def test_a_model_file_at_the_lag_bound_loads(tmp_path):
    path = _model_file(tmp_path, ["y(k-1)", "x1(k-1000)"])
    assert load_model(path).max_lag == 1000


def test_an_rbf_model_file_with_a_huge_lag_is_refused(tmp_path):
    from workbench.rbf.fitted import _names_and_lags

    for ylag, xlag in ((20000, 2), (2, [3, 1_000_000_000])):
        with pytest.raises(ValueError, match="MAX_MODEL_LAG"):
            _names_and_lags({"input_names": ["a", "b"], "ylag": ylag, "xlag": xlag})
