"""SIGTERM handled like Ctrl-C, so that a terminated run ends every process it started.

Python's default for SIGTERM ends the process at once: no ``finally`` runs, and the processes it started
(joblib's loky workers and their resource trackers, the workers of ``pipeline_jobs``) are orphaned and
live on. Ctrl-C instead raises ``KeyboardInterrupt`` in the main thread, and every layer already stops
its workers and keeps what finished on it. :func:`sigterm_as_interrupt` makes SIGTERM raise
:class:`Terminated`, a ``KeyboardInterrupt``, so a terminated run takes the same path; the command lines
then exit with 143 (128 + SIGTERM). SIGHUP (the terminal the run was started from closed) is handled
the same way (exit 129): its default also ends the process at once and orphans the workers. A SIGTERM or
SIGHUP that arrives while the run is already stopping is ignored (the stop runs to its end; SIGKILL still
ends it at once).
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator
from typing import Any

#: the exit status of a process ended by SIGTERM, by the shell's convention (128 + the signal number)
EXIT_TERMINATED = 128 + int(signal.SIGTERM)
#: the signals handled like SIGTERM: SIGTERM itself and, where the platform has it, SIGHUP
SIGNALS = tuple(s for s in (signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s is not None)
#: the exit statuses of a run ended by one of :data:`SIGNALS` (128 + the signal number)
EXIT_STATUSES = tuple(128 + int(s) for s in SIGNALS)

_state: dict[str, int] = {"received": 0}


class Terminated(KeyboardInterrupt):
    """SIGTERM (or SIGHUP) received (raised in the main thread where :func:`sigterm_as_interrupt` is
    active); ``signal_name`` names it."""

    def __init__(self, signal_name: str = "SIGTERM") -> None:
        super().__init__(f"terminated by {signal_name}")
        self.signal_name = signal_name


def _on_sigterm(signum: int, frame: Any) -> None:
    if _state["received"]:
        return  # already stopping: the stop runs to its end
    _state["received"] = int(signum)
    raise Terminated(signal.Signals(signum).name)


def terminated() -> bool:
    """Whether this process received SIGTERM or SIGHUP while :func:`sigterm_as_interrupt` was active."""
    return bool(_state["received"])


def terminated_by() -> str | None:
    """The name of the signal that terminated the run (``"SIGTERM"``, ``"SIGHUP"``), None if none did."""
    return signal.Signals(_state["received"]).name if _state["received"] else None


def exit_status() -> int:
    """The exit status of a terminated run: 128 + the signal's number (143 for SIGTERM, 129 for SIGHUP)."""
    return 128 + (_state["received"] or int(signal.SIGTERM))


@contextlib.contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM and SIGHUP raise :class:`Terminated` in the main thread (a no-op elsewhere:
    signal handlers belong to the main thread); the previous handlers are restored after it. A signal this
    process ignores (``nohup`` ignores SIGHUP) stays ignored.

    Yields
    ------
    None
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _state["received"] = 0
    # a signal the process was started ignoring stays ignored (``nohup`` ignores SIGHUP: the run goes on)
    previous = {s: signal.signal(s, _on_sigterm) for s in SIGNALS if signal.getsignal(s) is not signal.SIG_IGN}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
