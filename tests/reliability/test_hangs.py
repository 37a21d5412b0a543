"""No hang: a disk that fills while the outputs are written, inputs that block or never end (a FIFO,
``/dev/zero``), size-driving settings far too large. Each ends with a clear error, quickly, and loses
nothing already computed."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from workbench.app.main import run
from workbench.app.outputs import load_model
from workbench.core.io import read_json
from workbench.data import CSVData, CSVFile, MRDamperData, Simulation, read_csv
from workbench.runs import AnalysisSettings

from ..conftest import ROOT
from ._helpers import no_hang

REC = ["experiment=tiny", "tracking=rerun", "pipelines=[cluster]"]


# -- a full disk ---------------------------------------------------------------------------------


@contextlib.contextmanager
def small_disk(where: Path, size_bytes: int) -> Iterator[Path]:
    """A tmpfs of ``size_bytes`` mounted at ``where`` (root only; skips the test where mounting is not
    allowed). Only this directory is affected; it is unmounted afterwards."""
    where.mkdir(parents=True, exist_ok=True)
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size_bytes}", "tmpfs", str(where)], capture_output=True, text=True
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a small tmpfs here ({r.stderr.strip() or r.returncode})")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _fill(disk: Path, leave: int) -> None:
    """Fill ``disk`` up to ``leave`` free bytes."""
    st = os.statvfs(disk)
    free = st.f_bavail * st.f_frsize
    with open(disk / "filler", "wb") as fh:
        fh.write(b"\0" * max(0, free - leave))


@pytest.fixture(scope="module")
def reference_sizes(compose_cfg, tmp_path_factory):
    """Bytes of the recording and of everything else of a good run (the same config, on tmpfs pages)."""
    out = tmp_path_factory.mktemp("ref")
    run(compose_cfg(REC), output_dir=out)
    rec = (out / "recording.rrd").stat().st_size
    pages = [-(-p.stat().st_size // 4096) * 4096 for p in out.rglob("*") if p.is_file() and p.name != "recording.rrd"]
    rest = sum(pages)  # tmpfs counts whole pages
    return rec, rest


@pytest.mark.parametrize("missing", ["most of the recording", "the recording's last 64 kB"])
def test_a_disk_that_fills_during_the_recording(compose_cfg, tmp_path, reference_sizes, missing):
    """The run ends (no wait on a lock), says "No space left on device", leaves no temporary file and no
    truncated recording, keeps the summary and the models, and saves the recording elsewhere."""
    rec, rest = reference_sizes
    leave = rest + (rec // 4 if missing.startswith("most") else rec - 64 * 1024)
    with small_disk(tmp_path / "disk", 64 * 2**20) as disk:
        _fill(disk, leave)
        out = disk / "run"
        with no_hang(240):
            rep = run(compose_cfg(REC), output_dir=out)
        s = json.loads((out / "summary.json").read_text())
        assert "No space left on device" in s["recording_error"], s["recording_error"]
        assert s["pipelines"]["cluster"]["status"] == "ok" and load_model(out / "models" / "cluster.json")
        assert not (out / "recording.rrd").exists(), "a truncated recording was published"
        hidden = [p.name for p in out.iterdir() if p.name.startswith(".") and p.name != ".workbench.lock"]
        assert not hidden, "temporary files left behind"  # (the lock file is the run's claim, kept)
        saved = Path(rep.summary["recording_saved_to"])
        assert saved.is_file() and saved.stat().st_size > rec // 2
        assert str(saved) in s["recording_error"] or str(saved) in rep.summary["recording_error"]
        assert rep.failed  # exit code 1: an output is missing


def test_a_disk_full_before_the_final_summary_keeps_the_first_one(compose_cfg, tmp_path, monkeypatch):
    """ENOSPC on the summary's update after the recording: the summary written before it stays (it says
    ``outputs_complete: false``), the error is in the report, nothing raises."""
    from workbench.app import outputs

    real = outputs.atomic_write

    def atomic_write(path, data):
        if Path(path) == tmp_path / "summary.json":  # the update after the recording (the set is staged)
            raise OSError(28, "No space left on device")
        return real(path, data)

    monkeypatch.setattr(outputs, "atomic_write", atomic_write)
    rep = run(compose_cfg(REC), output_dir=tmp_path)
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["outputs_complete"] is False and s["pipelines"]["cluster"]["status"] == "ok"
    assert "No space left on device" in rep.summary["output_error"]
    assert (tmp_path / "recording.rrd").is_file()


# -- inputs that block or never end ----------------------------------------------------------------


@pytest.fixture
def fifo(tmp_path):
    p = tmp_path / "data.csv"
    os.mkfifo(p)
    return p


def test_a_fifo_as_csv_input_is_refused_without_blocking(fifo):
    with no_hang(20), pytest.raises(ValueError, match=r"data\.csv: .*must be a regular file, this is a FIFO"):
        read_csv(fifo)


def test_a_fifo_as_a_model_file_is_refused_without_blocking(fifo):
    with no_hang(20), pytest.raises(ValueError, match="must be a regular file, this is a FIFO"):
        load_model(fifo)


def test_dev_zero_is_refused_without_reading_it():
    with no_hang(20), pytest.raises(ValueError, match=r"/dev/zero: .*must be a regular file, this is a device"):
        read_csv("/dev/zero")
    with no_hang(20), pytest.raises(ValueError, match="this is a device"):
        read_json("/dev/zero")


def test_an_oversized_csv_is_refused_naming_the_limit(tmp_path, monkeypatch):
    from workbench.data import recorded

    p = tmp_path / "big.csv"
    p.write_text("t,u,y\n" + "0,1,2\n" * 1000)
    monkeypatch.setattr(recorded, "MAX_CSV_BYTES", 1000)
    with pytest.raises(ValueError, match=r"big\.csv: CSV file is 6006 bytes, above the limit of 1000 bytes"):
        read_csv(p)


def test_the_command_line_refuses_a_fifo_in_one_line(tmp_path, fifo):
    cmd = [
        sys.executable,
        str(ROOT / "experiments" / "compare.py"),
        "data=csv",
        f"data.path={fifo}",
        "data.inputs=[u]",
        "data.output=y",
        "experiment=tiny",
        "tracking=off",
        "pipelines=[cluster]",
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2, r.stderr[-2000:]
    assert "must be a regular file, this is a FIFO" in r.stderr and "Traceback" not in r.stderr


def test_csv_data_with_a_fifo_validation_file_is_refused(tmp_path, fifo):
    good = tmp_path / "id.csv"
    good.write_text("u,y\n" + "".join(f"{i % 7},{i % 5}\n" for i in range(50)))
    data = CSVData(
        identification=str(good), validation={"v": str(fifo)}, inputs=["u"], output="y", file=CSVFile(dt=0.01)
    )
    with no_hang(20), pytest.raises(ValueError, match="this is a FIFO"):
        data.build(0)


# -- size-driving settings guarded up front ------------------------------------------------------------


def test_grid_points_is_guarded_up_front():
    with pytest.raises(ValueError, match=r"analysis\.grid_points=100000000 .*limit of 10000"):
        AnalysisSettings(grid_points=100_000_000)
    AnalysisSettings(grid_points=10_000)


def test_n_samples_is_guarded_up_front():
    with no_hang(20), pytest.raises(ValueError, match=r"n_samples=100000000 .*limit of 5000000 samples"):
        MRDamperData(n_samples=100_000_000).build(0)


def test_a_tiny_dt_is_guarded_like_n_samples():
    """dt drives the number of samples of every record (transient and validation records too)."""
    with no_hang(20), pytest.raises(ValueError, match=r"limit of 5000000 samples"):
        MRDamperData(dt=1e-7, simulation=Simulation(cutoff_hz=6.0)).build(0)


def test_oscillator_sizes_are_guarded_up_front():
    from workbench.data import BoucWenData, Multisine

    with no_hang(20), pytest.raises(ValueError, match=r"limit of 5000000 samples"):
        BoucWenData(multisine=Multisine(samples_per_period=100_000, n_periods=1000)).build(0)


@pytest.mark.parametrize(
    "override, key",
    [("analysis.grid_points=100000000", "analysis.grid_points"), ("data.n_samples=100000000", "n_samples")],
)
def test_the_command_line_refuses_sizes_in_one_line(tmp_path, override, key):
    cmd = [
        sys.executable,
        str(ROOT / "experiments" / "compare.py"),
        "experiment=tiny",
        "tracking=off",
        "pipelines=[cluster]",
        override,
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120)
    assert r.returncode == 2 and key in r.stderr and "limit" in r.stderr, r.stderr[-2000:]
