"""The application: a composed Hydra config in, outputs on disk (the ``experiments/*.py`` entry points).

- :func:`run`: the comparison (``conf/compare.yaml``): config -> objects -> ``workbench.runs.run``
  -> ``summary.json``, ``summary.md``, ``models/``, ``recording.rrd`` in the run's output directory;
- :func:`compare_main`, :func:`bounding_structure_main`, :func:`aggregate_main`: the command lines.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import errno
import functools
import json
import logging
import math
import os
import re
import secrets
import sys
import time
import traceback
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from workbench.app import callbacks, claims, outputs, reproduction, tuning
from workbench.app.config import CONF, moved_to, plain, to_run_spec, tracking_options
from workbench.app.entry import ctrl_c_received
from workbench.app.outputs import prepare_output_dir, write_outputs
from workbench.app.overrides import quote_channel_expressions
from workbench.app.schema import TARGETS, register
from workbench.app.sweep_outputs import sweep_table, write_sweep_outputs
from workbench.core.allocator import keep_freed_memory
from workbench.core.files import MAX_TEXT_BYTES, read_input_text
from workbench.core.interrupts import EXIT_STATUSES, exit_status, sigterm_as_interrupt, terminated, terminated_by
from workbench.core.io import atomic_write, file_size_limit, read_json
from workbench.runs import ConfigError, Report, config_hash
from workbench.runs import run as run_experiment
from workbench.runs.environment import environment
from workbench.runs.index import record_run
from workbench.runs.summary import make_summary
from workbench.runs.sweep import job_line, read_sweep_id
from workbench.tracking import TrackingOptions

log = logging.getLogger("workbench.runs")


def hydra_output_dir() -> str | None:
    """Hydra's run directory when called under ``@hydra.main``, else None."""
    try:
        return HydraConfig.get().runtime.output_dir if HydraConfig.initialized() else None
    except ValueError:
        return None


def _sweep_id() -> str | None:
    """The id of the sweep this job belongs to (``runs.sweep.SWEEP_ID`` in the sweep directory)."""
    try:
        if not HydraConfig.initialized() or str(HydraConfig.get().mode) != "RunMode.MULTIRUN":
            return None
        return read_sweep_id(HydraConfig.get().sweep.dir)
    except ValueError:
        return None


def default_output_dir() -> Path:
    """``outputs/DATE/TIME-<random>``: a directory of its own for a run outside Hydra (like ``hydra.run.dir``)."""
    return Path("outputs") / time.strftime("%Y-%m-%d") / f"{time.strftime('%H-%M-%S')}-{secrets.token_hex(3)}"


def run(cfg: Any, output_dir: str | os.PathLike[str] | None = None, *, refuse_config_errors: bool = False) -> Report:
    """Run the comparison described by ``cfg`` (the composed ``conf/compare.yaml``) and write its outputs.

    The output directory is checked before anything is computed (``outputs.prepare_output_dir``: a
    directory holding another run's outputs needs ``overwrite=true``; a blocked location raises
    :class:`~workbench.app.outputs.OutputLocationError`). A KeyboardInterrupt during the fits is raised
    again once the finished pipelines are written (``summary["interrupted"]``).

    A configuration mistake found before computing (``report.error``: a setting, an unknown pipeline, a data
    key or CSV column) is written as a failed run's summary; with ``refuse_config_errors`` (the command line's
    single run) it is a :class:`~workbench.runs.ConfigError` instead, and the output directory is left
    as it was (one this call created is removed again, nothing is indexed).
    """
    spec = to_run_spec(cfg)
    out = Path(output_dir or spec.config.get("output_dir") or hydra_output_dir() or default_output_dir())
    try:
        tracking = tracking_options(cfg)
    except ConfigError:  # already in spec.error: the run records it without computing
        tracking = TrackingOptions(enabled=False)
    held_before = claims.holds(out)
    created = claims.missing_directories(out)
    try:
        prepare_output_dir(out, tracking, overwrite=bool(spec.config.get("overwrite", False)))
        written: dict[str, str] = {}  # the models already in out/partial/ (each written once)
        spec.on_pipeline_done = lambda partial: outputs.write_partial(partial, out, written)
        report = run_experiment(spec)
        if refuse_config_errors and report.error is not None and not report.runs:
            raise ConfigError(report.error)
        sweep_id = _sweep_id()
        if sweep_id is not None:
            report.summary["sweep_id"] = sweep_id
        write_outputs(report, out, tracking)
    except ConfigError:
        if refuse_config_errors and not held_before:  # this call's directories only (Hydra's: its callback's)
            claims.remove_created(created)
        raise
    finally:
        if not held_before:  # claimed here (not by the Hydra callback): given up when the set is written
            claims.release_directory(out)
    if report.output_dir is not None:  # None: no set could be written anywhere (summary["output_error"])
        record_run(report.output_dir, spec.config.get("run_index"))  # never fails the run: logs why it could not
    if report.summary.get("interrupted"):
        where = report.output_dir or f"no directory ({report.summary.get('output_error')})"
        raise KeyboardInterrupt(f"{report.summary['interrupted']}; finished results in {where}")
    return report


class ExitStatus:
    """The exit code of one command, reported by its tasks: ``hydra.main`` discards a task's return value,
    so :func:`_hydra_main` hands each task this object and exits with :attr:`code` (the worst reported)."""

    def __init__(self) -> None:
        self.code = 0

    def report(self, code: int) -> None:
        """Keep the worse of ``code`` and the code so far (0 ok, 1 a failed pipeline or job, 2 a mistake)."""
        self.code = max(self.code, int(code))

    def interrupted(self, code: int) -> None:
        """An interruption's code (130, or 128 + the signal) replaces whatever was reported before it."""
        self.code = int(code)


def failure_summary(cfg: Any, exc: BaseException) -> dict[str, Any]:
    """A ``summary.json`` for a job that raised before producing a report (a sweep's failure row)."""
    config = plain(cfg) if cfg is not None else {}
    summary = make_summary(
        config,
        None,
        {},
        f"{config_hash(config)}-s{config.get('seed', 0)}",
        environment(),
        f"{type(exc).__name__}: {exc}",
    )
    summary["exception"] = type(exc).__name__  # an error of the code or the system, not of the configuration
    summary["traceback"] = "".join(traceback.format_exception(exc))  # for the developer; not printed
    sweep_id = _sweep_id()
    if sweep_id is not None:  # as for a job's report (run): the sweep collects only its own jobs
        summary["sweep_id"] = sweep_id
    return summary


def exit_code(summary: Mapping[str, Any] | None) -> int:
    """The exit code a run's summary stands for: 0 ok, 2 configuration error, 130 interrupted, 1 other
    failure (a pipeline, an exception; no summary at all)."""
    if not summary:
        return 1
    if summary.get("status") == "ok":
        return 0
    if summary.get("status") == "interrupted":
        return 130
    return 2 if summary.get("error") and not summary.get("exception") else 1


def sweep_exit_code(root: str | os.PathLike[str]) -> int:
    """The worst :func:`exit_code` over a sweep's jobs (jobs run in other processes under joblib & co.)."""
    try:
        rows = sweep_table(root).rows
    except ValueError:
        return 1
    return max((exit_code(r.summary) for r in rows), default=1)


def _sweep_job() -> str | None:
    """The job number when running as one job of a Hydra multirun, else None."""
    try:
        if not HydraConfig.initialized():
            return None
        hc = HydraConfig.get()
        return str(hc.job.num) if str(hc.mode) == "RunMode.MULTIRUN" else None
    except (ValueError, AttributeError):
        return None


def _error(message: str) -> None:
    print(f"error: {message}", file=sys.stderr)


def _failure_dir(out: Path) -> Path:
    """Where a run that raised writes its failure summary: ``out``, or ``out/failed/<run>`` when ``out``
    holds a good run's outputs (they are kept, as for a failed pipeline)."""
    try:
        good = read_json(out / "summary.json").get("status") == "ok"
    except (OSError, ValueError, AttributeError):
        good = False
    if not good:
        return out
    return out / "failed" / f"exception-{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(2)}"


def _run_dir(cfg: DictConfig) -> Path:
    """The run directory of the command line's run (``output_dir``, else Hydra's)."""
    return Path(plain(cfg).get("output_dir") or hydra_output_dir() or default_output_dir())


def _search_trial(cfg: DictConfig, status: ExitStatus) -> float:
    """One trial of a settings search (``experiment=tune``): its objective for Optuna, ``inf`` when it failed
    (a failed trial is a bad point of the search space, never a reason to stop the search)."""
    job, out = _sweep_job(), hydra_output_dir()
    if job is None or out is None:
        callbacks.discard_run_directory()  # refused before computing: no run directory left
        _error("tune: a settings search runs as a multirun: python experiments/compare.py -m experiment=tune")
        status.report(2)
        return math.inf
    try:
        value = tuning.run_trial(cfg, Path(out), run)
    except ConfigError as exc:
        _error(str(exc))
        status.report(2)
        return math.inf
    except Exception as exc:
        log.error("trial %s failed: %s: %s", job, type(exc).__name__, exc)
        return math.inf
    print(f"job {job}: validation free-run RRSE {value:.4g} (mean over the realizations); outputs: {out}")
    return value


def _compare(cfg: DictConfig, status: ExitStatus) -> float | None:
    """The task of ``experiments/compare.py`` (one job of a sweep): never raises an Exception, so that a
    sweep always reaches its aggregation; a job that fails leaves a summary with its message. Hydra's
    record of a run written aside (``callbacks.RunDirectoryCallback``) goes where its outputs went.
    A trial of a settings search returns its objective (:func:`_search_trial`)."""
    out = None
    try:
        if HydraConfig.initialized():
            callbacks.check_optional_choices(HydraConfig.get().runtime.choices)
        if cfg.get("tune") is not None:
            return _search_trial(cfg, status)
        report = run(cfg, refuse_config_errors=_sweep_job() is None)  # a sweep's failed job stays a row
    except ConfigError as exc:  # before computing: bad setting or output location; one line, no directory left
        callbacks.settle_hydra_record(None)
        callbacks.discard_run_directory()
        _error(str(exc))
        status.report(2)
        return
    except Exception as exc:
        out = _run_dir(cfg)
        log.error("run failed: %s: %s", type(exc).__name__, exc)
        where = _failure_dir(out)
        try:
            where.mkdir(parents=True, exist_ok=True)
            atomic_write(where / "summary.json", json.dumps(failure_summary(cfg, exc), indent=2))
            recorded = f"failure recorded in {where / 'summary.json'}"
            record_run(where, plain(cfg).get("run_index"))
        except OSError as write_exc:
            log.error("could not write a failure summary into %s: %s", where, write_exc)
            recorded = f"no failure summary could be written into {where}: {write_exc}"
        callbacks.settle_hydra_record(where)
        _error(f"{type(exc).__name__}: {exc} ({recorded})")
        status.report(1)
        return
    written = report.output_dir is not None  # else no set could be written anywhere: output_error says why
    callbacks.settle_hydra_record(report.output_dir if written else _failure_dir(_run_dir(cfg)))
    job = _sweep_job()
    shown = report.output_dir if written else "none written (see the error below)"
    if job is None:
        print(report.summary_markdown)
        print(f"outputs: {shown}")
    else:  # a sweep: one line per job (the full summary is in the job's summary.md), the aggregate at the end
        print(f"job {job}: {job_line(report.summary)}; outputs: {shown}")
    if report.error:  # a configuration mistake: one line, no traceback
        _error(report.error)
    if report.summary.get("output_error"):
        _error(report.summary["output_error"])
    if report.summary.get("recording_error"):
        _error(f"recording: {report.summary['recording_error']}")
    status.report(2 if report.error else (1 if report.failed else 0))
    return None


#: launchers whose Hydra plugin comes with an extra of this package (``pyproject.toml``)
LAUNCHER_EXTRAS = {"joblib": "joblib", "submitit_local": "submitit", "submitit_slurm": "submitit", "slurm": "submitit",
                   "ray": "ray", "ray_local": "ray"}  # fmt: skip


def _one_line(text: str) -> str:
    """Hydra's multi-line messages (a list of available options) on one line, schemas left out."""
    lines = [x.strip() for x in text.strip().splitlines() if x.strip()]
    if len(lines) > 1 and lines[1].startswith("Available options"):
        opts = [
            x for x in lines[2:] if not x.endswith("_schema") and "provider=" not in x and x != "Config search path:"
        ]
        return f"{lines[0]}; available options: {', '.join(opts)}"
    return lines[0] if lines else ""


#: sweepers whose Hydra plugin comes with an extra of this package
SWEEPER_EXTRAS = {"optuna": "tune"}


def _launcher_hint(message: str) -> str:
    """An install hint when the missing option is a launcher or sweeper whose plugin comes with an extra."""
    for kind, extras in (("launcher", LAUNCHER_EXTRAS), ("sweeper", SWEEPER_EXTRAS)):
        for name, extra in extras.items():
            if f"hydra/{kind}/{name}'" in message:
                return f" (the {name} {kind} needs its extra: pip install -e '.[{extra}]')"
    return ""


#: a placeholder of OmegaConf's message templates ($VALUE, $VALUE_TYPE, $KEY, $FULL_KEY, ...)
_TEMPLATE = re.compile(r"\$[A-Z][A-Z_]+")


#: exception types that are a user's mistake wherever Hydra raises them (composition, overrides, the run
#: directory): one line on stderr, exit 2
def _user_error(exc: BaseException) -> str | None:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    chain, e = [], exc
    while e is not None and e not in chain:
        chain.append(e)
        e = e.__cause__ or e.__context__
    root = chain[-1]
    if any(isinstance(x, (HydraException, OmegaConfBaseException, ConfigError)) for x in chain):
        # before OSError: Hydra's MissingConfigException (an unknown group option) is an IOError too
        overriding = any(str(x).startswith("Could not override") for x in chain)
        unknown = next((m for m in map(_unknown_key, chain) if m), None) if overriding else None
        if unknown is not None:
            return unknown
        # OmegaConf's chain repeats its message as the unfilled template ("Value '$VALUE' of type
        # '$VALUE_TYPE' ..."): left out, the filled one names the value
        every = [_one_line(str(x)) for x in chain if str(x).strip()]
        lines = [ln for ln in every if not _TEMPLATE.search(ln)] or every
        message = "; ".join(dict.fromkeys(lines))
        return message + _launcher_hint(message)
    first_os_error = next((x for x in chain if isinstance(x, OSError)), None)
    if first_os_error is not None and isinstance(root, OSError):
        return f"cannot write Hydra's run directory or log: {_os_error_text(first_os_error)}"
    return None


def _unknown_key(exc: BaseException) -> str | None:
    """For an override of a key the schema lacks (OmegaConf's ``ConfigAttributeError``/``ConfigKeyError``
    at composition: ``data.output_nosie=0.1``): one line naming the key and the keys its group allows, the
    closest matches first; None for any other error."""
    from omegaconf.errors import ConfigAttributeError, ConfigKeyError

    if not isinstance(exc, (ConfigAttributeError, ConfigKeyError)) or not getattr(exc, "full_key", None):
        return None
    key, full = str(exc.key), str(exc.full_key)
    parent = exc.parent_node
    allowed = [str(k) for k in parent.keys()] if parent is not None and hasattr(parent, "keys") else []
    allowed = [k for k in allowed if not k.startswith("_")]
    if not allowed:
        return None
    close = difflib.get_close_matches(key, allowed, n=3, cutoff=0.6)
    group = full.rsplit(".", 1)[0] if "." in full else "the config"
    hint = f" (did you mean {' or '.join(close)}?)" if close else ""
    moved = _moved_key(parent, key, group)
    if moved:
        return f"Could not override '{full}': {group} has no key '{key}'{moved}; allowed keys of {group}: {', '.join(allowed)}"
    ordered = [*close, *sorted(k for k in allowed if k not in close)]
    return (
        f"Could not override '{full}': {group} has no key '{key}'{hint}; allowed keys of {group}: {', '.join(ordered)}"
    )


def _moved_key(parent: Any, key: str, group: str) -> str:
    """`` (moved to GROUP.PART.FIELD)`` when ``parent`` is a node whose ``_target_`` class moved ``key`` into a part
    (``data.transient`` -> ``data.simulation.transient``, :func:`workbench.app.config.moved_to`), else ``""``."""
    try:
        target = parent.get("_target_") if parent is not None and hasattr(parent, "get") else None
    except Exception:  # an OmegaConf node that cannot answer: no hint
        return ""
    cls = TARGETS.get(str(target)) if isinstance(target, str) else None
    return moved_to(cls, key, group) if cls is not None else ""


def _os_error_text(exc: OSError) -> str:
    """The OSError that stopped the write (the outermost: ``mkdir(parents=True)`` raises "Read-only file
    system" for the first directory it could not create while handling the "No such file" of the deeper
    ones), with the working directory for a relative path."""
    name = exc.filename
    text = str(exc)
    if exc.errno == errno.EFBIG:  # Hydra's log or record: the limit is this process's, not the disk's
        limit = file_size_limit()
        text += f" (this process may write files of at most {limit} bytes: ulimit -f)" if limit is not None else ""
    if isinstance(name, str) and not os.path.isabs(name):
        return f"{text} (in the working directory {os.getcwd()})"
    return text


def _interrupted(exc: BaseException, status: ExitStatus) -> None:
    """One line for Ctrl-C, SIGTERM or SIGHUP and its exit code (130, 143, 129)."""
    how = f"terminated ({terminated_by()})" if terminated() else "interrupted"
    text = str(exc).replace(f" ({terminated_by()})", "") if terminated() else str(exc)  # said once, in front
    own = f"terminated by {terminated_by()}"  # the signal's own message: said already
    print(f"{how}{': ' + text if text and text != own else ''}", file=sys.stderr)
    status.interrupted(exit_status() if terminated() else 130)


def _finish(status: ExitStatus) -> None:
    """What ``_hydra_main`` does on its way out, whatever happened: a sweep that ended early is aggregated
    (a Ctrl-C or SIGTERM there stops only the aggregation, reported in one line)."""
    try:
        callbacks.finish_unfinished_sweep()
    except KeyboardInterrupt as exc:
        _interrupted(exc, status)
    if callbacks.SEARCH_ERRORS:  # a settings search without a valid point
        status.report(2)
    elif (
        callbacks.LAST_SWEEP
        and status.code not in (130, *EXIT_STATUSES)
        and not (Path(callbacks.LAST_SWEEP[0]) / "tuning.md").exists()
    ):
        status.report(sweep_exit_code(callbacks.LAST_SWEEP[0]))


def _hydra_main(config_name: str, task: Any) -> int:
    """``hydra.main`` with Hydra's own error printing replaced: a user mistake Hydra raises (composition,
    an unwritable run directory) is one line on stderr and exit 2; Ctrl-C is one line and exit 130, SIGTERM
    the same path (``workbench.core.interrupts``: every process the run started is ended) and exit 143; a
    sweep into a directory another live sweep holds is refused in one line (exit 2); a sweep that ends
    early (a launcher error, a worker killed) still aggregates what its jobs left. ``task(cfg, status)``
    reports its exit code to ``status`` (:class:`ExitStatus`); returns the command's exit code."""
    keep_freed_memory()  # large temporary arrays from the C heap, not a fresh mmap each (workbench.core.allocator)
    sys.argv[1:] = quote_channel_expressions(sys.argv[1:])  # data.inputs=[E,v,sign(v)] as a user writes it
    status = ExitStatus()

    @functools.wraps(task)
    def job(cfg: DictConfig) -> Any:
        return task(cfg, status)

    full = os.environ.get("HYDRA_FULL_ERROR") == "1"  # the user asked for Hydra's full tracebacks
    with sigterm_as_interrupt():
        try:
            with hydra_full_error():  # the exceptions reach us instead of Hydra's printer
                hydra.main(config_path=CONF, config_name=config_name, version_base="1.3")(job)()
        except KeyboardInterrupt as exc:
            _interrupted(exc, status)
        except callbacks.SweepRefused as exc:
            _error(str(exc))
            status.report(2)
        except Exception as exc:
            if interrupted_by_ctrl_c(exc) or ctrl_c_received():  # Ctrl-C inside a library's cleanup, which raised
                # its own error on top (OmegaConf re-raises without the chain that would show it)
                _interrupted(KeyboardInterrupt(), status)
                return status.code
            message = None if full else _user_error(exc)
            if message is None:
                raise
            _error(message)
            status.report(2)
        finally:
            _finish(status)
    return status.code


def interrupted_by_ctrl_c(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a KeyboardInterrupt was being handled (its ``__context__``/``__cause__``
    chain holds one): a Ctrl-C during Hydra's composition can end in OmegaConf's ``flag_override`` cleanup
    raising ``AttributeError`` on a half-built node, which is the interruption, not a bug to show."""
    seen: set[int] = set()
    e: BaseException | None = exc
    while e is not None and id(e) not in seen:
        if isinstance(e, KeyboardInterrupt):
            return True
        seen.add(id(e))
        e = e.__cause__ or e.__context__
    return False


@contextlib.contextmanager
def hydra_full_error() -> Iterator[None]:
    """``HYDRA_FULL_ERROR=1`` while Hydra runs (its ``run_and_report`` then raises instead of printing), the
    variable's former value (or its absence) restored afterwards."""
    before = os.environ.get("HYDRA_FULL_ERROR")
    os.environ["HYDRA_FULL_ERROR"] = "1"
    try:
        yield
    finally:
        if before is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = before


def compare_main() -> None:
    """``python experiments/compare.py [overrides]``: the side-by-side comparison (exit 2: config error,
    1: a pipeline or a job failed, 130: interrupted)."""
    register()
    sys.exit(_hydra_main("compare", _compare))


def _bounding_structure(cfg: DictConfig, status: ExitStatus) -> None:
    """The task of ``experiments/bounding_structure.py``: a configuration mistake is one line and exit 2."""
    try:
        summary = reproduction.run(cfg, hydra_output_dir())
    except ConfigError as exc:
        _error(str(exc))
        status.report(2)
        return
    print(summary["markdown"])
    print(f"outputs: {summary['output_dir']}")


def bounding_structure_main() -> None:
    """``python experiments/bounding_structure.py``: the paper's examples and its model (19)."""
    register()
    sys.exit(_hydra_main("bounding_structure", _bounding_structure))


def aggregate_main(argv: list[str] | None = None) -> int:
    """``python experiments/aggregate.py multirun/DATE/TIME [--no-recording]``."""
    ap = argparse.ArgumentParser(description="Aggregate a multirun directory into sweep.csv, sweep.md, sweep.rrd")
    ap.add_argument("root", help="a multirun directory (holding 0/, 1/, ...)")
    ap.add_argument("--no-recording", action="store_true", help="skip sweep.rrd")
    args = ap.parse_args(argv)
    try:
        files = write_sweep_outputs(args.root, recording=not args.no_recording)
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(read_input_text(files["sweep.md"], MAX_TEXT_BYTES, "sweep table"))
    for name, path in files.items():
        print(f"{name}: {path}")
    return 0
