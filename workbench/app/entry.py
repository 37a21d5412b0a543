"""The commands' entry point: ``launch("workbench.app.main", "compare_main")`` imports the command's module
and runs its main function with a Ctrl-C during the imports (the first second or two: NumPy, torch, Hydra,
rerun) or before the command's own handler is in place answered as the commands answer it later: one line
``interrupted`` on stderr and exit 130, no ``KeyboardInterrupt`` traceback. This module imports nothing of
the workbench or beyond the standard library, so that it is in place within milliseconds of the start.
"""

from __future__ import annotations

import importlib
import sys
from typing import NoReturn

#: the exit code of an interrupted command (128 + SIGINT), as ``compare.py`` exits after a Ctrl-C
INTERRUPTED = 130


def launch(module: str, function: str) -> NoReturn:
    """Import ``module``, call its ``function()`` and exit with what it returns (an int, or None for 0);
    a KeyboardInterrupt anywhere outside the command's own handling exits 130 with one line."""
    try:
        main = getattr(importlib.import_module(module), function)
        code = main()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        sys.exit(INTERRUPTED)
    sys.exit(code if code is not None else 0)
