"""Claiming a run directory before anything is written into it (docs/design.md, "Outputs").

A run takes an exclusive, non-blocking ``flock`` on ``<dir>/.workbench.lock`` before its first write
(under Hydra: before Hydra writes ``.hydra/``, in :class:`workbench.app.callbacks.RunDirectoryCallback`).
A second run into the same directory while the first lives fails at once (:class:`DirectoryInUseError`,
naming the holder's pid); nothing waits. The lock dies with its process (a SIGKILL releases it), so a
directory is never left claimed by a dead run. The lock file itself stays (empty but for the pid) and is
not an output.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path

from workbench.experiment import ConfigError

LOCK = ".workbench.lock"

#: directories this process holds: resolved path -> open lock file descriptor
_HELD: dict[str, int] = {}


class OutputExistsError(ConfigError):
    """The output directory holds another run's outputs (and ``overwrite`` is false), or another live run
    holds it."""


class DirectoryInUseError(OutputExistsError):
    """Another live run holds the output directory."""


def _key(out: str | os.PathLike[str]) -> str:
    return str(Path(out).resolve())


def holds(out: str | os.PathLike[str]) -> bool:
    """Whether this process holds ``out``."""
    return _key(out) in _HELD


def claim_directory(out: str | os.PathLike[str]) -> bool:
    """Claim ``out`` (created if needed) for this process; True if this call claimed it, False if this
    process held it already. :class:`DirectoryInUseError` when another live process holds it."""
    key = _key(out)
    if key in _HELD:
        return False
    Path(key).mkdir(parents=True, exist_ok=True)
    fd = os.open(os.path.join(key, LOCK), os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise DirectoryInUseError(
            f"output directory {out} is in use by another run (pid {holder}); wait for it to finish or "
            "choose another directory"
        ) from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, str(os.getpid()).encode(), 0)
    _HELD[key] = fd
    return True


def release_directory(out: str | os.PathLike[str]) -> None:
    """Give up this process's claim of ``out`` (no-op if it holds none)."""
    fd = _HELD.pop(_key(out), None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing the descriptor releases the flock
