"""Running a comparison sweep the way a reader of the docs does (the tables' reproduction tests)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[2]


def run_sweep(tmp_path: Path, overrides: list[str], timeout: float) -> Path:
    """``experiments/compare.py -m *overrides tracking=off`` in ``tmp_path`` (its own data cache, no run index): the
    sweep directory; AssertionError with stderr's tail on a failure."""
    env = {**os.environ, "RERUN_ANALYTICS": "0", "WORKBENCH_RUN_INDEX": "off"}
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), "-m", *overrides, "tracking=off"]
    cmd += [f"hydra.sweep.dir={tmp_path / 'sweep'}", f"data_cache={tmp_path / 'cache'}"]
    r = subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=tmp_path, timeout=timeout)
    assert r.returncode == 0, r.stderr[-3000:]
    return tmp_path / "sweep"


def job_pipelines(sweep: Path, n_jobs: int) -> list[dict[str, Any]]:
    """Each job's ``summary.json`` ``pipelines`` block, jobs 0..n_jobs-1."""
    return [json.loads((sweep / str(j) / "summary.json").read_text())["pipelines"] for j in range(n_jobs)]
