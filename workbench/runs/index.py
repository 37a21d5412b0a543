"""The run index: every run and sweep job in one SQLite file (docs/design.md, "Run index").

The files of a run directory are the source of truth; the index is a cache of them that can always be
rebuilt (:meth:`RunIndex.rebuild`). Each row is derived by :func:`workbench.runs.records.run_record`.

Concurrency (runs in parallel, joblib/submitit jobs, a rebuild while runs finish): the file is in WAL mode;
every write is one ``BEGIN IMMEDIATE`` transaction, with SQLite's busy timeout and, past it, retries with
jittered back-off for :data:`RETRY_FOR_S`. A rebuild scans the directories inside its write transaction,
so a run that records itself meanwhile waits and is never lost.

Corruption: a file that is not a database, fails ``PRAGMA quick_check`` or lacks the index's tables is
never reused: it is moved aside (``runs.sqlite.corrupt-<time>``, under a file lock so that two processes
do not move each other's new index) and the index is rebuilt from the run directories.

The location: ``run_index`` of the run's config, else ``$WORKBENCH_RUN_INDEX``, else
``outputs/runs.sqlite``; ``off`` disables it (:func:`index_location`).
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import random
import sqlite3
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

from workbench.core.files import UnsafePathError, check_output_path, open_private_file
from workbench.core.io import file_size_limit
from workbench.runs.records import SUMMARY, RunRecord, hydra_keys, run_record

log = logging.getLogger("workbench.index")

ENV = "WORKBENCH_RUN_INDEX"
DEFAULT_INDEX = Path("outputs") / "runs.sqlite"
OFF = ("off", "none", "false", "no", "0")
SCHEMA_VERSION = "1"
BUSY_TIMEOUT_S = 30.0
RETRY_FOR_S = 120.0
#: directory names a rebuild does not descend into: earlier sweeps' jobs moved aside, the writers' own
#: staging sets
SKIP_DIRS = ("superseded",)

T = TypeVar("T")

_DDL = (
    "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)",
    """CREATE TABLE IF NOT EXISTS runs (
        ref TEXT PRIMARY KEY, path TEXT UNIQUE NOT NULL, run_id TEXT, time TEXT, status TEXT, error TEXT,
        git_commit TEXT, dirty INTEGER, data TEXT, data_file TEXT, data_fingerprint TEXT, sweep TEXT, job TEXT,
        choices TEXT, config TEXT, files TEXT, summary_mtime REAL, indexed_at TEXT, hydra TEXT)""",
    """CREATE TABLE IF NOT EXISTS pipelines (
        ref TEXT NOT NULL, pipeline TEXT NOT NULL, status TEXT, error TEXT, PRIMARY KEY (ref, pipeline))""",
    """CREATE TABLE IF NOT EXISTS metrics (
        ref TEXT NOT NULL, pipeline TEXT NOT NULL, set_name TEXT NOT NULL, metric TEXT NOT NULL, value REAL,
        PRIMARY KEY (ref, pipeline, set_name, metric))""",
    "CREATE INDEX IF NOT EXISTS metrics_by_name ON metrics (pipeline, set_name, metric, value)",
    "CREATE INDEX IF NOT EXISTS runs_by_time ON runs (time)",
)
TABLES = ("meta", "runs", "pipelines", "metrics")
RUN_COLUMNS = (
    "ref",
    "path",
    "run_id",
    "time",
    "status",
    "error",
    "git_commit",
    "dirty",
    "data",
    "data_file",
    "data_fingerprint",
    "sweep",
    "job",
    "choices",
    "config",
    "files",
    "summary_mtime",
)
#: a column added to ``runs`` after schema version 1 was written (``ALTER TABLE ... ADD COLUMN`` on opening an
#: earlier file: older builds read and write the table as before): the run's Hydra overrides and interpolated
#: keys (``RunRecord.overrides``, ``.derived``) as JSON; NULL in a row an earlier build wrote (read from its files)
HYDRA_COLUMN = "hydra"


class RunIndexError(ValueError):
    """The run index cannot be opened or written (named in the message)."""


class CorruptIndexError(RunIndexError):
    """The index file is not a sound run index (not a database, damaged, or another schema)."""


def index_location(setting: str | os.PathLike[str] | None = None) -> Path | None:
    """The index file: ``setting`` (the config's ``run_index``), else ``$WORKBENCH_RUN_INDEX``, else
    ``outputs/runs.sqlite``; None when the one chosen is ``off``."""
    chosen = setting if setting not in (None, "") else os.environ.get(ENV) or DEFAULT_INDEX
    if str(chosen).strip().lower() in OFF:
        return None
    return Path(chosen).expanduser()


def default_roots(index: Path) -> list[Path]:
    """Where a rebuild looks for runs by default: the index's directory (the outputs root) and the
    ``multirun`` directory beside it (Hydra's two default roots)."""
    index = Path(index).resolve()
    return [index.parent, index.parent.parent / "multirun"]


def _why(exc: BaseException) -> str:
    """SQLite's message, with the file-size limit where one is set and SQLite reports a failed write: under
    ``ulimit -f`` it says only "disk I/O error" (the write's EFBIG is not passed on)."""
    text = str(exc)
    limit = file_size_limit()
    if limit is not None and ("disk I/O error" in text or "disk is full" in text):
        text += f" (this process may write files of at most {limit} bytes: ulimit -f)"
    return text


def _busy(exc: sqlite3.OperationalError) -> bool:
    msg = str(exc).lower()
    return "locked" in msg or "busy" in msg


def retrying(fn: Callable[[], T], what: str) -> T:
    """``fn()``, retried with jittered back-off while SQLite reports the database busy or locked (beyond
    its own busy timeout), for :data:`RETRY_FOR_S` at most."""
    deadline = time.monotonic() + RETRY_FOR_S
    delay = 0.05
    while True:
        try:
            return fn()
        except sqlite3.OperationalError as exc:
            if not _busy(exc) or time.monotonic() > deadline:
                raise
            log.debug("%s: %s; retrying", what, exc)
            time.sleep(delay * random.uniform(0.5, 1.5))
            delay = min(2 * delay, 1.0)


@dataclass
class Recovery:
    """What happened to a corrupt index: why it was refused, where it went, how many runs were rebuilt."""

    reason: str
    moved_to: Path | None
    rebuilt: int
    roots: tuple[Path, ...]

    def message(self, path: Path) -> str:
        """One line for the log or the terminal: the index at ``path`` was corrupt, why, where it went and
        how many runs were rebuilt from which roots."""
        where = f"moved aside to {self.moved_to}" if self.moved_to else "removed"
        roots = ", ".join(str(r) for r in self.roots)
        return f"run index {path} was corrupt ({self.reason}): {where}; rebuilt from {roots} ({self.rebuilt} runs)"


@contextlib.contextmanager
def _file_lock(path: Path) -> Iterator[None]:
    """An exclusive advisory lock on ``<index>.lock`` (recovering a corrupt index)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    try:
        fd = open_private_file(f"{path}.lock", "run index lock file")  # never through a link
    except UnsafePathError as exc:
        raise RunIndexError(str(exc)) from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


class RunIndex:
    """An open run index (:func:`open_index`); a context manager that closes the connection."""

    def __init__(
        self, path: Path, con: sqlite3.Connection, recovery: Recovery | None = None, *, read_only: bool = False
    ):
        self.path = path
        self.con = con
        self.recovery = recovery
        #: opened read-only (its directory is not writable: a read-only file system): every write is refused
        self.read_only = read_only

    def __enter__(self) -> RunIndex:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def close(self) -> None:
        """Close the SQLite connection (the index is unusable afterwards)."""
        self.con.close()

    # -- writing ------------------------------------------------------------------------

    def _write(self, work: Callable[[sqlite3.Connection], T], what: str) -> T:
        if self.read_only:
            raise RunIndexError(
                f"run index {self.path} is read-only (its directory {self.path.parent} cannot be written: a "
                f"read-only file system?): cannot do {what}; give --index PATH (or $WORKBENCH_RUN_INDEX) elsewhere"
            )

        def attempt() -> T:
            self.con.execute("BEGIN IMMEDIATE")
            try:
                out = work(self.con)
            except BaseException:
                self.con.execute("ROLLBACK")
                raise
            self.con.execute("COMMIT")
            return out

        return retrying(attempt, what)

    def record(self, directory: str | os.PathLike[str]) -> RunRecord:
        """Insert or replace the row of the run in ``directory`` (ValueError naming the file when it holds
        no readable summary; RunIndexError when the index cannot be written)."""
        rec = run_record(directory)
        try:
            self._write(lambda con: _upsert(con, rec), f"recording {rec.path}")
        except sqlite3.Error as exc:
            raise RunIndexError(f"run index {self.path}: cannot record {rec.path}: {_why(exc)}") from exc
        return rec

    def rebuild(self, roots: Iterable[str | os.PathLike[str]] | None = None) -> tuple[int, list[str]]:
        """Replace every row by the runs found under ``roots`` (default :func:`default_roots`) and the runs
        already indexed elsewhere whose directories still exist. Returns (runs indexed, why other
        ``summary.json`` files were skipped)."""
        roots = [Path(r) for r in (roots if roots is not None else default_roots(self.path))]

        def work(con: sqlite3.Connection) -> tuple[int, list[str]]:
            known = [Path(p) for (p,) in con.execute("SELECT path FROM runs")]
            dirs = dict.fromkeys([*find_run_dirs(roots), *(p for p in known if (p / SUMMARY).is_file())])
            for table in ("runs", "pipelines", "metrics"):
                con.execute(f"DELETE FROM {table}")
            skipped, n = [], 0
            for d in dirs:
                try:
                    _upsert(con, run_record(d))
                    n += 1
                except (ValueError, OSError) as exc:
                    skipped.append(str(exc))
            return n, skipped

        try:
            return self._write(work, "rebuilding")
        except sqlite3.Error as exc:
            raise RunIndexError(f"run index {self.path}: cannot rebuild: {_why(exc)}") from exc

    def remove(self, refs: Sequence[str]) -> int:
        """Delete the rows of ``refs`` (the run directories are the caller's business)."""

        def work(con: sqlite3.Connection) -> int:
            for table in ("pipelines", "metrics", "runs"):
                con.executemany(f"DELETE FROM {table} WHERE ref = ?", [(r,) for r in refs])
            return len(refs)

        return self._write(work, "removing rows")

    # -- reading ------------------------------------------------------------------------

    def rows(self) -> list[dict[str, Any]]:
        """Every run as a dict: the ``runs`` columns (choices, config, files decoded), ``overrides`` and
        ``derived`` (:class:`~workbench.runs.records.RunRecord`), ``pipelines`` {name: {status, error}}
        and ``metrics`` {(pipeline, set, metric): value}; newest first."""
        con = self.con
        out: dict[str, dict[str, Any]] = {}
        names = [*RUN_COLUMNS, HYDRA_COLUMN] if _has_hydra_column(con) else list(RUN_COLUMNS)
        for r in con.execute(f"SELECT {', '.join(names)} FROM runs ORDER BY time DESC, path"):
            row = dict(zip(names, r))
            for k in ("choices", "config", "files"):
                row[k] = json.loads(row[k]) if row[k] else ({} if k != "files" else [])
            row["dirty"] = None if row["dirty"] is None else bool(row["dirty"])
            row.update(_hydra_fields(row.pop(HYDRA_COLUMN, None), row["path"]))
            row["pipelines"], row["metrics"] = {}, {}
            out[row["ref"]] = row
        for ref, p, status, error in con.execute("SELECT ref, pipeline, status, error FROM pipelines"):
            if ref in out:
                out[ref]["pipelines"][p] = {"status": status, "error": error}
        for ref, p, s, m, v in con.execute("SELECT ref, pipeline, set_name, metric, value FROM metrics"):
            if ref in out:
                out[ref]["metrics"][(p, s, m)] = v
        return list(out.values())


def _has_hydra_column(con: sqlite3.Connection) -> bool:
    return any(c[1] == HYDRA_COLUMN for c in con.execute("PRAGMA table_info(runs)"))


def _hydra_fields(text: str | None, path: str) -> dict[str, Any]:
    """``overrides`` and ``derived`` of a row from its :data:`HYDRA_COLUMN` (read from the run's Hydra
    record where an earlier build left the column empty)."""
    doc = json.loads(text) if text else None
    if not isinstance(doc, dict):
        overrides, derived = hydra_keys(path)
        return {"overrides": overrides, "derived": derived}
    return {"overrides": doc.get("overrides"), "derived": list(doc.get("derived") or [])}


def _upsert(con: sqlite3.Connection, rec: RunRecord) -> None:
    for table in ("pipelines", "metrics"):
        con.execute(f"DELETE FROM {table} WHERE ref = ?", (rec.ref,))
    con.execute("DELETE FROM runs WHERE ref = ? OR path = ?", (rec.ref, rec.path))
    values = [getattr(rec, c) for c in RUN_COLUMNS]
    for i, c in enumerate(RUN_COLUMNS):
        if c in ("choices", "config", "files"):
            values[i] = json.dumps(values[i], sort_keys=True, default=str)
        elif c == "dirty" and values[i] is not None:
            values[i] = int(values[i])
    marks = ", ".join("?" for _ in (*RUN_COLUMNS, 0, 0))
    hydra = json.dumps({"overrides": rec.overrides, "derived": rec.derived}, sort_keys=True)
    con.execute(
        f"INSERT INTO runs ({', '.join(RUN_COLUMNS)}, indexed_at, {HYDRA_COLUMN}) VALUES ({marks})",
        [*values, time.strftime("%Y-%m-%d %H:%M:%S"), hydra],
    )
    con.executemany(
        "INSERT INTO pipelines VALUES (?, ?, ?, ?)",
        [(rec.ref, p, e["status"], e["error"]) for p, e in rec.pipelines.items()],
    )
    con.executemany("INSERT OR REPLACE INTO metrics VALUES (?, ?, ?, ?, ?)", [(rec.ref, *m) for m in rec.metrics])


def find_run_dirs(roots: Iterable[Path]) -> list[Path]:
    """Every directory under ``roots`` that holds a ``summary.json`` (failed sets under ``failed/``
    included; earlier sweeps under ``superseded/`` and the writers' ``.wb-*`` sets excluded)."""
    found = []
    for root in roots:
        root = Path(root)
        if not root.is_dir():
            continue
        for dirpath, dirnames, filenames in os.walk(root):
            dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.startswith(".wb-"))
            if SUMMARY in filenames:
                found.append(Path(dirpath).resolve())
    return found


# -- opening ---------------------------------------------------------------------------


def check_index_files(path: Path) -> None:
    """RunIndexError naming the index file, its journal or lock when one is a symbolic link, a FIFO, a
    directory or a device (SQLite would write through the link or block on the FIFO)."""
    for suffix in ("", "-wal", "-shm", "-journal", ".lock"):
        try:
            check_output_path(f"{path}{suffix}", "run index")
        except UnsafePathError as exc:
            raise RunIndexError(f"run index: {exc}") from None


def _connect(path: Path) -> sqlite3.Connection:
    check_index_files(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        con = sqlite3.connect(str(path), timeout=BUSY_TIMEOUT_S, isolation_level=None)
    except (OSError, sqlite3.Error) as exc:
        raise RunIndexError(f"run index {path}: cannot open: {_why(exc)}") from exc
    con.execute(f"PRAGMA busy_timeout = {int(BUSY_TIMEOUT_S * 1000)}")
    return con


def _prepare(con: sqlite3.Connection) -> None:
    """WAL mode, the schema (created when the file is new), and the soundness checks: CorruptIndexError
    with the reason when the file is not a sound index of this version."""
    try:
        tables = {n for (n,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        check = con.execute("PRAGMA quick_check").fetchone()[0]
    except sqlite3.OperationalError as exc:
        if _busy(exc):
            raise
        raise CorruptIndexError(str(exc)) from exc
    except sqlite3.DatabaseError as exc:  # "file is not a database", "database disk image is malformed"
        raise CorruptIndexError(str(exc)) from exc
    if check != "ok":
        raise CorruptIndexError(f"quick_check: {check}")
    if tables and not set(TABLES) <= tables:
        raise CorruptIndexError(f"not a run index (tables: {', '.join(sorted(tables))})")
    retrying(lambda: con.execute("PRAGMA journal_mode = WAL").fetchone(), "WAL mode")
    con.execute("PRAGMA synchronous = NORMAL")
    if not tables:

        def create() -> None:
            con.execute("BEGIN IMMEDIATE")
            try:
                for ddl in _DDL:
                    con.execute(ddl)
                con.execute("INSERT OR IGNORE INTO meta VALUES ('schema_version', ?)", (SCHEMA_VERSION,))
            except BaseException:
                con.execute("ROLLBACK")
                raise
            con.execute("COMMIT")

        retrying(create, "creating the schema")
    version = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone()
    if version is None or version[0] != SCHEMA_VERSION:
        raise CorruptIndexError(f"schema version {version[0] if version else None!r}, expected {SCHEMA_VERSION}")
    if not _has_hydra_column(con):
        retrying(lambda: _add_hydra_column(con), "adding the hydra column")


def _add_hydra_column(con: sqlite3.Connection) -> None:
    """Add :data:`HYDRA_COLUMN` to an index an earlier build wrote (another process may have just done it)."""
    con.execute("BEGIN IMMEDIATE")
    try:
        if not _has_hydra_column(con):
            con.execute(f"ALTER TABLE runs ADD COLUMN {HYDRA_COLUMN} TEXT")
    except BaseException:
        con.execute("ROLLBACK")
        raise
    con.execute("COMMIT")


def _move_aside(path: Path) -> Path | None:
    aside = path.with_name(f"{path.name}.corrupt-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
    moved = None
    for suffix in ("", "-wal", "-shm"):
        src = Path(f"{path}{suffix}")
        with contextlib.suppress(FileNotFoundError):
            if suffix == "-shm":
                src.unlink()
            else:
                os.replace(src, f"{aside}{suffix}")
                moved = moved or aside
    return moved


def _open_checked(path: Path) -> RunIndex:
    con = _connect(path)
    try:
        retrying(lambda: _prepare(con), f"opening {path}")
    except BaseException:
        con.close()
        raise
    return RunIndex(path, con)


def _writable(path: Path) -> bool:
    """Whether the index at ``path`` can be written: its directory (for the journal and the lock file) and
    the file itself where it exists. A directory that does not exist yet counts as writable (it is created)."""
    parent = next((p for p in (path.parent, *path.parent.parents) if p.exists()), None)
    if parent is None or not os.access(parent, os.W_OK):
        return False
    return not path.exists() or os.access(path, os.W_OK)


def _open_read_only(path: Path) -> RunIndex:
    """The index at ``path`` opened read-only and immutable (no journal, no lock file: nothing is written
    beside it); RunIndexError saying why when it is missing, empty or corrupt -- it cannot be rebuilt here."""
    where = f"run index {path} is on a read-only file system (or in a directory that cannot be written)"
    if not path.is_file():
        raise RunIndexError(f"{where} and does not exist: give --index PATH (or $WORKBENCH_RUN_INDEX) elsewhere")
    try:
        con = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro&immutable=1", uri=True, isolation_level=None)
        tables = {n for (n,) in con.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        version = con.execute("SELECT value FROM meta WHERE key = 'schema_version'").fetchone() if tables else None
    except sqlite3.Error as exc:
        raise RunIndexError(f"{where} and cannot be read ({exc}): it cannot be rebuilt here") from exc
    if not set(TABLES) <= tables or version is None or version[0] != SCHEMA_VERSION:
        con.close()
        raise RunIndexError(
            f"{where} and is not a run index of this version (empty, or written by another version): "
            "it cannot be rebuilt here; `runs index --rebuild --index PATH` writes one elsewhere"
        )
    return RunIndex(path, con, read_only=True)


def open_index(path: str | os.PathLike[str], roots: Iterable[str | os.PathLike[str]] | None = None) -> RunIndex:
    """Open (create) the index at ``path``. A corrupt file is moved aside and the index rebuilt from
    ``roots`` (default :func:`default_roots`); ``RunIndex.recovery`` then says so (the caller reports it).
    RunIndexError when the file cannot be opened or written at all."""
    path = Path(path)
    if not _writable(path):
        return _open_read_only(path)
    try:
        return _open_checked(path)
    except CorruptIndexError as first:
        reason = str(first)
    except sqlite3.Error as exc:
        raise RunIndexError(f"run index {path}: {_why(exc)}") from exc
    with _file_lock(path):
        try:  # another process may have recovered it meanwhile
            return _open_checked(path)
        except CorruptIndexError:
            pass
        moved = _move_aside(path)
        idx = _open_checked(path)
        roots_used = tuple(Path(r) for r in (roots if roots is not None else default_roots(path)))
        n, _ = idx.rebuild(roots_used)
        idx.recovery = Recovery(reason, moved, n, roots_used)
        return idx


def record_run(directory: str | os.PathLike[str], setting: str | None = None) -> str | None:
    """Record the finished (or failed) run in ``directory`` in the index that ``setting`` names
    (:func:`index_location`). Never raises an Exception: an index that cannot be written is logged and its
    reason returned, and the run goes on (its files are complete; ``runs index --rebuild`` adds it later)."""
    try:
        path = index_location(setting)
        if path is None:
            return None
        with open_index(path) as idx:
            if idx.recovery is not None:
                log.error("%s", idx.recovery.message(path))
            idx.record(directory)
        return None
    except Exception as exc:
        why = (
            f"run index not updated ({type(exc).__name__}: {exc}); the run's files are complete "
            "(`python experiments/runs.py index --rebuild` adds it later)"
        )
        log.warning("%s", why)
        return why
