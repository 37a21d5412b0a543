"""Claiming a run directory before anything is written into it (docs/design.md, "Outputs").

A run takes an exclusive, non-blocking ``flock`` on ``<dir>/.workbench.lock`` before its first write
(under Hydra: before Hydra writes ``.hydra/``, in :class:`workbench.app.callbacks.RunDirectoryCallback`).
A second run into the same directory while the first lives fails at once (:class:`DirectoryInUseError`,
naming the holder's pid); nothing waits. The lock dies with its process (a SIGKILL releases it), so a
directory is never left claimed by a dead run. The lock file itself stays (empty but for the pid) and is
not an output. The lock file is opened without following links and refused unless it is a regular file
with one link holding nothing but a pid (``core.files.open_private_file``): a ``.workbench.lock`` that is a
symbolic link, a hard link or a user's file is never emptied (:class:`UnsafeLockError`, naming it).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import re
import shutil
import stat
from pathlib import Path

from workbench.core.files import UnsafePathError, file_kind, open_private_file
from workbench.runs import ConfigError

LOCK = ".workbench.lock"

#: directories this process holds: resolved path -> open lock file descriptor
_HELD: dict[str, int] = {}


class OutputExistsError(ConfigError):
    """The output directory holds another run's outputs (and ``overwrite`` is false), or another live run
    holds it."""


class DirectoryInUseError(OutputExistsError):
    """Another live run holds the output directory."""


class UnsafeLockError(OutputExistsError):
    """``<dir>/.workbench.lock`` is not the workbench's lock file (a link, a FIFO, a user's file)."""


def _open_lock(key: str, out: str | os.PathLike[str]) -> int:
    """The lock file's descriptor (see the module docstring); :class:`UnsafeLockError` naming it."""
    path = os.path.join(key, LOCK)
    try:
        fd = open_private_file(path, "run directory's lock file")
    except UnsafePathError as exc:
        raise UnsafeLockError(f"{exc} (output directory {out})") from None
    content = os.pread(fd, 64, 0).strip()
    if content and not content.isdigit():
        os.close(fd)
        raise UnsafeLockError(
            f"{path}: is not the workbench's lock file (it holds {content[:20]!r}..., not a pid); it is not "
            f"overwritten: move it out of {out}"
        )
    return fd


def _key(out: str | os.PathLike[str]) -> str:
    return str(Path(out).resolve())


def holds(out: str | os.PathLike[str]) -> bool:
    """Whether this process holds ``out``."""
    return _key(out) in _HELD


def claim_directory(out: str | os.PathLike[str]) -> bool:
    """Claim ``out`` (created if needed) for this process; True if this call claimed it, False if this
    process held it already. :class:`DirectoryInUseError` when another live process holds it; an OSError
    naming the lock file when the pid cannot be written into it (a full disk)."""
    key = _key(out)
    if key in _HELD:
        return False
    Path(key).mkdir(parents=True, exist_ok=True)
    fd = _open_lock(key, out)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        os.close(fd)
        raise DirectoryInUseError(
            f"output directory {out} is in use by another run (pid {holder}); wait for it to finish or "
            "choose another directory"
        ) from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, str(os.getpid()).encode(), 0)
    except OSError as exc:  # a full disk, a file-size limit: named, and the claim given up
        os.close(fd)
        raise OSError(
            exc.errno, f"{os.path.join(key, LOCK)}: cannot write this run's pid into the lock file ({exc.strerror})"
        ) from None
    _HELD[key] = fd
    return True


def release_directory(out: str | os.PathLike[str]) -> None:
    """Give up this process's claim of ``out`` (no-op if it holds none)."""
    fd = _HELD.pop(_key(out), None)
    if fd is not None:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, 0)
        os.close(fd)  # closing the descriptor releases the flock


def missing_directories(path: str | os.PathLike[str]) -> list[Path]:
    """``path`` and each of its ancestors that does not exist yet, deepest first: what creating ``path``
    creates (``outputs/DATE/TIME-x``, ``outputs/DATE`` and ``outputs`` in a fresh working directory)."""
    p, out = Path(os.path.abspath(path)), []
    while not os.path.lexists(p) and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def remove_created(created: list[Path], entries: tuple[str, ...] = ()) -> bool:
    """Undo the creation of ``created`` (:func:`missing_directories` of a directory this process then claimed
    and created) after a run was refused before computing: the ``entries`` this process wrote into the deepest
    (Hydra's record, its log) and the lock file are removed, the claim given up, then each directory while it
    is empty. A directory holding anything else stays, with its contents. Returns whether all are gone."""
    if not created:
        return True
    top = created[0]
    if holds(top):
        for name in (*entries, LOCK):
            entry = top / name
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError, IsADirectoryError):
                    entry.unlink()
        release_directory(top)
    for d in created:
        try:
            d.rmdir()
        except OSError:  # not empty (another run's), or not ours to remove
            return False
    return True


#: entries of a run directory the workbench or Hydra writes into (besides the lock): Hydra's record and log,
#: the run's output set, the sets it moves aside
_WRITTEN = re.compile(r"^(\.hydra|.*\.log|summary\.json|summary\.md|models|partial|failed|refused|.*\.rrd)$")


def _unsafe(path: Path, in_place: bool) -> str | None:
    """Why ``path`` cannot be written by the workbench or Hydra (None: it can, or it is absent); a file
    written ``in_place`` (Hydra's log and records, ``multirun.yaml``) must have no other hard link (a file
    replaced by rename may: its other names keep their content)."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return None
    if stat.S_ISLNK(st.st_mode):
        return f"{path} is a symbolic link (to {os.readlink(path)})"
    if stat.S_ISDIR(st.st_mode):  # a directory where a file goes: the output checks name it (no link followed)
        return None
    if not stat.S_ISREG(st.st_mode):
        return f"{path} is {file_kind(st.st_mode)}"
    if in_place and st.st_nlink != 1:
        return f"{path} has {st.st_nlink} hard links (its other names would be overwritten)"
    return None


#: entries of a sweep directory the workbench or Hydra writes (before its jobs): Hydra's ``multirun.yaml``,
#: the sweep id, the aggregate, ``superseded/``
SWEEP_WRITTEN = re.compile(
    r"^(multirun\.yaml|\.wb-sweep-id|sweep\.csv|sweep\.md|sweep_runs\.csv|sweep\.rrd|superseded)$"
)
#: the files Hydra writes in place (``open(..., "w")``, a log opened for appending)
_IN_PLACE = (".log", ".yaml")


def unsafe_entries(out: str | os.PathLike[str], names: re.Pattern[str] = _WRITTEN) -> list[str]:
    """Why each entry of the run directory ``out`` that the workbench or Hydra writes (``.hydra/`` and its
    files, the log, the output set, ``failed/``, ``refused/``) cannot be written without following a link
    or overwriting another name's content; empty when every one is absent, a plain file or a directory."""
    out = Path(out)
    if not out.is_dir():
        return []
    found = []
    for p in sorted(out.iterdir()):
        if names.match(p.name):
            why = _unsafe(p, in_place=p.name.endswith(_IN_PLACE))
            found += [why] if why else []
    hydra = out / ".hydra"
    if hydra.is_dir() and not hydra.is_symlink():
        found += [w for q in sorted(hydra.iterdir()) if (w := _unsafe(q, in_place=True))]
    return found


def check_writable_entries(out: str | os.PathLike[str]) -> None:
    """:class:`UnsafeLockError` naming every entry of :func:`unsafe_entries` (refused before computing)."""
    found = unsafe_entries(out)
    if found:
        raise UnsafeLockError(
            f"output directory {out}: {'; '.join(found[:3])}{'; ...' if len(found) > 3 else ''}: the workbench "
            "does not write through links or into shared files (not even with overwrite=true): remove them"
        )
