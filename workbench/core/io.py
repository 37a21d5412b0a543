"""Files and documents: atomic writes, JSON-safe conversion, versioned and checksummed JSON documents.

Every output file of the workbench is written with :func:`atomic_write` (temporary file in the same
directory, fsync, rename), so a crash leaves the old file or the new one, never a torn one. A write that
fails (a full disk: ``ENOSPC``) raises ``OSError`` at once and removes its temporary file; nothing waits.

Every input file is read through :mod:`workbench.core.files` (:func:`check_input_file`, :func:`read_json`):
a regular file (not a FIFO, a device such as ``/dev/zero``, or a directory, which would block or never end)
of at most a stated size, checked on the open descriptor. :func:`atomic_write` refuses a path where a
symbolic link, a FIFO, a directory or a device stands (``files.check_output_path``): it never writes through
a link and never replaces something that is not a file.

Model files are JSON documents with a REQUIRED ``checksum`` (sha256 of the canonical JSON of the rest of
the document, :func:`document_checksum`): :func:`write_checked_json` adds it, :func:`read_checked_json`
refuses a document without it or whose content does not match it. The envelope is independent of what
the document holds.
"""

from __future__ import annotations

import contextlib
import errno
import hashlib
import json
import math
import os
import re
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from workbench.core.files import UnsafePathError, check_output_path, open_input, read_input_text


def _make_ordinary(path: str) -> None:
    """mkstemp creates 0600; outputs are ordinary files (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def temporary_path(path: Path, suffix: str = "") -> str:
    """A new empty file ``.<name>.XXXX<suffix>`` next to ``path`` (same file system, so rename is atomic); an
    OSError that stops it names ``path``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as exc:  # named by the file meant, not by the temporary name that could not be created
        if exc.errno is None or not exc.strerror:
            raise
        raise type(exc)(exc.errno, exc.strerror, str(path)) from None
    os.close(fd)
    return tmp


def publish(tmp: str, path: Path) -> None:
    """Give ``tmp`` ordinary permissions and rename it over ``path``."""
    _make_ordinary(tmp)
    os.replace(tmp, path)


def file_size_limit() -> int | None:
    """The largest file this process may write (bytes; the soft ``RLIMIT_FSIZE``, ``ulimit -f``), None if
    unlimited or unknown."""
    try:
        import resource
    except ImportError:  # not on a POSIX system
        return None
    soft = resource.getrlimit(resource.RLIMIT_FSIZE)[0]
    return None if soft == resource.RLIM_INFINITY else int(soft)


def _named(exc: OSError, path: Path, tmp: str, size: int) -> OSError:
    """``exc`` naming ``path`` (the file meant, not its temporary); a file too large (``EFBIG``) also says
    how large it was and the process's file-size limit, where one is set."""
    if exc.errno != errno.EFBIG:
        if exc.filename in (None, tmp) and exc.errno is not None and exc.strerror:  # else str() would lose it
            exc.filename = str(path)
        return exc
    limit = file_size_limit()
    why = f"{exc.strerror or exc}: {size} bytes"
    if limit is not None and size > limit:
        why += f", above this process's file-size limit of {limit} bytes (ulimit -f)"
    return type(exc)(exc.errno, why, str(path))


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` to a temporary file next to ``path``, fsync, then rename over ``path``; a symbolic link or
    anything but a regular file at ``path`` -> :class:`~workbench.core.files.UnsafePathError` naming it. A failed
    write (a full disk ``ENOSPC``, a file too large ``EFBIG``) removes the temporary file and raises the
    OSError naming ``path`` (:func:`_named`)."""
    path = Path(path)
    check_output_path(path)
    raw = data.encode() if isinstance(data, str) else data
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(raw)
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        if isinstance(exc, OSError):
            raise _named(exc, path, tmp, len(raw)) from None
        raise
    return path


def probe_directory(path: str | os.PathLike[str]) -> Path:
    """Make sure ``path`` is a directory this process can create files in (create it, write one byte into a
    probe file and delete it: a full disk lets a file be created but not written); any failure -> OSError
    naming the path and what blocks it."""
    p = Path(path)
    for parent in [p, *p.parents]:
        if parent.exists() and not parent.is_dir():
            raise NotADirectoryError(f"{p}: {parent} is a file, not a directory")
        if parent.exists():
            break
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe.", dir=p)
        try:  # one byte: a full disk still creates an empty file, it refuses the first block
            os.write(fd, b"\n")
            os.fsync(fd)
        finally:
            os.close(fd)
            os.unlink(probe)
    except OSError as exc:
        raise type(exc)(exc.errno, f"{p}: cannot write here ({exc.strerror or exc})") from None
    return p


def json_safe(v: Any, *, strict: bool = False) -> Any:
    """A JSON-safe copy: mappings -> dict (str keys), sequences/arrays -> list, numpy scalars -> Python,
    non-finite floats -> None. ``strict``: any other type raises ValueError (else it passes unchanged)."""
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (np.floating, float)):
        return float(v) if math.isfinite(float(v)) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, Mapping):
        return {str(k): json_safe(x, strict=strict) for k, x in v.items()}
    if isinstance(v, np.ndarray):
        return json_safe(v.tolist(), strict=strict)
    if isinstance(v, (list, tuple)) or (strict and isinstance(v, Sequence) and not isinstance(v, str)):
        return [json_safe(x, strict=strict) for x in v]
    if strict and not (v is None or isinstance(v, (str, int))):
        raise ValueError(f"value {v!r} of type {type(v).__name__} is not JSON-serialisable")
    return v


#: the largest JSON document read (bytes): a model or summary is at most a few MB
MAX_JSON_BYTES = 256 * 2**20
#: the deepest nesting of arrays and objects a JSON document read may have (the workbench writes <= 6)
MAX_JSON_DEPTH = 64


def check_input_file(path: str | os.PathLike[str], max_bytes: int, what: str = "file") -> int:
    """The size of ``path`` after checking that it is a regular file of at most ``max_bytes`` bytes
    (``files.open_input``: a FIFO or a device such as ``/dev/zero`` is refused before anything is read).
    ``FileNotFoundError`` for a missing file; ``ValueError`` naming the file, its kind or its size and the
    limit otherwise."""
    with open_input(path, max_bytes, what) as fh:
        return int(os.fstat(fh.fileno()).st_size)


_STRING = re.compile(r'"(?:[^"\\]|\\.)*"')


def json_depth(text: str) -> int:
    """The deepest nesting of arrays and objects in JSON text (brackets inside strings do not count);
    vectorised, linear in the length (the parser itself would recurse once per level)."""
    b = np.frombuffer(_STRING.sub("", text).encode("utf-8", "replace"), dtype=np.uint8)
    if b.size == 0:
        return 0
    step = np.isin(b, (ord("["), ord("{"))).astype(np.int64) - np.isin(b, (ord("]"), ord("}")))
    return int(max(0, np.cumsum(step).max()))


def read_json(path: str | os.PathLike[str], max_bytes: int = MAX_JSON_BYTES) -> Any:
    """Parse a JSON file (a regular file of at most ``max_bytes``, nested at most ``MAX_JSON_DEPTH``
    deep); unreadable, too large, too deep or malformed -> ValueError naming the file."""
    p = os.fspath(path)
    try:
        text = read_input_text(p, max_bytes, "a JSON document")
    except UnsafePathError:
        raise
    except (OSError, ValueError) as exc:
        raise ValueError(f"{p}: unreadable JSON ({type(exc).__name__}: {exc})") from None
    deepest = json_depth(text)
    if deepest > MAX_JSON_DEPTH:
        raise ValueError(f"{p}: JSON nested {deepest} levels deep, above the limit of {MAX_JSON_DEPTH}")
    try:
        return json.loads(text, object_pairs_hook=unique_keys)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ValueError(f"{p}: unreadable JSON ({type(exc).__name__}: {exc})") from None
    except DuplicateKeyError as exc:
        raise ValueError(f"{p}: {exc}") from None


class DuplicateKeyError(ValueError):
    """A JSON object names one key twice (``json`` keeps the last silently)."""


def unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """``object_pairs_hook`` of every JSON document the workbench reads: an object that names a key twice
    is refused (:class:`DuplicateKeyError` naming the key), never resolved to its last value."""
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise DuplicateKeyError(f"JSON object names the key {k!r} twice: refused (which one was meant?)")
        out[k] = v
    return out


def loads_json(text: str, what: str) -> Any:
    """``json.loads`` of ``text`` with duplicate keys refused; ValueError naming ``what`` (a file, a field)."""
    try:
        return json.loads(text, object_pairs_hook=unique_keys)
    except (json.JSONDecodeError, RecursionError, DuplicateKeyError) as exc:
        raise ValueError(f"{what}: unreadable JSON ({exc})") from None


def run_metadata(metadata: Mapping[str, Any]) -> dict[str, Any]:
    """The ``run`` block a model file carries (``save(path, metadata=...)``) as plain JSON values
    (:func:`json_safe`: numpy values as Python ones, non-finite floats as null, so the file reads back).

    Parameters
    ----------
    metadata
        The caller's mapping (string keys; values of JSON types or numpy values).

    Returns
    -------
    dict
        The JSON-safe copy.

    Raises
    ------
    ValueError
        Naming the key whose value is of no JSON type (an object, a set, ...), or when ``metadata`` is not
        a mapping.
    """
    if not isinstance(metadata, Mapping):
        raise ValueError(f"metadata must be a mapping of names to JSON values, got {type(metadata).__name__}")
    out = {}
    for k, v in metadata.items():
        try:
            out[str(k)] = json_safe(v, strict=True)
        except ValueError as exc:
            raise ValueError(f"metadata[{k!r}]: {exc}") from None
    return out


def _canonical_default(v: Any) -> Any:
    if isinstance(v, (np.ndarray, np.generic)):
        return v.tolist()
    raise TypeError(f"{type(v).__name__} is not JSON-serialisable")


def document_checksum(d: Mapping[str, Any]) -> str:
    """sha256 (hex) of a document's canonical JSON without its ``checksum`` key (sorted keys; floats by
    repr, so a parse/dump round trip gives the same text): any edit of the file changes it."""
    body = {k: v for k, v in d.items() if k != "checksum"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, default=_canonical_default).encode()).hexdigest()


def with_checksum(d: Mapping[str, Any]) -> dict[str, Any]:
    """A copy of ``d`` carrying ``checksum`` = :func:`document_checksum` of the rest."""
    out = {k: v for k, v in d.items() if k != "checksum"}
    out["checksum"] = document_checksum(out)
    return out


def verify_checksum(d: Any) -> str:
    """The checksum of ``d`` after checking it is present and matches; ValueError otherwise."""
    if not isinstance(d, Mapping):
        raise ValueError(f"not a JSON document (a {type(d).__name__})")
    if "checksum" not in d:
        raise ValueError("carries no checksum (written by an older version, or edited): refused")
    if not isinstance(d["checksum"], str) or document_checksum(d) != d["checksum"]:
        raise ValueError("does not match its checksum (corrupted or edited)")
    return d["checksum"]


def write_checked_json(path: str | os.PathLike[str], d: Mapping[str, Any], indent: int | None = 1) -> str:
    """Write ``d`` with its checksum (:func:`with_checksum`) atomically to ``path``; returns the checksum."""
    doc = with_checksum(d)
    atomic_write(path, json.dumps(doc, indent=indent, default=_canonical_default))
    return doc["checksum"]


def read_checked_json(path: str | os.PathLike[str], max_bytes: int = MAX_JSON_BYTES) -> dict[str, Any]:
    """:func:`read_json` of a document written by :func:`write_checked_json`; a missing or mismatching
    checksum -> ValueError naming the file."""
    d = read_json(path, max_bytes)
    try:
        verify_checksum(d)
    except ValueError as exc:
        raise ValueError(f"{os.fspath(path)}: {exc}") from None
    return d


def check_document(d: Any, kind: str, version: int) -> None:
    """A JSON document must carry ``kind`` and a ``version`` this build reads, else ValueError."""
    if not isinstance(d, Mapping) or d.get("kind") != kind:
        got = d.get("kind") if isinstance(d, Mapping) else type(d).__name__
        raise ValueError(f"not a {kind} document (kind={got!r})")
    if d.get("version") != version:
        raise ValueError(f"unsupported {kind} version {d.get('version')!r}; this build reads {version}")
