"""A run's output set: ``summary.json``, ``summary.md``, ``models/<pipeline>.json`` and ``recording.rrd``.

The life of an output directory (docs/design.md, "Outputs"):

1. :func:`prepare_output_dir`, before anything is computed: removes the workbench's own temporary files
   left by a killed run (:func:`clean_leftovers`), refuses a directory that holds another run's outputs
   unless ``overwrite`` (:class:`OutputExistsError`), and probe-writes the directory, ``models/`` and the
   recording's directory (:class:`OutputLocationError`), so that a blocked location is found before the
   first fit.
2. :func:`write_outputs`, after the computation: models, ``summary.md`` and ``summary.json`` are written
   into a staging directory ``.wb-staging.*`` next to them and swapped in as one set (the earlier set is
   moved to ``.wb-old.*`` and deleted), so no stale model of an earlier run stays beside the new summary.
   ``summary.json`` is thus on disk (``outputs_complete: false``) before the recording is written; the
   summary is updated after it. A run that failed does not replace an earlier run's good set: its set goes
   to ``failed/<run id>-<time>/`` (``summary["written_to_failed"]`` says why). If a write fails anyway
   (a full disk ``ENOSPC``, a file too large ``EFBIG`` under ``ulimit -f``, an I/O error, the directory
   removed), the earlier set stays and this run's set is written into a rescue directory under the system
   temporary directory, ``summary["output_error"]`` naming both places; where the rescue fails too (the
   same limit), ``output_error`` says, in one message, both errors, what the rescue directory holds and
   what ``out`` kept (the earlier set, ``partial/``), and ``report.output_dir`` is None. ``partial/`` is
   always a set: models its summary does not list are removed when its summary cannot be written.
3. :func:`~workbench.runs.loading.load_run` (re-exported here) reads a run's outputs back as a set and
   checks that every model file belongs to the summary (run id, data fingerprint, pipeline) and that no
   model is missing or stale.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import re
import secrets
import shutil
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from workbench.app.claims import OutputExistsError, check_writable_entries, claim_directory
from workbench.core.io import atomic_write, file_size_limit, probe_directory, read_json
from workbench.pipelines.io import MODEL_KINDS, RBF_KIND, load_model, save_model  # noqa: F401 (load_model re-exported)
from workbench.runs import ConfigError, PipelineRun, Report
from workbench.runs.loading import MODELS_DIR, SUMMARY_FILE, RunOutputs, load_run  # noqa: F401 (re-exported)
from workbench.tracking import RecordingWriteError, TrackingOptions, write_recording

log = logging.getLogger("workbench.runs")

SUMMARY, SUMMARY_MD, MODELS = SUMMARY_FILE, "summary.md", MODELS_DIR
#: what a directory may hold besides a run's outputs without counting as "used": Hydra's own files
#: and the run's claim (``claims.LOCK``), Hydra's records of runs kept aside (``.wb-hydra.*``: pending,
#: ``refused/``: runs refused before computing)
_HYDRA_FILES = re.compile(r"^(\.hydra|.*\.log|\.workbench\.lock|\.wb-hydra\..*|refused)$")
#: the finished pipelines of a run still fitting (removed once its whole set is written)
PARTIAL = "partial"
#: the figures ``experiments/figures.py RUN`` draws from a run's set: part of the set, replaced with it (an
#: ``overwrite=true`` re-run would otherwise leave the previous run's figures beside the new summary)
FIGURES = "figures"
_STAGING, _OLD = ".wb-staging.", ".wb-old."
_MKSTEMP = r"[A-Za-z0-9_]{8}"


class OutputLocationError(ConfigError):
    """The output directory, ``models/`` or the recording path cannot be written."""


def _set_names(tracking: TrackingOptions | None) -> tuple[str, ...]:
    rec = {"recording.rrd"} | ({tracking.recording} if tracking is not None else set())
    return (SUMMARY, SUMMARY_MD, MODELS, PARTIAL, FIGURES, *sorted(rec))


def leftovers(out: Path, tracking: TrackingOptions | None = None) -> list[Path]:
    """The workbench's own temporary files and directories in ``out`` (a killed run's remains):
    ``.<output>.XXXXXXXX[.tmp]`` of atomic writes, ``models/.<model>.json.XXXXXXXX``, the staging and old
    sets ``.wb-staging.*``/``.wb-old.*``, and ``tmpXXXXXXXX/`` directories holding only model files (the
    RBF writer of earlier versions). Nothing else matches."""
    out = Path(out)
    if not out.is_dir():
        return []
    names = "|".join(re.escape(n) for n in _set_names(tracking) if n != MODELS)
    atomic = re.compile(rf"^\.({names})\.{_MKSTEMP}(\.tmp)?$")
    found = []
    for p in out.iterdir():
        if p.is_file() and atomic.match(p.name):
            found.append(p)
        elif p.is_dir() and (p.name.startswith(_STAGING) or p.name.startswith(_OLD)):
            found.append(p)
        elif p.is_dir() and re.match(rf"^tmp{_MKSTEMP}$", p.name):
            inner = list(p.iterdir())
            if all(q.is_file() and q.suffix in (".json", ".pt") for q in inner):
                found.append(p)
    models = out / MODELS
    if models.is_dir():
        model_tmp = re.compile(rf"^\.[^/]+\.json\.{_MKSTEMP}$")
        found += [p for p in models.iterdir() if p.is_file() and model_tmp.match(p.name)]
    return sorted(found)


def clean_leftovers(out: Path, tracking: TrackingOptions | None = None) -> list[Path]:
    """Remove :func:`leftovers` of ``out``; returns what was removed."""
    removed = []
    for p in leftovers(out, tracking):
        with contextlib.suppress(FileNotFoundError):
            shutil.rmtree(p) if p.is_dir() else p.unlink()
            removed.append(p)
    models = Path(out) / MODELS
    if any(p.parent == models for p in removed) and models.is_dir() and not any(models.iterdir()):
        models.rmdir()  # it held only a killed run's temporary file
    if removed:
        log.warning("removed %d temporary file(s) of an interrupted run in %s", len(removed), out)
    return removed


def existing_outputs(out: Path) -> list[str]:
    """Names in ``out`` other than Hydra's own files (``.hydra/``, ``*.log``)."""
    out = Path(out)
    if not out.is_dir():
        return []
    return sorted(p.name for p in out.iterdir() if not _HYDRA_FILES.match(p.name))


def check_recording_name(name: Any) -> str:
    """``tracking.recording`` must be a plain file name ending in ``.rrd`` (written inside the run
    directory beside ``summary.json``): not a path (absolute or with a directory), not hidden, so it can
    be neither outside the run directory nor one of its other outputs (``summary.json``, Hydra's log,
    ``models/``). OutputLocationError naming the key otherwise; checked before computing."""
    ok = isinstance(name, str) and name == Path(name).name and name.endswith(".rrd") and len(name) > 4
    if not ok or name.startswith(".") or "\\" in name:
        raise OutputLocationError(
            f"tracking.recording={name!r} must be a plain file name ending in .rrd (it is written inside the "
            f"run directory, next to {SUMMARY}), e.g. tracking.recording=recording.rrd"
        )
    return name


def foreign_model_files(models: Path) -> list[str]:
    """Entries of ``models/`` that are not the workbench's model files (``<pipeline>.json`` documents of a
    model kind, the ``.pt`` weights of the old two-file RBF format beside their ``.json``)."""
    if not models.is_dir():
        return []
    foreign = []
    for p in sorted(models.iterdir()):
        if p.is_symlink():  # never followed, never replaced: a link is not the workbench's file
            foreign.append(f"{MODELS}/{p.name}")
            continue
        if p.is_file() and p.suffix == ".pt" and p.with_suffix(".json").is_file():
            continue
        try:
            ours = p.is_file() and p.suffix == ".json" and read_json(p).get("kind") in MODEL_KINDS
        except (ValueError, AttributeError):
            ours = False
        if not ours:
            foreign.append(f"{MODELS}/{p.name}")
    return foreign


def prepare_output_dir(out: Path, tracking: TrackingOptions, overwrite: bool = False) -> Path:
    """Check ``out`` before computing (see the module docstring) after claiming it for this process
    (``claims.claim_directory``: another live run's directory is refused); returns it, created."""
    out = Path(out)
    try:
        probe_directory(out)
    except OSError as exc:
        raise OutputLocationError(f"output directory: {exc}") from None
    try:
        claim_directory(out)
    except OutputExistsError:
        raise
    except OSError as exc:
        raise OutputLocationError(f"output directory: {exc}") from None
    check_writable_entries(out)
    clean_leftovers(out, tracking)
    limit = file_size_limit()
    if limit is not None:  # found before computing: a larger output is rescued or reported (write_outputs)
        log.warning(
            "this process may write files of at most %d bytes (ulimit -f): a larger summary, model or "
            "recording cannot be written",
            limit,
        )
    used = existing_outputs(out)
    if used and not overwrite:
        raise OutputExistsError(
            f"output directory {out} is not empty (holds {', '.join(used[:6])}"
            f"{', ...' if len(used) > 6 else ''}); choose another one or set overwrite=true "
            "to replace its run outputs"
        )
    models = out / MODELS
    if models.exists() and not models.is_dir():
        raise OutputLocationError(f"{models} is a file; the models are written into a directory of that name")
    foreign = foreign_model_files(models)
    if foreign:
        raise OutputExistsError(
            f"{out / foreign[0]} is not a workbench file{f' (nor {len(foreign) - 1} more)' if len(foreign) > 1 else ''}"
            f"; overwrite=true replaces only the workbench's own files: move {', '.join(foreign[:3])} out of "
            f"{models} first"
        )
    if models.is_dir():
        try:
            probe_directory(models)
        except OSError as exc:
            raise OutputLocationError(f"models: {exc}") from None
    if tracking.enabled:
        check_recording_name(tracking.recording)
        rec = out / tracking.recording
        if rec.is_dir():
            raise OutputLocationError(f"recording path {rec} is a directory; set tracking.recording to a file name")
        try:
            probe_directory(rec.parent)
        except OSError as exc:
            raise OutputLocationError(f"recording: {exc}") from None
    return out


# -- writing -------------------------------------------------------------------------------


def model_metadata(report: Report, name: str) -> dict[str, Any]:
    """What every model file records to be read back as part of its run's set."""
    return {
        "run_id": report.run_id,
        "pipeline": name,
        "data_fingerprint": report.data.fingerprint if report.data is not None else None,
    }


def write_models(runs: Mapping[str, PipelineRun], models: Path, report: Report) -> dict[str, Path]:
    """``models/<pipeline>.json`` for every fitted model, each one file written atomically with its required
    checksum (:func:`workbench.pipelines.io.save_model`; the RBF model embeds its weights); every document
    carries ``run`` (:func:`model_metadata`); the checksums go into ``report.summary["model_checksums"]``."""
    files, checksums = {}, {}
    models.mkdir(parents=True, exist_ok=True)
    for name, r in runs.items():
        if r.fitted is None:
            continue
        path = models / f"{name}.json"
        files[name] = save_model(r.fitted, path, metadata=model_metadata(report, name))
        checksums[name] = read_json(files[name])["checksum"]
    report.summary["model_checksums"] = checksums
    return files


def _write_set(report: Report, summary: Mapping[str, Any], where: Path) -> dict[str, Path]:
    models = write_models(report.runs, where / MODELS, report)
    atomic_write(where / SUMMARY_MD, report.summary_markdown)
    atomic_write(where / SUMMARY, json.dumps(summary, indent=2, sort_keys=False))
    return models


def write_partial(report: Report, out: Path, written: dict[str, str]) -> Path:
    """The finished pipelines of a run still fitting, as a set in ``out/partial/``: each finished pipeline's
    model written once, atomically, when it finishes (``written``: pipeline -> checksum, the models this run
    already wrote there, updated here; empty at the first call, which clears what an earlier killed run
    left), then the summary (``status: incomplete``, the checksums of every model in ``models/``) replaced
    atomically. A write that fails (a full disk, a file too large) removes the models this call wrote and
    the ``summary.md`` it replaced, so ``partial/`` stays the set of its last summary (no model, no
    description of a pipeline the summary does not list), and raises. A
    SIGKILL mid-fit leaves them; :func:`write_outputs` removes the directory once the whole set is written."""
    target = Path(out) / PARTIAL
    if not written:
        shutil.rmtree(target, ignore_errors=True)
    new: dict[str, str] = {}
    described = False  # whether this call replaced summary.md
    try:
        (target / MODELS).mkdir(parents=True, exist_ok=True)
        for name, r in report.runs.items():
            if r.fitted is not None and name not in written:
                path = target / MODELS / f"{name}.json"
                save_model(r.fitted, path, metadata=model_metadata(report, name))
                new[name] = read_json(path)["checksum"]
        report.summary["model_checksums"] = {**written, **new}
        atomic_write(target / SUMMARY_MD, report.summary_markdown)
        described = True
        atomic_write(target / SUMMARY, json.dumps(report.summary, indent=2, sort_keys=False))
    except BaseException:
        for name in new:  # not listed by the summary on disk: they would be stale models of the set
            with contextlib.suppress(OSError):
                (target / MODELS / f"{name}.json").unlink()
        if described:  # it describes pipelines the summary on disk does not list
            with contextlib.suppress(OSError):
                (target / SUMMARY_MD).unlink()
        raise
    written.update(new)
    return target


def _status_of(path: Path) -> str | None:
    try:
        return read_json(path).get("status")
    except (OSError, ValueError, AttributeError):
        return None


def _swap_in(stage: Path, target: Path, names: tuple[str, ...]) -> None:
    """Replace ``target``'s output set by ``stage``'s: the old set to ``.wb-old.*`` (deleted after). An
    exception or interrupt in between puts the old set back (a SIGKILL leaves ``.wb-old.*``, and the
    next run's :func:`clean_leftovers` removes it)."""
    old = target / f"{_OLD}{secrets.token_hex(4)}"
    moved_old: list[str] = []
    moved_new: list[str] = []
    try:
        for n in names:
            if (target / n).exists() or (target / n).is_symlink():
                old.mkdir(exist_ok=True)
                os.replace(target / n, old / n)
                moved_old.append(n)
        for p in sorted(stage.iterdir(), key=lambda q: q.name == SUMMARY):  # the summary last
            os.replace(p, target / p.name)
            moved_new.append(p.name)
    except BaseException:
        for n in moved_new:
            with contextlib.suppress(OSError):
                os.replace(target / n, stage / n)
        for n in moved_old:
            with contextlib.suppress(OSError):
                os.replace(old / n, target / n)
        raise
    stage.rmdir()
    if old.exists():
        shutil.rmtree(old, ignore_errors=True)


def _record_files(report: Report, where: Path, models: Mapping[str, Path]) -> None:
    report.output_dir = where
    report.files.update({f"models/{n}.json": str(where / MODELS / p.name) for n, p in models.items()})
    report.files[SUMMARY] = str(where / SUMMARY)
    report.files[SUMMARY_MD] = str(where / SUMMARY_MD)


def _kept(out: Path) -> list[str]:
    """What a run whose set could not be written leaves in ``out``: an earlier run's set, the pipelines
    finished while fitting (``partial/``, a set of its own)."""
    kept = []
    status = _status_of(out / SUMMARY)
    if status is not None:
        kept.append(f"{out} still holds the earlier run's set (status {status})")
    try:
        partial = json.loads((out / PARTIAL / SUMMARY).read_text())
        names = ", ".join(partial.get("model_checksums") or {}) or "none"
        kept.append(f"{out / PARTIAL} holds the pipelines finished while fitting (models: {names})")
    except (OSError, ValueError, AttributeError):
        pass
    return kept


def _rescue(report: Report, summary: dict[str, Any], out: Path, exc: BaseException) -> Path | None:
    """Write the set that could not be written into ``out`` into a new rescue directory under the system
    temporary directory (the summary last: the set is complete once it is there); returns it, with
    ``summary["output_error"]`` naming both places. When that fails too (the same full disk, a file-size
    limit), returns None: ``output_error`` says both errors, what the rescue directory holds (the files
    that could be written, or nothing: then it is removed) and what ``out`` kept (:func:`_kept`)."""
    where = f"could not write the outputs to {out} ({type(exc).__name__}: {exc})"
    rescue = None
    try:
        rescue = Path(tempfile.mkdtemp(prefix="workbench-rescue-"))
        summary["output_error"] = f"{where}; they were written to {rescue}"
        models = _write_set(report, summary, rescue)
    except OSError as exc2:
        held = sorted(str(p.relative_to(rescue)) for p in rescue.rglob("*") if p.is_file()) if rescue else []
        if rescue is not None and not held:
            shutil.rmtree(rescue, ignore_errors=True)
        again = f"nor to a rescue directory ({type(exc2).__name__}: {exc2})"
        parts = [f"{where} {again}"]
        if held:
            parts.append(f"{rescue} holds what could be written ({', '.join(held)}; no {SUMMARY})")
        parts += _kept(out) or [f"nothing of this run is on disk in {out}"]
        summary["output_error"] = "; ".join(parts)
        report.output_dir = None
        log.error("%s", summary["output_error"])
        return None
    _record_files(report, rescue, models)
    log.error("%s", summary["output_error"])
    return rescue


def write_outputs(report: Report, out: Path, tracking: TrackingOptions) -> Report:
    """Write everything of ``report`` into ``out`` as one set (see the module docstring).

    A recording failure is recorded in the summary (``recording_error``); a KeyboardInterrupt during the
    recording leaves the finished set on disk with ``interrupted`` in the summary, and propagates.
    """
    out = Path(out)
    summary = report.summary
    summary["recording_seconds"] = None
    want_recording = bool(tracking.enabled and report.data is not None)
    summary["outputs_complete"] = not want_recording
    names = _set_names(tracking)
    target = out
    try:
        out.mkdir(parents=True, exist_ok=True)
        if summary.get("status") != "ok" and _status_of(out / SUMMARY) == "ok":
            target = out / "failed" / f"{report.run_id}-{time.strftime('%Y%m%d-%H%M%S')}-{secrets.token_hex(2)}"
            target.mkdir(parents=True)
            summary["written_to_failed"] = (
                f"this run failed and {out} holds a good run's outputs: they were "
                f"kept, this run's outputs are in {target}"
            )
            log.warning("%s", summary["written_to_failed"])
        stage = Path(tempfile.mkdtemp(prefix=_STAGING, dir=target))
        try:
            models = _write_set(report, summary, stage)
            _swap_in(stage, target, names)
        finally:
            if stage.exists():  # an error or interrupt before the swap completed: the old set stays
                shutil.rmtree(stage, ignore_errors=True)
        models = {n: target / MODELS / p.name for n, p in models.items()}
        _record_files(report, target, models)
        shutil.rmtree(out / PARTIAL, ignore_errors=True)  # the whole set is written
    except OSError as exc:
        target = _rescue(report, summary, out, exc)
        report.failed = True
        if target is None:  # no set written anywhere: no recording to go with it (output_error says so)
            summary["output_error"] += "; the recording was not written"
            return report
    if not want_recording:
        return report
    t0 = time.perf_counter()
    try:
        path = write_recording(report, target / tracking.recording, tracking)
        report.files["recording"] = str(path)
    except KeyboardInterrupt:
        summary["interrupted"] = summary.get("interrupted") or "during the recording (the fits are complete)"
        summary["status"] = "interrupted"
        _update_summary(report, target)
        raise
    except RecordingWriteError as exc:  # a full disk: the encoded recording is saved elsewhere
        _rescue_recording(report, exc)
    except Exception as exc:
        summary["recording_error"] = f"{type(exc).__name__}: {exc}"
        log.error("recording failed: %s", summary["recording_error"])
    summary["recording_seconds"] = time.perf_counter() - t0
    summary["outputs_complete"] = True
    _update_summary(report, target)
    return report


def _rescue_recording(report: Report, exc: RecordingWriteError) -> None:
    """Write the recording that could not be written into a rescue directory under the system temporary
    directory; ``recording_error`` says what happened and where it is (``recording_saved_to``)."""
    summary = report.summary
    report.failed = True  # an output is missing where it belongs: exit code 1
    try:
        rescue = Path(tempfile.mkdtemp(prefix="workbench-rescue-")) / exc.path.name
        atomic_write(rescue, exc.data)
        summary["recording_saved_to"] = str(rescue)
        where = f"it was saved to {rescue}"
    except OSError as exc2:
        where = f"it could not be saved elsewhere either ({exc2})"
    summary["recording_error"] = f"{exc}; {where}"
    log.error("recording failed: %s", summary["recording_error"])


def _update_summary(report: Report, target: Path) -> None:
    """Rewrite ``summary.json`` after the recording; a write that fails (a full disk) leaves the summary
    written before the recording (``outputs_complete: false``) and is recorded in the report."""
    try:
        atomic_write(target / SUMMARY, json.dumps(report.summary, indent=2, sort_keys=False))
    except OSError as exc:
        report.summary["output_error"] = (
            f"could not update {target / SUMMARY} after the recording ({exc}); the summary on disk is the "
            "one written before the recording"
        )
        report.failed = True
        log.error("%s", report.summary["output_error"])
