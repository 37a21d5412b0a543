"""A command run with a Python that lacks the workbench (the system's ``python3``, outside the project's
``.venv``) says in one line what to run instead, never ``ModuleNotFoundError`` with a traceback."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from ..conftest import ROOT

SCRIPTS = ["compare", "aggregate", "bounding_structure", "figures", "runs", "kstep_measure"]


def _bare_python() -> str:
    """A Python 3 without numpy (hence without the workbench's packages); skip when there is none."""
    for cand in ("/usr/bin/python3", shutil.which("python3") or ""):
        if not cand or not Path(cand).exists():
            continue
        r = subprocess.run([cand, "-c", "import numpy"], capture_output=True, timeout=60, env=_env())
        if r.returncode != 0:
            return cand
    pytest.skip("no Python without numpy on this machine")


def _env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    return {**env, **extra}


@pytest.mark.parametrize("script", SCRIPTS)
@pytest.mark.parametrize("pythonpath", [False, True])
def test_a_python_without_the_workbench_gets_one_line_saying_what_to_run(script, pythonpath, tmp_path):
    """Without PYTHONPATH the script cannot import the workbench at all (its own guard); with it the workbench
    imports but NumPy does not (the entry point's guard): the same line either way."""
    py = _bare_python()
    env = _env(PYTHONPATH=str(ROOT)) if pythonpath else _env()
    r = subprocess.run([py, f"experiments/{script}.py"], cwd=ROOT, capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 1, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    missing = r"'(numpy|hydra|scipy|omegaconf|yaml)'" if pythonpath else "'workbench'"  # the first it imports
    assert re.match(rf"No module named {missing}: this Python \({re.escape(py)}\) lacks the workbench", lines[0])
    assert f"run .venv/bin/python experiments/{script}.py (Python 3.11)" in lines[0]
    assert "python3 -m venv .venv && .venv/bin/pip install -e ." in lines[0]


def test_the_entry_point_lets_other_missing_modules_through(monkeypatch):
    """Only the workbench and its dependencies are answered so; any other missing module is raised as it is."""
    from workbench.app import entry

    monkeypatch.setattr("sys.argv", ["experiments/compare.py"])
    with pytest.raises(ModuleNotFoundError, match="no_such_module_xyz"):
        entry.launch("no_such_module_xyz", "main")
    with pytest.raises(SystemExit) as e:  # a required one: the line, exit status 1 (the message)
        entry.launch("numpy.no_such_submodule", "main")
    assert "lacks the workbench; run .venv/bin/python experiments/compare.py (Python 3.11)" in str(e.value.code)


def test_kstep_measure_refuses_a_seed_that_is_not_an_integer(capsys):
    from workbench.app import kstep_measure

    assert kstep_measure.main(["0x"]) == 2
    assert capsys.readouterr().err.strip() == "kstep_measure: SEED must be an integer, got '0x'"
