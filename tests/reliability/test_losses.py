"""Nothing lost on a failed write or a re-run (issue 32, class 4): a file-size limit (``EFBIG``) is handled
like a full disk, ``partial/`` stays a set, the rescue never raises and one message names every place; a
superseded sweep keeps its own ``multirun.yaml`` and id; a live sweep's directory is refused; a killed
sweep counts the jobs Hydra's sweeper expands (``range()``, ``choice()``)."""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from omegaconf import OmegaConf

from workbench.app import callbacks
from workbench.app.main import run
from workbench.app.outputs import load_run
from workbench.app.sweep_outputs import BASIC_SWEEPER, sweep_table, write_sweep_outputs
from workbench.core.io import atomic_write
from workbench.runs.sweep import JOBS_FILE, SWEEP_ID

from ..conftest import ROOT

FAST = ["experiment=tiny", "tracking=off", "pipelines=[cluster,rbf]"]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


@contextlib.contextmanager
def file_size_limit(limit: int):
    """This process may write files of at most ``limit`` bytes (the soft ``RLIMIT_FSIZE``; Python ignores
    SIGXFSZ, so a larger write raises ``EFBIG``), restored after the block."""
    soft, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (limit, hard))
    try:
        yield
    finally:
        resource.setrlimit(resource.RLIMIT_FSIZE, (soft, hard))


def _rescues(message: str) -> list[Path]:
    """The rescue directories a message names."""
    return sorted({Path(m) for m in re.findall(r"/[^\s'()]*workbench-rescue-[A-Za-z0-9_]+", message)})


# -- a failed write ------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def good_run(compose_cfg, tmp_path_factory):
    """A complete set (and numba's cache written: compiling under a file-size limit is slow, not wrong)."""
    out = tmp_path_factory.mktemp("good") / "run"
    run(compose_cfg(FAST), output_dir=out)
    return out


def test_efbig_names_the_file_its_size_and_the_limit(tmp_path):
    with file_size_limit(1000), pytest.raises(OSError) as info:
        atomic_write(tmp_path / "summary.json", "x" * 5000)
    assert info.value.errno == errno.EFBIG and info.value.filename == str(tmp_path / "summary.json")
    assert "5000 bytes, above this process's file-size limit of 1000 bytes (ulimit -f)" in str(info.value)
    assert list(tmp_path.iterdir()) == []  # no temporary file left


def test_a_file_size_limit_leaves_partial_a_set_and_one_message_names_every_place(compose_cfg, good_run, tmp_path):
    """The first pipeline's partial set fits under the limit, nothing later does: the run returns (exit 1),
    ``partial/`` holds exactly the models its summary lists, and the message names the rescue directory
    and what it holds."""
    out = tmp_path / "run"
    with file_size_limit(48_000):  # cluster's partial summary is ~40 kB, cluster's and rbf's ~57 kB
        rep = run(compose_cfg(FAST), output_dir=out)
    msg = rep.summary["output_error"]
    assert rep.failed and rep.output_dir is None and not (out / "summary.json").exists()
    assert f"could not write the outputs to {out}" in msg and "File too large" in msg and "ulimit -f" in msg
    partial = load_run(out / "partial")  # a set: no stale model ("stale model" before)
    assert sorted(partial.models) == sorted(partial.summary["model_checksums"]) == ["cluster"]
    # the summary.md of the failed write (describing rbf's results) is not left beside cluster's summary.json
    md = out / "partial" / "summary.md"
    assert not md.exists() or "rbf" not in md.read_text()
    assert f"{out / 'partial'} holds the pipelines finished while fitting (models: cluster)" in msg
    (rescue,) = _rescues(msg)
    held = sorted(str(p.relative_to(rescue)) for p in rescue.rglob("*") if p.is_file())
    assert held and f"{rescue} holds what could be written ({', '.join(held)}; no summary.json)" in msg
    shutil.rmtree(rescue)


def test_a_rerun_that_cannot_write_keeps_the_earlier_set(compose_cfg, good_run, tmp_path):
    out = shutil.copytree(good_run, tmp_path / "run")
    before = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".workbench.lock"}
    with file_size_limit(4_000):
        rep = run(compose_cfg([*FAST, "overwrite=true", "seed=1"]), output_dir=out)
    after = {p.relative_to(out): p.read_bytes() for p in out.rglob("*") if p.is_file() and p.name != ".workbench.lock"}
    assert after == before, "the earlier complete set changed"
    assert rep.failed and f"{out} still holds the earlier run's set (status ok)" in rep.summary["output_error"]
    for rescue in _rescues(rep.summary["output_error"]):
        shutil.rmtree(rescue, ignore_errors=True)


def test_a_numba_cache_that_cannot_be_written_does_not_fail_the_compiled_code(tmp_path):
    """numba writes its cache while compiling; under a file-size limit that write raised out of the import
    of the compiled free run, and every pipeline failed with "File too large"."""
    code = (
        "import resource, numpy as np\n"
        "resource.setrlimit(resource.RLIMIT_FSIZE, (4096, resource.getrlimit(resource.RLIMIT_FSIZE)[1]))\n"
        "from workbench.narx import _compiled\n"
        "print('compiled', sorted(n for n in vars(_compiled) if not n.startswith('_') and "
        "hasattr(getattr(_compiled, n), 'signatures'))[:1])\n"
    )
    env = {**ENV, "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0 and "compiled" in p.stdout, p.stderr[-2000:]
    assert "numba could not write its cache" in p.stderr


@pytest.mark.slow
def test_the_command_line_under_ulimit_f_exits_1_with_one_message(tmp_path):
    out = tmp_path / "run"

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (50 * 1024, 50 * 1024))

    cmd = [sys.executable, "experiments/compare.py", "experiment=tiny", "pipelines=[cluster,sem]", f"output_dir={out}"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=ENV, timeout=600, preexec_fn=limit)
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert p.returncode == 1 and len(errors) == 1 and "Traceback" not in p.stderr, p.stderr[-3000:]
    assert "outputs: none written (see the error below)" in p.stdout or "could not write" not in errors[0]
    if "nor to a rescue directory" in errors[0]:  # the summary is above the limit: no complete set anywhere
        partial = load_run(out / "partial")
        assert sorted(partial.models) == sorted(partial.summary["model_checksums"])
        assert not (out / "summary.json").exists()
    else:  # the recording is the only file above the limit: the set is whole, the recording's error named
        assert load_run(out).summary["status"] == "ok"
    for rescue in _rescues(errors[0]):
        shutil.rmtree(rescue, ignore_errors=True)


# -- re-runs and concurrent sweeps -------------------------------------------------------------------------


def _old_sweep(root: Path) -> dict[str, bytes]:
    (root / "0").mkdir(parents=True)
    (root / "0" / "summary.json").write_text('{"schema": "workbench.summary/1", "status": "ok"}')
    (root / "multirun.yaml").write_text("hydra:\n  overrides:\n    task:\n    - seed=0\n")
    (root / SWEEP_ID).write_text("0123456789abcdef")
    (root / "sweep.md").write_text("# Sweep\n")
    return {n: (root / n).read_bytes() for n in ("multirun.yaml", SWEEP_ID, "sweep.md")}


def test_a_superseded_sweep_keeps_its_multirun_yaml_and_id(tmp_path):
    root = tmp_path / "sweep"
    old = _old_sweep(root)
    dest = callbacks.supersede(root)
    assert {n: (dest / n).read_bytes() for n in old} == old and (dest / "0" / "summary.json").is_file()
    assert not (root / "multirun.yaml").exists() and not (root / SWEEP_ID).exists()


def test_two_supersedes_in_one_second_keep_two_sweeps(tmp_path, monkeypatch):
    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "20261224-220000")
    root = tmp_path / "sweep"
    first = callbacks.supersede(root) if _old_sweep(root) else None
    (root / SWEEP_ID).write_text("fedcba9876543210")
    (root / "0").mkdir()
    second = callbacks.supersede(root)
    assert first != second and (first / SWEEP_ID).read_text() == "0123456789abcdef"
    assert (second / SWEEP_ID).read_text() == "fedcba9876543210" and not (first / "0" / "0").exists()


def _sweep_config(root: Path, *task: str):
    return OmegaConf.create(
        {
            "hydra": {
                "sweep": {"dir": str(root)},
                "overrides": {"task": list(task)},
                "sweeper": {"_target_": BASIC_SWEEPER},
            },
            "tracking": {"enabled": False},
        }
    )


def test_a_sweep_into_a_live_sweeps_directory_is_refused_before_it_touches_anything(tmp_path):
    root = tmp_path / "sweep"
    old = _old_sweep(root)
    fd = os.open(root / ".workbench.lock", os.O_RDWR | os.O_CREAT)  # the live sweep's claim
    fcntl.flock(fd, fcntl.LOCK_EX)
    try:
        with pytest.raises(callbacks.SweepRefused, match=rf"hydra.sweep.dir={root} is in use by another sweep"):
            callbacks.SweepCallback(aggregate=False).on_multirun_start(_sweep_config(root, "seed=0,1"))
    finally:
        os.close(fd)
    assert {n: (root / n).read_bytes() for n in old} == old and (root / "0" / "summary.json").is_file()
    assert not (root / "superseded").exists() and not (root / JOBS_FILE).exists()


def _jobs(root: Path, n: int, key: str, values: list[str]) -> None:
    for i in range(n):
        (root / str(i) / ".hydra").mkdir(parents=True)
        (root / str(i) / ".hydra" / "overrides.yaml").write_text(f"- tracking=off\n- {key}={values[i]}\n")
        summary = {"schema": "workbench.summary/1", "status": "ok", "run_id": f"r{i}", "pipelines": {}}
        (root / str(i) / "summary.json").write_text(json.dumps(summary))


@pytest.mark.parametrize(
    "override, values",
    [
        ("seed=range(0,16)", [str(i) for i in range(16)]),
        ("seed=choice(3,5,7,11)", ["3", "5", "7", "11"]),
        ("data.output_noise=range(0,0.5,0.05)", None),
    ],
)
def test_a_killed_sweep_counts_the_jobs_hydra_expands(tmp_path, override, values):
    """The sweep was killed after its first jobs: the missing ones are counted and named with their settings,
    from Hydra's own expansion of multirun.yaml's overrides (a sweep of an earlier version) and of the
    sweep's record (this version's)."""
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    key = override.split("=")[0]
    expanded = BasicSweeper.split_arguments(OverridesParser.create().parse_overrides(["tracking=off", override]), None)
    values = values or [job[-1].split("=", 1)[1] for job in expanded[0]]
    n, done = len(values), len(values) // 2 + 1
    for recorded in (False, True):
        root = tmp_path / f"sweep-{recorded}"
        root.mkdir()
        (root / "multirun.yaml").write_text(
            f"hydra:\n  sweeper:\n    _target_: {BASIC_SWEEPER}\n  overrides:\n    task:\n    - tracking=off\n    - {override}\n"
        )
        if recorded:
            (root / "multirun.yaml").write_text("hydra: {}\n")  # the record alone tells the jobs
            callbacks.record_planned_jobs(root, _sweep_config(root, "tracking=off", override))
        _jobs(root, done, key, values)
        rows = sweep_table(root).rows
        assert [(r.job, r.status) for r in rows] == [(str(i), "ok" if i < done else "missing") for i in range(n)]
        assert [r.overrides.get(key) for r in rows] == values
        md = Path(write_sweep_outputs(root, recording=False)["sweep.md"]).read_text()
        assert f"{n} jobs; swept: " in md and f"; {n - done} job(s) failed or missing." in md


# -- the command line ----------------------------------------------------------------------------------------

TINY_SWEEP = ["experiment=tiny", "tracking=off", "pipelines=[cluster]"]


def _sweep_cmd(root: Path, *args: str) -> list[str]:
    return [sys.executable, "experiments/compare.py", "-m", *TINY_SWEEP, f"hydra.sweep.dir={root}", *args]


@pytest.mark.slow
def test_a_rerun_sweep_moves_the_old_multirun_yaml_and_id_with_its_jobs(tmp_path):
    root = tmp_path / "sweep"
    for seeds in ("0,1", "5"):
        p = subprocess.run(
            _sweep_cmd(root, f"seed={seeds}"), cwd=ROOT, capture_output=True, text=True, env=ENV, timeout=600
        )
        assert p.returncode == 0, p.stderr[-3000:]
        if seeds == "0,1":
            old = {n: (root / n).read_bytes() for n in ("multirun.yaml", SWEEP_ID, JOBS_FILE)}
    (dest,) = (root / "superseded").iterdir()
    assert {n: (dest / n).read_bytes() for n in old} == old and {"0", "1"} <= {q.name for q in dest.iterdir()}
    assert b"seed=0,1" in (dest / "multirun.yaml").read_bytes() and b"seed=5" in (root / "multirun.yaml").read_bytes()
    assert [(r.job, r.overrides["seed"]) for r in sweep_table(root).rows] == [("0", "5")]


@pytest.mark.slow
def test_two_sweeps_started_together_into_one_directory_one_is_refused(tmp_path):
    root = tmp_path / "sweep"
    first = subprocess.Popen(
        _sweep_cmd(root, "seed=0,1"), cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    time.sleep(0.3)
    second = subprocess.Popen(
        _sweep_cmd(root, "seed=5,6,7"), cwd=ROOT, env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    results = {s: (p.wait(600), p.stderr.read()) for s, p in (("0,1", first), ("5,6,7", second))}
    codes = sorted(c for c, _ in results.values())
    assert codes == [0, 2], {s: (c, e[-2000:]) for s, (c, e) in results.items()}
    won = next(s for s, (c, _) in results.items() if c == 0)
    lost_err = next(e for c, e in results.values() if c == 2)
    assert [ln for ln in lost_err.splitlines() if ln.startswith("error:")] == [
        next(
            ln
            for ln in lost_err.splitlines()
            if ln.startswith(f"error: hydra.sweep.dir={root} is in use by another sweep")
        )
    ]
    seeds = won.split(",")
    rows = sweep_table(root).rows
    assert [(r.status, r.overrides["seed"], r.summary["seed"]) for r in rows] == [("ok", s, int(s)) for s in seeds]
    assert f"{len(seeds)} jobs; swept: seed; 0 job(s) failed or missing." in (root / "sweep.md").read_text()
    assert not (root / "superseded").exists()


@pytest.mark.slow
def test_a_range_sweep_killed_early_counts_every_job_it_should_have(tmp_path):
    root = tmp_path / "sweep"
    p = subprocess.Popen(
        _sweep_cmd(root, "seed=range(0,16)"), cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL
    )
    try:
        deadline = time.monotonic() + 300
        while not (root / "1" / "summary.json").exists():
            assert p.poll() is None and time.monotonic() < deadline
            time.sleep(0.2)
    finally:
        p.kill()
        p.wait(30)
    files = write_sweep_outputs(root, recording=False)
    done = sum((root / str(i) / "summary.json").exists() for i in range(16))
    md = Path(files["sweep.md"]).read_text()
    assert f"16 jobs; swept: seed; {16 - done} job(s) failed or missing." in md
    assert "job 15 (experiment=tiny, tracking=off, pipelines=[cluster], seed=15): missing" in md


# -- a second round (docs/reliability.md, "Reliability 4: ... classes 1, 4, 6, 7, 8", the new cases) --------


@contextlib.contextmanager
def full_disk(where: Path):
    """A 64 kB tmpfs at ``where``, filled to the last byte (root only; skips where mounting is not allowed)."""
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=64k", "tmpfs", str(where)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({r.stderr.strip() or r.returncode})")
    try:
        with contextlib.suppress(OSError), open(where / "fill", "wb") as f:
            while True:
                f.write(b"\0" * 4096)
                f.flush()
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def test_a_disk_full_from_the_start_is_found_before_computing(compose_cfg, tmp_path):
    """An empty probe file could still be created on the full disk: the run went on to its lock file's pid
    and failed there with a bare "OSError: [Errno 28] No space left on device" (exit 1)."""
    from workbench.app.outputs import OutputLocationError

    with full_disk(tmp_path / "disk") as disk:
        msg = f"output directory: [Errno 28] {disk / 'run'}: cannot write here (No space left on device)"
        with pytest.raises(OutputLocationError, match=re.escape(msg)):  # a ConfigError: exit 2 on the command line
            run(compose_cfg(FAST), output_dir=disk / "run")


def test_a_lock_file_that_cannot_take_the_pid_is_named_and_not_held(tmp_path, monkeypatch):
    from workbench.app import claims

    def full(fd, data, offset):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(claims.os, "pwrite", full)
    with pytest.raises(OSError, match=r"\.workbench\.lock: cannot write this run's pid into the lock file"):
        claims.claim_directory(tmp_path / "run")
    assert not claims.holds(tmp_path / "run")


def test_a_file_size_limit_on_hydras_log_names_the_limit(tmp_path):
    """``ulimit -f 1``: Hydra's log is the first file above it; the line said only "[Errno 27] File too large"."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (1024, 1024))

    cmd = [sys.executable, "experiments/compare.py", *FAST, f"hydra.run.dir={tmp_path / 'run'}"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=ENV, timeout=300, preexec_fn=limit)
    errors = [ln for ln in p.stderr.splitlines() if ln.startswith("error:")]
    assert p.returncode == 2 and len(errors) == 1 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "File too large (this process may write files of at most 1024 bytes: ulimit -f)" in errors[0]


def test_a_file_that_cannot_be_created_is_named_not_its_temporary(tmp_path, monkeypatch):
    """A read-only sweep directory: ``aggregate.py`` said "Read-only file system: '.../.sweep.csv.7y9dopvu'"."""
    import tempfile

    def read_only(prefix, suffix, dir):
        raise OSError(errno.EROFS, "Read-only file system", os.path.join(dir, f"{prefix}x1y2z3{suffix}"))

    monkeypatch.setattr(tempfile, "mkstemp", read_only)
    with pytest.raises(OSError) as info:
        atomic_write(tmp_path / "sweep.csv", "a,b\n")
    assert str(info.value) == f"[Errno 30] Read-only file system: '{tmp_path / 'sweep.csv'}'"


def test_a_figure_that_fills_the_disk_is_named_and_leaves_no_temporary(tmp_path, monkeypatch):
    """``figures.py`` on a full disk said only "[Errno 28] No space left on device"."""
    pytest.importorskip("matplotlib")
    import matplotlib.figure

    from workbench.figures.style import save

    def full(self, fname, **kw):
        Path(fname).write_bytes(b"\x89PNG half")
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", full)
    with pytest.raises(OSError) as info:
        save(matplotlib.figure.Figure(), tmp_path, "free_run", ("png",))
    assert str(info.value) == f"[Errno 28] No space left on device: '{tmp_path / 'free_run.png'}'"
    assert list(tmp_path.iterdir()) == []


def test_the_run_index_under_a_file_size_limit_names_the_limit(tmp_path):
    """SQLite reports a write above ``ulimit -f`` as "disk I/O error" and nothing more."""

    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (8192, 8192))

    cmd = [sys.executable, "experiments/runs.py", "--index", str(tmp_path / "runs.sqlite"), "index", "--rebuild"]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=ENV, timeout=300, preexec_fn=limit)
    assert p.returncode == 2 and "Traceback" not in p.stderr, p.stderr[-2000:]
    assert "disk I/O error (this process may write files of at most 8192 bytes: ulimit -f)" in p.stderr


def test_the_terminated_line_names_the_signal_once(capsys):
    """'terminated (SIGTERM): during pipeline 'rbf' (SIGTERM); ...': the signal said twice."""
    import signal as signals

    from workbench.app import main as app_main
    from workbench.core import interrupts
    from workbench.core.interrupts import sigterm_as_interrupt

    with sigterm_as_interrupt():
        with pytest.raises(KeyboardInterrupt):
            os.kill(os.getpid(), signals.SIGTERM)
            time.sleep(5)
        status = app_main.ExitStatus()
        status.report(2)
        app_main._interrupted(KeyboardInterrupt("during pipeline 'rbf' (SIGTERM); finished results in /r"), status)
    err = capsys.readouterr().err.strip()
    assert err == "terminated (SIGTERM): during pipeline 'rbf'; finished results in /r"
    assert status.code == 143  # the interruption's code replaces what was reported before it
    interrupts._state["received"] = 0  # this process was not terminated: later tests see no signal
