"""SIGTERM handled like Ctrl-C, so that a terminated run ends every process it started.

Python's default for SIGTERM ends the process at once: no ``finally`` runs, and the processes it started
(joblib's loky workers and their resource trackers, the workers of ``pipeline_jobs``) are orphaned and
live on. Ctrl-C instead raises ``KeyboardInterrupt`` in the main thread, and every layer already stops
its workers and keeps what finished on it. :func:`sigterm_as_interrupt` makes SIGTERM raise
:class:`Terminated`, a ``KeyboardInterrupt``, so a terminated run takes the same path; the command lines
then exit with 143 (128 + SIGTERM). A SIGTERM that arrives while the run is already stopping is
ignored (the stop runs to its end; SIGKILL still ends it at once).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

#: the exit status of a process ended by SIGTERM, by the shell's convention (128 + the signal number)
EXIT_TERMINATED = 128 + int(signal.SIGTERM)

_state = {"received": False}


class Terminated(KeyboardInterrupt):
    """SIGTERM received (raised in the main thread where :func:`sigterm_as_interrupt` is active)."""


def _on_sigterm(signum: int, frame: Any) -> None:
    if _state["received"]:
        return  # already stopping: the stop runs to its end
    _state["received"] = True
    raise Terminated("terminated by SIGTERM")


def terminated() -> bool:
    """Whether this process received SIGTERM while :func:`sigterm_as_interrupt` was active."""
    return _state["received"]


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises :class:`Terminated` in the main thread (a no-op elsewhere: signal
    handlers belong to the main thread); the previous handler is restored after it.

    Yields
    ------
    None
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["received"] = False
    previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)
