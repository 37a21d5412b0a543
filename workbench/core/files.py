"""Reading and writing files safely: the one reader of every input file and the checks of every output path.

Reading (:func:`open_input`, :func:`read_input_bytes`, :func:`read_input_text`): a file is opened without
blocking (``O_NONBLOCK``: a FIFO does not wait for a writer), then the *open descriptor* is checked
(``fstat``: a regular file of at most a stated size), so nothing can swap the file between the check and
the read. A FIFO, a device such as ``/dev/zero``, a directory or a socket is refused before a byte is read;
so is a file above the limit, and one that grows past it while it is read. A symbolic link to a regular file
is that file. Every data file, cache entry, summary, model file, sweep file and index input of the
workbench is read through here (docs/reliability.md, "Reliability 4").

Writing (:func:`check_output_path`, :func:`open_private_file`): the workbench never writes through a
symbolic link or into a file that is not its own. Files replaced atomically (``core.io.atomic_write``) are
checked by :func:`check_output_path` first (a link, a FIFO, a directory or a device at the path is refused
by name); files written in place (a lock file) are opened with ``O_NOFOLLOW`` and refused unless they are a
regular file with a single link (a hard link to a user's file would otherwise be emptied).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import stat
from collections.abc import Callable, Iterator
from typing import BinaryIO

#: the largest small text file read (bytes): Hydra's YAML records of a run or sweep, a sweep id
MAX_TEXT_BYTES = 16 * 2**20


class UnsafePathError(ValueError):
    """A path the workbench would read or write is not a plain regular file of its own (a link, a FIFO,
    a device, a directory, a hard link, another program's file, or above the size limit)."""


def file_kind(mode: int) -> str:
    """What a ``st_mode`` is, in words (``"a FIFO (named pipe)"``, ``"a directory"``, ...)."""
    if stat.S_ISREG(mode):
        return "a regular file"
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISFIFO(mode):
        return "a FIFO (named pipe)"
    if stat.S_ISDIR(mode):
        return "a directory"
    if stat.S_ISCHR(mode) or stat.S_ISBLK(mode):
        return "a device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a regular file"


def _check_regular(fd: int, path: str, max_bytes: int, what: str) -> int:
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        raise UnsafePathError(f"{path}: {what} must be a regular file, this is {file_kind(st.st_mode)}")
    if st.st_size > max_bytes:
        raise UnsafePathError(f"{path}: {what} is {st.st_size} bytes, above the limit of {max_bytes} bytes")
    return int(st.st_size)


@contextlib.contextmanager
def open_input(path: str | os.PathLike[str], max_bytes: int, what: str = "file") -> Iterator[BinaryIO]:
    """``path`` opened for reading in binary mode, after checking the open file is a regular file of at
    most ``max_bytes`` bytes (see the module docstring). ``FileNotFoundError`` for a missing file,
    :class:`UnsafePathError` (a ValueError) naming the file, what it is or its size and the limit."""
    p = os.fspath(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError:
        st = os.stat(p) if os.path.exists(p) else None  # a socket cannot be opened: say what it is
        if st is not None and not stat.S_ISREG(st.st_mode):
            raise UnsafePathError(f"{p}: {what} must be a regular file, this is {file_kind(st.st_mode)}") from None
        raise
    try:
        _check_regular(fd, p, max_bytes, what)
        flags = fcntl.fcntl(fd, fcntl.F_GETFL)
        fcntl.fcntl(fd, fcntl.F_SETFL, flags & ~os.O_NONBLOCK)
        fh = os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
    with fh:
        yield fh


def read_input_bytes(path: str | os.PathLike[str], max_bytes: int, what: str = "file") -> bytes:
    """The bytes of ``path`` through :func:`open_input`; a file that grew past ``max_bytes`` while it was
    read is refused too."""
    with open_input(path, max_bytes, what) as fh:
        data = fh.read(max_bytes + 1)
    if len(data) > max_bytes:
        raise UnsafePathError(f"{os.fspath(path)}: {what} grew above the limit of {max_bytes} bytes while read")
    return data


def read_input_text(path: str | os.PathLike[str], max_bytes: int, what: str = "file", encoding: str = "utf-8") -> str:
    """The text of ``path`` (:func:`read_input_bytes`, decoded); not ``encoding`` -> ValueError naming it."""
    data = read_input_bytes(path, max_bytes, what)
    try:
        return data.decode(encoding)
    except UnicodeDecodeError as exc:
        raise ValueError(f"{os.fspath(path)}: {what} is not {encoding} text ({exc})") from None


def _link_target(p: str) -> str:
    try:
        return os.readlink(p)
    except OSError:
        return "?"


def check_output_path(
    path: str | os.PathLike[str], what: str = "file", ours: Callable[[str], bool] | None = None
) -> None:
    """Refuse to write ``path`` when something other than a regular file of the workbench's is there.

    Nothing there: fine. A symbolic link (dangling or not), a FIFO, a directory, a device or a socket:
    :class:`UnsafePathError` naming the path and what is there. A regular file for which ``ours(path)``
    is false (a user's notes where a recording goes): :class:`UnsafePathError` saying it is not the
    workbench's ``what``. Nothing is followed, opened for writing or changed.
    """
    p = os.fspath(path)
    try:
        st = os.lstat(p)
    except FileNotFoundError:
        return
    if stat.S_ISLNK(st.st_mode):
        raise UnsafePathError(
            f"{p}: is a symbolic link (to {_link_target(p)}); the workbench does not write through links: "
            "remove the link or choose another path"
        )
    if not stat.S_ISREG(st.st_mode):
        raise UnsafePathError(f"{p}: is {file_kind(st.st_mode)}, not a file the workbench can write its {what} to")
    if ours is not None and not ours(p):
        raise UnsafePathError(
            f"{p}: exists and is not a workbench {what}; refused (it is not overwritten): move it away or "
            "choose another path"
        )


def has_prefix(path: str | os.PathLike[str], prefixes: tuple[bytes, ...], max_bytes: int = 2**40) -> bool:
    """Whether the regular file ``path`` starts with one of ``prefixes`` (an empty file counts as its own
    kind of nothing: False). Read through :func:`open_input`; unreadable -> False."""
    try:
        with open_input(path, max_bytes) as fh:
            head = fh.read(max(len(x) for x in prefixes))
    except (OSError, ValueError):
        return False
    return any(head.startswith(x) for x in prefixes)


def open_private_file(path: str | os.PathLike[str], what: str = "file", mode: int = 0o644) -> int:
    """A read-write descriptor of ``path`` (created if missing) that is neither followed through a link
    nor shared with another name: opened with ``O_NOFOLLOW`` (a symbolic link -> :class:`UnsafePathError`)
    and ``O_NONBLOCK`` (a FIFO does not block), then refused unless it is a regular file with one link."""
    p = os.fspath(path)
    try:
        fd = os.open(p, os.O_RDWR | os.O_CREAT | os.O_NOFOLLOW | os.O_NONBLOCK | os.O_CLOEXEC, mode)
    except OSError as exc:
        if os.path.islink(p):
            raise UnsafePathError(
                f"{p}: the {what} is a symbolic link (to {_link_target(p)}); the workbench does not write "
                "through links: remove it"
            ) from None
        if exc.errno is not None and os.path.exists(p) and not os.path.isfile(p):
            raise UnsafePathError(f"{p}: the {what} is {file_kind(os.stat(p).st_mode)}: remove it") from None
        raise
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise UnsafePathError(f"{p}: the {what} is {file_kind(st.st_mode)}, not a regular file: remove it")
        if st.st_nlink != 1:
            raise UnsafePathError(
                f"{p}: the {what} has {st.st_nlink} hard links (another name shares its content, which would be "
                "overwritten): remove it"
            )
    except BaseException:
        os.close(fd)
        raise
    return fd
