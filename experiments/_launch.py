"""The scripts' start (standard library only, so that it works with any Python): ``launch(module, function)``
runs the command through :func:`workbench.app.entry.launch`, or, where this Python lacks the workbench (started
outside the project's venv), exits with one line saying what to run instead of ``No module named 'workbench'``.
"""

from __future__ import annotations

import sys
from typing import NoReturn


def launch(module: str, function: str) -> NoReturn:
    """Run ``module.function()`` as the command (``workbench.app.entry.launch``: exit code, Ctrl-C as one line)."""
    try:
        from workbench.app.entry import launch as run
    except ModuleNotFoundError as exc:
        sys.exit(
            f"{exc}: this Python ({sys.executable}) lacks the workbench; run .venv/bin/python {sys.argv[0]} "
            "(Python 3.11), or set it up first: python3 -m venv .venv && .venv/bin/pip install -e ."
        )
    run(module, function)
