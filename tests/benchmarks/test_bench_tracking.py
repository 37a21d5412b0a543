"""The rerun recording of a comparison: ``workbench.tracking.write_recording``.

The report is the default data's (4 validation sets, 15,000 samples) with the classical and cluster
pipelines (fitted once, untimed): every series the recording holds -- loops, free runs, errors,
equilibria, residual correlations, k-step curves -- plus its blueprint, encoded and saved atomically.

Reference (same kind of work, timed in the same rounds): a plain ``rr.RecordingStream`` that sends the
same number of scalar rows as the workbench's recording holds (counted once from the written file with
``RrdReader``), in ``send_columns`` series of the longest record's length, and saves them. The ratio is
the workbench's overhead over rerun's own cost of encoding that much data (entities, static
annotations, the blueprint). Gated: ``ratio_to_send_columns``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
from benchtools import Ref

os.environ.setdefault("RERUN_ANALYTICS", "0")
rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader

# -- workbench names used here (public API; update here when modules move) -----------------
from workbench.tracking import TrackingOptions, write_recording

ROUNDS = 5
OVERRIDES = ["tracking=off", "pipelines=[classical,cluster]"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from hydra import compose, initialize_config_dir

    from workbench.app.main import run
    from workbench.app.schema import register

    register()
    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base="1.3"):
        cfg = compose("compare", overrides=OVERRIDES)
    return run(cfg, output_dir=tmp_path_factory.mktemp("run"))


def scalar_rows(path: Path) -> int:
    """Temporal rows of every chunk of the recording at ``path`` (one row per logged time point)."""
    return sum(ch.num_rows for ch in RrdReader(path).stream() if not ch.is_static)


def send_columns_ref(rows: int, length: int, path: Path) -> Ref:
    """``rows`` scalars in series of ``length`` samples through ``send_columns``, saved at ``path``."""
    n_series = max(1, rows // length)
    values = np.random.default_rng(0).standard_normal((n_series, length))
    sample = np.arange(length)

    def run() -> None:
        rec = rr.RecordingStream("bench-reference", recording_id="reference")
        rec.save(str(path))
        for i in range(n_series):
            rec.send_columns(
                f"series/{i}",
                indexes=[rr.TimeColumn("sample", sequence=sample)],
                columns=rr.Scalars.columns(scalars=values[i]),
            )
        rec.flush()
        rec.disconnect()

    return Ref(f"rr.send_columns of {n_series} x {length} scalars + save", run, repeat=3)


def test_bench_recording(benchmark, interleaved, report, tmp_path) -> None:
    opts = TrackingOptions()
    first = write_recording(report, tmp_path / "first.rrd", opts)
    rows = scalar_rows(first)
    length = max(len(ds) for ds in report.data.validation.values())
    ref = send_columns_ref(rows, length, tmp_path / "reference.rrd")
    interleaved.run(lambda: write_recording(report, tmp_path / "timed.rrd", opts), {"send_columns": ref}, rounds=ROUNDS)
    interleaved.report({"ratio_to_send_columns": "send_columns"}, scalar_rows=rows, series_length=length)
    assert scalar_rows(tmp_path / "timed.rrd") == rows
