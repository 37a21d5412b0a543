"""The commands' entry point: ``launch("workbench.app.main", "compare_main")`` imports the command's module
and runs its main function with a Ctrl-C during the imports (the first second or two: NumPy, torch, Hydra,
rerun) or before the command's own handler is in place answered as the commands answer it later: one line
``interrupted`` on stderr and exit 130, no ``KeyboardInterrupt`` traceback. This module imports nothing of
the workbench or beyond the standard library, so that it is in place within milliseconds of the start.

Run with a Python that lacks the workbench's packages (the system's ``python3``, outside the project's
``.venv``), a command says in one line what to run instead (:func:`not_installed`) rather than ending on
``ModuleNotFoundError``; each ``experiments/*.py`` script says the same when even this module is missing.
"""

from __future__ import annotations

import importlib
import signal
import sys
from types import FrameType
from typing import NoReturn

#: the exit code of an interrupted command (128 + SIGINT), as ``compare.py`` exits after a Ctrl-C
INTERRUPTED = 130
#: the top-level modules a command cannot start without: the workbench and its dependencies (pyproject.toml)
REQUIRED = ("workbench", "numpy", "scipy", "torch", "rerun", "hydra", "omegaconf", "threadpoolctl", "yaml", "numba")


#: whether this process received SIGINT (set by :func:`_on_sigint`, the handler :func:`launch` installs)
_SIGINT = {"received": False}


def _on_sigint(signum: int, frame: FrameType | None) -> None:
    """Python's own Ctrl-C behaviour (raise KeyboardInterrupt), remembering that it happened: a library that
    turns the KeyboardInterrupt into an error of its own while cleaning up (OmegaConf building a config node)
    can cut the exception chain that would show it."""
    _SIGINT["received"] = True
    raise KeyboardInterrupt


def ctrl_c_received() -> bool:
    """Whether this process received SIGINT since :func:`launch` started (False when it did not start it)."""
    return _SIGINT["received"]


def not_installed(exc: ModuleNotFoundError) -> str:
    """The one line for a Python without the workbench's packages: the same text as the scripts' own."""
    return (
        f"{exc}: this Python ({sys.executable}) lacks the workbench; run .venv/bin/python {sys.argv[0]} "
        "(Python 3.11), or set it up first: python3 -m venv .venv && .venv/bin/pip install -e ."
    )


def launch(module: str, function: str) -> NoReturn:
    """Import ``module``, call its ``function()`` and exit with what it returns (an int, or None for 0);
    a KeyboardInterrupt anywhere outside the command's own handling exits 130 with one line."""
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:  # not one a caller installed
        signal.signal(signal.SIGINT, _on_sigint)
    try:
        try:
            main = getattr(importlib.import_module(module), function)
        except ModuleNotFoundError as exc:
            if (exc.name or "").split(".")[0] not in REQUIRED:
                raise
            sys.exit(not_installed(exc))
        code = main()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(INTERRUPTED)
    sys.exit(code if code is not None else 0)
