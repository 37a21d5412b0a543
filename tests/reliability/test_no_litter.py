"""Mistakes leave no litter (issue 34, item 6): a configuration error found before computing is one line on
stderr naming the key and the allowed values, exit 2, and leaves no run directory (neither Hydra's
``outputs/DATE/TIME`` nor ``output_dir``) and no run index entry behind."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from workbench.data import save_csv

from ..conftest import ROOT

#: (overrides, the key the message names, an allowed value it lists)
MISTAKES = [
    (["pipelines=[classical,foo]"], "pipelines", "'cluster'"),
    (["pipelines=[classical,foo]", "output_dir=elsewhere"], "pipelines", "'cluster'"),
    (["data=csv_damper", "data.path=REC", "data.inputs=[E,nope]"], "data.inputs", "'E'"),
    (["data.output_nosie=0.1"], "data.output_nosie", "output_noise"),
    (["experiment=nope"], "experiment=nope", "tiny"),
]


def _tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")} if root.is_dir() else set()


def _record(path: Path) -> Path:
    """A damper record with the columns of ``data=csv_damper`` (t, x, E, F)."""
    t = np.arange(400) * 0.002
    x = np.sin(2 * np.pi * t)
    return save_csv(path, {"t": t, "x": x, "E": 1 + 0 * t, "F": 3 * x + np.cos(2 * np.pi * t)})


@pytest.mark.parametrize("overrides, key, allowed", MISTAKES, ids=[" ".join(m[0]) for m in MISTAKES])
def test_a_configuration_mistake_is_one_line_and_leaves_nothing(tmp_path, overrides, key, allowed):
    work = tmp_path / "work"
    work.mkdir()
    record = _record(tmp_path / "rec.csv")
    index = tmp_path / "index" / "runs.sqlite"
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WORKBENCH_RUN_INDEX": str(index)}
    cmd = [
        sys.executable,
        str(ROOT / "experiments" / "compare.py"),
        "tracking=off",
        "experiment=tiny",
        *(o.replace("REC", str(record)) for o in overrides),
    ]
    before, repo_before = _tree(tmp_path), _tree(ROOT / "outputs")
    p = subprocess.run(cmd, cwd=work, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 2, p.stderr[-2000:]
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert key in lines[0] and allowed in lines[0], lines[0]
    assert p.stdout.strip() == "", p.stdout  # no summary, no log line: the one line on stderr is all
    assert _tree(tmp_path) == before  # no outputs/DATE/TIME, no output_dir, no run index
    assert _tree(ROOT / "outputs") == repo_before


def test_output_dir_is_hydras_run_directory(tmp_path):
    """A run into ``output_dir`` keeps Hydra's record (``.hydra/``, the log) beside its outputs, where the run
    index reads the command line from, and leaves no ``outputs/DATE/TIME`` of its own in the working directory."""
    work = tmp_path / "work"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(ROOT), "WORKBENCH_RUN_INDEX": str(tmp_path / "runs.sqlite")}
    cmd = [sys.executable, str(ROOT / "experiments" / "compare.py"), "tracking=off", "experiment=tiny"]
    cmd += ["pipelines=[classical]", "seed=3", "output_dir=elsewhere"]
    p = subprocess.run(cmd, cwd=work, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-2000:]
    assert [q.name for q in work.iterdir()] == ["elsewhere"]
    run = work / "elsewhere"
    assert "- seed=3" in (run / ".hydra" / "overrides.yaml").read_text()
    assert (run / "summary.json").is_file() and (run / "compare.log").is_file()


@pytest.mark.parametrize("target", ["tests/unit/test_data_cache.py", "tests/no_such_file.py"], ids=["run", "usage"])
def test_a_test_session_leaves_nothing_in_the_temporary_directory(tmp_path, target):
    """The suite's run index and data cache live in one scratch root of the session (tests/conftest.py), removed
    when the session ends, after a usage error too; before, every session left two directories behind."""
    scratch = tmp_path / "tmp"
    scratch.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "WORKBENCH_RUN_INDEX"}
    env.update(TMPDIR=str(scratch), PYTHONPATH=str(ROOT))
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", target]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == (0 if target.endswith("test_data_cache.py") else 4), p.stdout[-2000:]
    left = sorted(str(q.relative_to(scratch)) for q in scratch.iterdir() if not q.name.startswith("pytest-of-"))
    assert left == [], left
