"""Files and documents: atomic writes, JSON-safe conversion, versioned JSON documents.

Every output file of the workbench is written with :func:`atomic_write` (temporary file in the same
directory, fsync, rename), so a crash leaves the old file or the new one, never a torn one.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np


def _make_ordinary(path: str) -> None:
    """mkstemp creates 0600; outputs are ordinary files (0666 less the umask)."""
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(path, 0o666 & ~umask)


def temporary_path(path: Path, suffix: str = "") -> str:
    """A new empty file ``.<name>.XXXX<suffix>`` next to ``path`` (same file system, so rename is atomic)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    os.close(fd)
    return tmp


def publish(tmp: str, path: Path) -> None:
    """Give ``tmp`` ordinary permissions and rename it over ``path``."""
    _make_ordinary(tmp)
    os.replace(tmp, path)


def atomic_write(path: str | os.PathLike[str], data: str | bytes) -> Path:
    """Write ``data`` to a temporary file next to ``path``, fsync, then rename over ``path``."""
    path = Path(path)
    tmp = temporary_path(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data.encode() if isinstance(data, str) else data)
            fh.flush()
            os.fsync(fh.fileno())
        publish(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    return path


def probe_directory(path: str | os.PathLike[str]) -> Path:
    """Make sure ``path`` is a directory this process can create files in (create it, write and delete
    a probe file); any failure -> OSError naming the path and what blocks it."""
    p = Path(path)
    for parent in [p, *p.parents]:
        if parent.exists() and not parent.is_dir():
            raise NotADirectoryError(f"{p}: {parent} is a file, not a directory")
        if parent.exists():
            break
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".probe.", dir=p)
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


def read_json(path: str | os.PathLike[str]) -> Any:
    """Parse a JSON file; unreadable or malformed -> ValueError naming the file."""
    p = os.fspath(path)
    try:
        with open(p, encoding="utf-8") as fh:
            return json.load(fh)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{p}: unreadable JSON ({type(exc).__name__}: {exc})") from None


def check_document(d: Any, kind: str, version: int) -> None:
    """A JSON document must carry ``kind`` and a ``version`` this build reads, else ValueError."""
    if not isinstance(d, Mapping) or d.get("kind") != kind:
        got = d.get("kind") if isinstance(d, Mapping) else type(d).__name__
        raise ValueError(f"not a {kind} document (kind={got!r})")
    if d.get("version") != version:
        raise ValueError(f"unsupported {kind} version {d.get('version')!r}; this build reads {version}")
