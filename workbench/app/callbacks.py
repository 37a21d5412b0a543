"""Hydra callbacks of the workbench (the only Hydra-specific glue besides schema.py).

``RunDirectoryCallback``: before a single run, before Hydra writes anything, makes ``output_dir`` (when
given) Hydra's run directory, claims the run directory (``claims.claim_directory``) and, where the directory already holds a run (or another live run holds
it), points Hydra's own record of this run (``.hydra/``, the log) at ``.wb-hydra.<id>/`` instead, so a
refused or failed re-run never rewrites the good run's ``.hydra/config.yaml``/``overrides.yaml``;
:func:`settle_hydra_record` moves it where the run's outputs went once the outcome is known.

``SweepCallback``: before a multirun, claims the sweep directory for this process (a second sweep into
it while the first lives is refused, :class:`SweepRefused`), moves results of an earlier sweep in the
same directory aside (``superseded/<time>/``: its jobs, outputs, ``multirun.yaml`` and id) so old and new
jobs never mix, and records the jobs Hydra's sweeper expands (so a killed sweep counts its missing jobs);
after it, aggregates the jobs into ``sweep.csv``, ``sweep.md`` and ``sweep.rrd``
(see :mod:`workbench.app.sweep_outputs`).

Hydra skips ``on_multirun_end`` when the sweep ends early (a job composition
error, a launcher error, a joblib worker killed, Ctrl-C): the sweep started is
remembered in this process, and :func:`finish_unfinished_sweep` (called by
``workbench.app.main`` on its way out, whatever happened) aggregates it then.
"""

from __future__ import annotations

import contextlib
import logging
import os
import secrets
import shutil
import sys
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from workbench.app import claims
from workbench.app.sweep_outputs import record_planned_jobs, write_sweep_outputs
from workbench.app.tuning import write_tuning_outputs
from workbench.core.files import MAX_TEXT_BYTES, read_input_text
from workbench.core.io import atomic_write
from workbench.runs import ConfigError
from workbench.runs.sweep import JOBS_FILE, SWEEP_ID

log = logging.getLogger("workbench.sweep")

_OUTPUTS = ("sweep.csv", "sweep.md", "sweep_runs.csv", "sweep.rrd")
#: what an earlier sweep leaves beside its job directories besides its outputs: Hydra's record of the
#: sweep and the sweep's id (moved with its jobs, so the superseded sweep stays one readable sweep)
_RECORDS = ("multirun.yaml", SWEEP_ID, JOBS_FILE)


def _superseded_dir(root: Path) -> Path:
    """A new ``root/superseded/<time>[-n]`` (two re-runs in one second get two directories)."""
    base = root / "superseded" / time.strftime("%Y%m%d-%H%M%S")
    base.parent.mkdir(parents=True, exist_ok=True)
    for n in range(1000):
        dest = base if n == 0 else base.with_name(f"{base.name}-{n}")
        try:
            dest.mkdir()
            return dest
        except FileExistsError:
            continue
    raise FileExistsError(f"{base}: 1000 superseded sweeps in one second")


def supersede(root: Path) -> Path | None:
    """Move an earlier sweep of ``root`` (its numbered job directories, sweep outputs, ``multirun.yaml`` and
    sweep id) into a new ``root/superseded/<time>``; None when there is none."""
    if not root.is_dir():
        return None
    old = [p for p in root.iterdir() if (p.is_dir() and p.name.isdigit()) or p.name in (*_OUTPUTS, *_RECORDS)]
    if not old:
        return None
    dest = _superseded_dir(root)
    for p in old:
        os.replace(p, dest / p.name)  # the same file system: a rename, nothing copied
    return dest


#: the sweep this process started and has not aggregated: {"dir", "recording"}
_PENDING: dict[str, Any] = {}
#: the directory of the last sweep this process started (its exit code is read from the jobs' summaries)
LAST_SWEEP: list[str] = []


#: the message of a settings search that found no valid point (the command exits 2), else empty
SEARCH_ERRORS: list[str] = []


def _aggregate(root: str, recording: bool, search: DictConfig | None = None) -> None:
    """The sweep's outputs (``sweep.csv``, ``sweep.md``, ``sweep.rrd``), or a settings search's (``tuning.md``,
    the tuned experiment file: ``workbench.app.tuning``) when ``search`` is its config."""
    try:
        if search is not None:
            files = write_tuning_outputs(root, search)
            print(read_input_text(files["tuning.md"], MAX_TEXT_BYTES, "settings search table"))
        else:
            files = write_sweep_outputs(root, recording=recording)
            # the aggregate, after the jobs' one-line results
            print(read_input_text(files["sweep.md"], MAX_TEXT_BYTES, "sweep table"))
        log.info("sweep aggregated: %s", ", ".join(str(p) for p in files.values()))
    except ConfigError as exc:  # a search without a valid point: one line, exit 2 (workbench.app.main)
        SEARCH_ERRORS.append(str(exc))
        print(f"error: {exc}", file=sys.stderr)
    except Exception as exc:
        log.error("sweep aggregation failed (%s); re-run: python experiments/aggregate.py %s", exc, root)
    except KeyboardInterrupt:  # Ctrl-C or SIGTERM: each table is whole (atomic), the set may not be
        log.error("sweep aggregation interrupted; re-run: python experiments/aggregate.py %s", root)
        raise


def finish_unfinished_sweep() -> Path | None:
    """Aggregate the sweep this process started when Hydra never called ``on_multirun_end``; give up the
    sweep directory's claim."""
    pending = dict(_PENDING)
    _PENDING.clear()
    try:
        if not pending or not Path(pending["dir"]).is_dir():
            return None
        log.warning("the sweep in %s ended early; aggregating the jobs it ran", pending["dir"])
        _aggregate(pending["dir"], pending["recording"], pending.get("search"))
        return Path(pending["dir"])
    finally:
        for root in LAST_SWEEP:
            claims.release_directory(root)


class SweepRefused(BaseException):
    """A sweep that must not start: another live sweep (or run) holds its directory, or the directory holds
    entries Hydra and the workbench cannot write safely (a ``multirun.yaml`` that is a link...). Raised by
    :meth:`SweepCallback.on_multirun_start` before anything is moved or written. A BaseException: Hydra turns
    an ``Exception`` raised by a callback into a warning and goes on (the second sweep would then move the
    first one's jobs aside and overwrite its id); ``workbench.app.main`` reports it in one line (exit 2)."""


def _claim_sweep_dir(root: Path) -> None:
    """Claim ``root`` for this sweep's process (``claims.claim_directory``; held until the sweep ends or the
    process does, a SIGKILL included), :class:`SweepRefused` when another live process holds it."""
    try:
        claims.claim_directory(root)
    except claims.DirectoryInUseError:
        try:
            holder = (root / claims.LOCK).read_text()[:32].strip() or "?"
        except OSError:
            holder = "?"
        raise SweepRefused(
            f"hydra.sweep.dir={root} is in use by another sweep (pid {holder}): nothing of this sweep was "
            "started; wait for it to finish or choose another hydra.sweep.dir"
        ) from None


def check_sweep_directory(root: Path) -> None:
    """:class:`SweepRefused` naming the entries of ``root`` that Hydra or the workbench would write through
    a link or into a shared file (``claims.unsafe_entries`` with ``claims.SWEEP_WRITTEN``)."""
    found = claims.unsafe_entries(root, claims.SWEEP_WRITTEN)
    if found:
        raise SweepRefused(
            f"sweep directory {root}: {'; '.join(found[:3])}: the workbench does not write through links or "
            "into shared files: remove them or choose another hydra.sweep.dir"
        )


class SweepCallback(Callback):
    """Claim, prepare and aggregate a multirun's sweep directory (``hydra.callbacks.sweep``; see the module
    docstring).

    Parameters
    ----------
    aggregate : bool
        Write the sweep's tables (or a settings search's outputs) when the sweep ends.
    recording : bool
        Also write ``sweep.rrd``, where ``tracking.enabled`` is set too.
    """

    def __init__(self, aggregate: bool = True, recording: bool = True) -> None:
        self.aggregate = aggregate
        self.recording = recording

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Before the jobs: refuse an unsafe or claimed sweep directory (:class:`SweepRefused`), claim it, move
        an earlier sweep aside, write a new sweep id, record the planned jobs and (when ``aggregate``)
        remember the sweep for :func:`finish_unfinished_sweep`."""
        from hydra.core.global_hydra import GlobalHydra

        root = Path(str(config.hydra.sweep.dir))
        check_sweep_directory(root)  # no link or shared file where Hydra and the workbench write
        _claim_sweep_dir(root)  # before anything is moved or written: a live sweep's files stay its own
        LAST_SWEEP[:] = [str(root)]
        moved = supersede(root)
        if moved is not None:
            log.warning("an earlier sweep's results in %s were moved to %s", root, moved)
        root.mkdir(parents=True, exist_ok=True)
        atomic_write(root / SWEEP_ID, secrets.token_hex(8))  # each job records it (sweep_id)
        loader = GlobalHydra.instance().config_loader() if GlobalHydra.instance().is_initialized() else None
        try:  # the jobs it should have: a killed sweep's missing ones are counted
            record_planned_jobs(root, config, loader)
        except Exception as exc:  # Hydra's sweeper refuses the same overrides in a moment, in its words
            log.warning("the sweep's jobs could not be listed (%s: %s)", type(exc).__name__, exc)
        if self.aggregate:
            search = config if config.get("tune") is not None else None
            _PENDING.update(dir=str(root), recording=self._recording(config), search=search)

    def _recording(self, config: DictConfig) -> bool:
        return bool(self.recording and config.tracking.enabled)

    def on_multirun_end(self, config: DictConfig, **kwargs: Any) -> None:
        """After the jobs: aggregate the sweep (when ``aggregate``) and give up the directory's claim."""
        _PENDING.clear()
        try:
            if self.aggregate:
                search = config if config.get("tune") is not None else None
                _aggregate(str(config.hydra.sweep.dir), self._recording(config), search)
        finally:
            claims.release_directory(str(config.hydra.sweep.dir))


#: Hydra's record of the current single run, when written aside: {"out": run directory, "pending": dir}
PENDING_RECORD: dict[str, Path] = {}
#: the current single run's directory and the ancestors this process created for it, deepest first
#: (``claims.missing_directories``), when it claimed a directory that did not exist: removed again by
#: :func:`discard_run_directory` when a configuration error refuses the run before computing
CREATED_RUN_DIRS: list[Path] = []


#: optional config groups whose choice names an experiment the user asked for (``optional experiment``
#: in conf/compare.yaml: Hydra skips a missing optional option silently)
OPTIONAL_GROUPS = ("experiment",)


def searchpath_dirs() -> list[Path]:
    """The directories of ``hydra.searchpath`` (``file://`` entries, e.g. a settings search's ``tuned/``): the
    config loader's own list of group options is built before that override applies."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return []
    paths = list(HydraConfig.get().get("searchpath") or [])
    return [Path(str(p)[len("file://") :]) for p in paths if str(p).startswith("file://")]


def check_optional_choices(choices: Any) -> None:
    """ConfigError naming ``<group>=<choice>`` and the available options when an optional default names
    an option that does not exist (``experiment=tinyy`` would otherwise run the full-size comparison).
    Called by the task first (Hydra turns an exception of a callback into a warning)."""
    from hydra.core.global_hydra import GlobalHydra

    choices = choices or {}
    if not GlobalHydra.instance().is_initialized():
        return
    loader = GlobalHydra.instance().config_loader()
    for group in OPTIONAL_GROUPS:
        choice = choices.get(group)
        if choice in (None, "null"):
            continue
        options = [o for o in loader.get_group_options(group) if not o.endswith("_schema")]
        options += [p.stem for d in searchpath_dirs() for p in (d / group).glob("*.yaml")]
        if choice not in options:
            raise ConfigError(f"{group}={choice}: no such {group}; available: {', '.join(sorted(options))}")


def follow_output_dir(config: DictConfig) -> None:
    """Point ``hydra.run.dir`` at the task's ``output_dir`` when one is given (Hydra makes the run directory
    after ``on_run_start``): Hydra's record of the run (``.hydra/``, the log) lies beside its outputs, where
    the run index reads it, instead of in an ``outputs/DATE/TIME`` directory of its own."""
    output_dir = OmegaConf.select(config, "output_dir", default=None)
    if not output_dir:
        return
    with read_write(config.hydra), open_dict(config.hydra):
        config.hydra.run.dir = str(output_dir)


class RunDirectoryCallback(Callback):
    """Claim ``hydra.run.dir`` before Hydra writes into it; keep Hydra's record of this run aside where
    the directory already holds a run or another live run holds it (see the module docstring)."""

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        """Before Hydra writes: follow ``output_dir``, claim the run directory (remembering the directories it
        created, :data:`CREATED_RUN_DIRS`) and, where it is taken, send Hydra's ``.hydra/`` and log to a
        ``.wb-hydra.<id>/`` directory instead (:data:`PENDING_RECORD`)."""
        PENDING_RECORD.clear()
        CREATED_RUN_DIRS.clear()
        follow_output_dir(config)
        out = Path(os.path.abspath(str(config.hydra.run.dir)))
        created = claims.missing_directories(out)
        try:
            if claims.claim_directory(out) and created:
                CREATED_RUN_DIRS[:] = created
            taken = (out / "summary.json").exists() or (out / ".hydra").exists() or bool(claims.unsafe_entries(out))
        except (claims.OutputExistsError, OSError):
            taken = True  # the task reports it (prepare_output_dir), in one line
        if not taken or config.hydra.output_subdir is None:
            return
        pending = out / f".wb-hydra.{os.getpid():x}{secrets.token_hex(2)}"
        try:
            pending.mkdir(parents=True, exist_ok=True)
        except OSError:  # the directory cannot be written: Hydra fails on it, reported in one line
            return
        with read_write(config.hydra), open_dict(config.hydra):
            config.hydra.output_subdir = pending.name
            handlers = OmegaConf.select(config, "hydra.job_logging.handlers") or {}
            if "file" in handlers and "filename" in handlers["file"]:
                config.hydra.job_logging.handlers.file.filename = str(pending / f"{config.hydra.job.name}.log")
        PENDING_RECORD.update(out=out, pending=pending)

    def on_run_end(self, config: DictConfig, **kwargs: Any) -> None:
        """Give up the run directory's claim."""
        claims.release_directory(os.path.abspath(str(config.hydra.run.dir)))


def discard_run_directory() -> bool:
    """Remove the current single run's directory when this process created it (:data:`CREATED_RUN_DIRS`) and
    the run was refused before computing: Hydra's record (``.hydra/``), its log (the file handler closed
    first), the lock, then the directory and the ancestors created with it while they are empty (a directory
    something else was written into stays). Returns whether it was removed."""
    created = list(CREATED_RUN_DIRS)
    CREATED_RUN_DIRS.clear()
    if not created:
        return False
    top = created[0]
    logs = []
    for logger in (logging.getLogger(), *(logging.getLogger(n) for n in logging.root.manager.loggerDict)):
        for h in list(getattr(logger, "handlers", ())):
            if isinstance(h, logging.FileHandler) and Path(h.baseFilename).parent == top:
                logger.removeHandler(h)
                h.close()
                logs.append(Path(h.baseFilename).name)
    return claims.remove_created(created, (".hydra", *dict.fromkeys(logs)))


def settle_hydra_record(outputs_in: Path | None) -> Path | None:
    """Move Hydra's record of this run (if it was written aside) to where this run's outputs went:
    ``outputs_in`` the run directory itself -> it replaces ``.hydra/`` and the log; another directory
    (``failed/<run>``, a rescue directory) -> ``<that>/.hydra``; None (refused before computing) ->
    ``refused/<time>-<pid>/.hydra``. Returns the record's new place."""
    if not PENDING_RECORD:
        return None
    out, pending = PENDING_RECORD.pop("out"), PENDING_RECORD.pop("pending")
    if not pending.is_dir():
        return None
    logs = [p for p in pending.iterdir() if p.suffix == ".log"]
    if outputs_in is not None and Path(outputs_in).resolve() == out.resolve():
        for log_file in logs:
            os.replace(log_file, out / log_file.name)
        old = out / f".wb-old.hydra.{secrets.token_hex(3)}"
        if (out / ".hydra").exists():
            os.replace(out / ".hydra", old)
        os.replace(pending, out / ".hydra")
        shutil.rmtree(old, ignore_errors=True)
        return out / ".hydra"
    dest = (
        Path(outputs_in)
        if outputs_in is not None
        else out / "refused" / f"{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}"
    )
    dest.mkdir(parents=True, exist_ok=True)
    for log_file in logs:
        os.replace(log_file, dest / log_file.name)
    with contextlib.suppress(OSError):
        shutil.rmtree(dest / ".hydra")
    os.replace(pending, dest / ".hydra")
    log.warning("this run's Hydra record is in %s (the run directory's own record was kept)", dest / ".hydra")
    return dest / ".hydra"
