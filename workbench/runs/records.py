"""One run directory as a row of the run index (docs/design.md, "Run index").

:func:`run_record` derives everything the index holds about a run from the files the run wrote, so the
index can always be rebuilt from the run directories (the files are the source of truth):

- ``summary.json``: run id, status, error, git commit (and whether the tree was dirty), data fingerprint,
  the resolved config, per pipeline its status and scalars, per pipeline and validation set every numeric
  metric of the summary (nested ones flattened with dots: ``loop_area.F-x``, ``local_memory.ratio``);
- ``.hydra/hydra.yaml`` (when Hydra ran it): the config-group choices (``data: csv_damper``);
- ``.hydra/overrides.yaml`` and ``.hydra/config.yaml`` (when Hydra ran it): the keys the user set on the
  command line (``seed=1``, ``data=csv_damper``) and the keys whose value follows another's (an interpolation
  such as ``catalog.rbf.seed: ${seed}``, kept unresolved in Hydra's record): what tells runs apart
  (:func:`workbench.runs.runquery.varying_keys`);
- the directory itself: its time (Hydra's ``DATE/TIME-*`` layout, else the summary's modification time),
  the sweep it belongs to (a numbered job directory beside a ``multirun.yaml``) and its files.
"""

from __future__ import annotations

import hashlib
import math
import os
import re
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from workbench.core.files import MAX_TEXT_BYTES, read_input_text
from workbench.core.io import read_json

SUMMARY = "summary.json"
#: pipeline-level scalars of a summary entry (indexed with an empty set name)
#: (``linear_baseline``: 1 for the linear baselines arx/oe; each set's ``ratio_to_linear`` is a metric like the others)
PIPELINE_SCALARS = (
    "n_parameters",
    "n_terms",
    "fit_seconds",
    "stable_in_free_run",
    "stable",
    "validation_sets_evaluated",
    "linear_baseline",
)
#: config keys that say where a run wrote, not what it computed (never a difference between runs)
LOCATION_KEYS = ("output_dir", "overwrite", "run_index", "hydra")
_HYDRA_TIME = re.compile(r"(\d{4}-\d{2}-\d{2})[/\\](\d{2})-(\d{2})-(\d{2})")


@dataclass
class RunRecord:
    """What the index holds about one run directory (one row of ``runs`` plus its metric rows).

    ``metrics``: (pipeline, set, metric, value) with set ``""`` for pipeline-level scalars; booleans are
    0/1, a diverged run's infinite error is ``inf``.
    """

    path: str
    ref: str
    run_id: str | None
    time: str
    status: str
    error: str | None
    git_commit: str | None
    dirty: bool | None
    data: str | None
    data_file: str | None
    data_fingerprint: str | None
    sweep: str | None
    job: str | None
    choices: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    files: list[str] = field(default_factory=list)
    pipelines: dict[str, dict[str, Any]] = field(default_factory=dict)
    metrics: list[tuple[str, str, str, float]] = field(default_factory=list)
    summary_mtime: float = 0.0
    #: the command line's overrides (key -> value as written; None: no Hydra record, e.g. a library run)
    overrides: dict[str, str] | None = None
    #: dotted config keys whose recorded value is an interpolation of others (``catalog.rbf.seed``)
    derived: list[str] = field(default_factory=list)


def run_ref(path: str | os.PathLike[str]) -> str:
    """The short stable id of a run directory: 10 hex digits of sha256 of its resolved path (a summary's
    ``run_id`` hashes the config and seed, so two runs of one config share it; their directories differ)."""
    return hashlib.sha256(str(Path(path).resolve()).encode()).hexdigest()[:10]


def number(v: Any) -> float | None:
    """``v`` as a float when it is a number, a bool or a JSON-safe spelling of one (``"inf"``), else None."""
    if isinstance(v, bool):
        return float(v)
    if isinstance(v, (int, float)):
        return float(v)
    if isinstance(v, str) and v.lower() in ("inf", "+inf", "-inf", "nan", "infinity", "-infinity"):
        return float(v)
    return None


def flat_numbers(d: Mapping[str, Any], prefix: str = "") -> Iterator[tuple[str, float]]:
    """(dotted key, value) of every numeric leaf of a nested mapping."""
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            yield from flat_numbers(v, key + ".")
        else:
            f = number(v)
            if f is not None:
                yield key, f


def flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    """A nested config as ``{"data.output_noise": 0.05, "pipelines": [...], ...}`` (lists are leaves)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _choices(directory: Path) -> dict[str, Any]:
    path = directory / ".hydra" / "hydra.yaml"
    if not path.is_file():
        return {}
    try:
        doc = yaml.safe_load(read_input_text(path, MAX_TEXT_BYTES, "Hydra record")) or {}
        choices = ((doc.get("hydra") or {}).get("runtime") or {}).get("choices") or {}
    except (OSError, ValueError, yaml.YAMLError, AttributeError):
        return {}
    return {str(k): v for k, v in choices.items() if not str(k).startswith("hydra/")}


_OVERRIDE = re.compile(r"^([^=]+)=(.*)$")


def override_dict(overrides: Iterable[str]) -> dict[str, str]:
    """``["seed=1", "+data.x=2"]`` -> ``{"seed": "1", "data.x": "2"}`` (the ``+``/``~``/``++`` prefixes dropped)."""
    out = {}
    for o in overrides:
        m = _OVERRIDE.match(str(o).strip().strip("'\""))
        if m:
            out[m.group(1).lstrip("+~")] = m.group(2)
    return out


def _hydra_yaml(directory: Path, name: str) -> Any:
    """The parsed ``.hydra/<name>`` of a run, None where it is missing or unreadable."""
    path = directory / ".hydra" / name
    if not path.is_file():
        return None
    try:
        return yaml.safe_load(read_input_text(path, MAX_TEXT_BYTES, "Hydra record"))
    except (OSError, ValueError, yaml.YAMLError):
        return None


def interpolated_keys(config: Any, prefix: str = "") -> list[str]:
    """The dotted keys of an unresolved config whose value is (or holds) an interpolation ``${...}``: they
    follow other keys (``catalog.rbf.seed: ${seed}``, ``data.params: ${system.params}``)."""
    if isinstance(config, Mapping):
        return [k for key, v in config.items() for k in interpolated_keys(v, f"{prefix}{key}.")]
    if isinstance(config, list):
        return [prefix[:-1]] if any(interpolated_keys(v, prefix) for v in config) else []
    return [prefix[:-1]] if isinstance(config, str) and "${" in config else []


def hydra_keys(directory: str | os.PathLike[str]) -> tuple[dict[str, str] | None, list[str]]:
    """(the command line's overrides, the interpolated config keys) of the run in ``directory`` from
    Hydra's record; (None, []) for a run Hydra did not record."""
    directory = Path(directory)
    task = _hydra_yaml(directory, "overrides.yaml")
    overrides = override_dict(str(o) for o in task) if isinstance(task, list) else None
    config = _hydra_yaml(directory, "config.yaml")
    return overrides, sorted(interpolated_keys(config)) if isinstance(config, Mapping) else []


def sweep_job_dirs(directory: str | os.PathLike[str]) -> list[Path] | None:
    """The job directories of the sweep in ``directory`` (numbered subdirectories holding a summary, in job
    order); None when ``directory`` is no sweep (a run itself, or without numbered jobs)."""
    directory = Path(directory)
    if not directory.is_dir() or (directory / SUMMARY).exists():
        return None
    jobs = [d for d in directory.iterdir() if d.name.isdigit() and (d / SUMMARY).is_file()]
    if not jobs and not (directory / "multirun.yaml").is_file():
        return None
    return sorted(jobs, key=lambda d: int(d.name))


def _run_time(directory: Path, mtime: float) -> str:
    """``YYYY-MM-DD HH:MM:SS``: from Hydra's ``DATE/TIME-*`` directory layout, else the summary's mtime."""
    m = _HYDRA_TIME.search(str(directory))
    if m:
        return f"{m.group(1)} {m.group(2)}:{m.group(3)}:{m.group(4)}"
    return time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(mtime))


def _sweep_of(directory: Path) -> tuple[str | None, str | None]:
    if directory.name.isdigit() and (directory.parent / "multirun.yaml").is_file():
        return str(directory.parent), directory.name
    return None, None


def _data_source(config: Mapping[str, Any], choices: Mapping[str, Any]) -> tuple[str | None, str | None]:
    """(the data's name: the Hydra choice, else its class; the recorded file, when the data are a CSV)."""
    data = config.get("data") if isinstance(config.get("data"), Mapping) else {}
    name = choices.get("data")
    if name is None and data.get("_target_"):
        name = str(data["_target_"]).rsplit(".", 1)[-1]
    files = [data.get(k) for k in ("path", "identification") if isinstance(data.get(k), str)]
    return (str(name) if name is not None else None), (files[0] if files else None)


def _files(directory: Path) -> list[str]:
    out = []
    for p in sorted(directory.rglob("*")):
        rel = p.relative_to(directory)
        if p.is_file() and not any(part.startswith(".wb-") or part == "failed" for part in rel.parts):
            out.append(str(rel))
    return out


def read_summary(directory: Path) -> dict[str, Any]:
    """The run's ``summary.json``; ValueError naming the file when it is missing, torn or not a summary."""
    path = directory / SUMMARY
    if not os.path.lexists(path):
        raise ValueError(f"{path}: no summary.json (not a run directory, or the run has not finished)")
    try:
        doc = read_json(path)  # a regular file of bounded size: a FIFO or /dev/zero is refused, not read
    except (OSError, ValueError) as exc:
        raise ValueError(f"{path}: unreadable summary: {exc}") from None
    check_summary_document(doc, str(path))
    return doc


#: the summary schemas this build reads (``workbench.runs.summary.SUMMARY_SCHEMA`` writes the first)
SUMMARY_SCHEMAS = ("workbench.summary/1",)
#: a summary's keys that must be JSON objects where present (a list would be read as no pipeline at all)
SUMMARY_OBJECTS = ("pipelines", "config", "data", "environment", "model_checksums")
#: the statuses a run's summary may have (``workbench.runs.summary`` and the outputs write them)
RUN_STATUSES = ("ok", "failed", "interrupted", "incomplete")
#: a summary's scalar keys and their JSON types where present and not null (an int ``run_id`` failed the
#: index's lookups, a text ``seed`` was indexed as the seed): (key, types, what the message says)
SUMMARY_FIELDS = (
    ("run_id", (str,), "a string"),
    ("error", (str,), "a string (or null)"),
    ("interrupted", (str,), "a string (or null)"),
    ("seed", (int,), "an integer"),
)


def check_summary_document(doc: Any, where: str) -> None:
    """``doc`` must be a run summary this build reads: a JSON object, a known schema and version, and the
    sections of :data:`SUMMARY_OBJECTS` objects where present. ValueError naming ``where`` and the key."""
    if not isinstance(doc, dict):
        raise ValueError(f"{where}: not a workbench run summary (a JSON {type(doc).__name__}, not an object)")
    schema = doc.get("schema")
    if str(schema).split("/")[0] != "workbench.summary":
        raise ValueError(f"{where}: not a workbench run summary (schema={schema!r})")
    if schema not in SUMMARY_SCHEMAS:
        raise ValueError(f"{where}: unsupported summary schema {schema!r}; this build reads {list(SUMMARY_SCHEMAS)}")
    for key in SUMMARY_OBJECTS:
        if key in doc and doc[key] is not None and not isinstance(doc[key], dict):
            raise ValueError(f"{where}: {key!r} must be a JSON object, got a {type(doc[key]).__name__}")
    status = doc.get("status")
    if status is not None and status not in RUN_STATUSES:
        raise ValueError(f"{where}: status {status!r} is not a run status (one of {list(RUN_STATUSES)})")
    for key, kinds, what in SUMMARY_FIELDS:
        v = doc.get(key)
        if v is not None and (isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds)):
            raise ValueError(f"{where}: {key!r} must be {what}, got {v!r}")
    failed = doc.get("failed_pipelines")
    if failed is not None and not (isinstance(failed, list) and all(isinstance(n, str) for n in failed)):
        raise ValueError(f"{where}: 'failed_pipelines' must be a list of pipeline names, got {failed!r}")
    for name, entry in (doc.get("pipelines") or {}).items():
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: pipelines[{name!r}] must be a JSON object, got a {type(entry).__name__}")
    commit = (doc.get("environment") or {}).get("git_commit")
    if commit is not None and not isinstance(commit, str):
        raise ValueError(f"{where}: environment.git_commit must be a string, got {commit!r}")


def run_record(directory: str | os.PathLike[str]) -> RunRecord:
    """The index row of the run in ``directory`` (see the module docstring); ValueError naming the file
    when it holds no readable run summary."""
    directory = Path(directory).resolve()
    summary = read_summary(directory)
    config = summary.get("config") if isinstance(summary.get("config"), dict) else {}
    choices = _choices(directory)
    commit = (summary.get("environment") or {}).get("git_commit")
    data, data_file = _data_source(config, choices)
    sweep, job = _sweep_of(directory)
    overrides, derived = hydra_keys(directory)
    mtime = (directory / SUMMARY).stat().st_mtime
    rec = RunRecord(
        path=str(directory),
        ref=run_ref(directory),
        run_id=summary.get("run_id"),
        time=_run_time(directory, mtime),
        status=str(summary.get("status") or "failed"),
        error=summary.get("error"),
        git_commit=commit.removesuffix("+dirty") if commit else None,
        dirty=commit.endswith("+dirty") if commit else None,
        data=data,
        data_file=data_file,
        data_fingerprint=(summary.get("data") or {}).get("fingerprint"),
        sweep=sweep,
        job=job,
        choices=choices,
        config=config,
        files=_files(directory),
        summary_mtime=mtime,
        overrides=overrides,
        derived=derived,
    )
    for name, entry in (summary.get("pipelines") or {}).items():
        entry = entry or {}
        rec.pipelines[name] = {"status": entry.get("status"), "error": entry.get("error")}
        for key in PIPELINE_SCALARS:
            f = number(entry.get(key))
            if f is not None:
                rec.metrics.append((name, "", key, f))
        for set_name, values in (entry.get("validation") or {}).items():
            for key, f in flat_numbers(values or {}):
                if not math.isnan(f):  # SQLite stores NaN as NULL: a NaN metric is 'not recorded'
                    rec.metrics.append((name, set_name, key, f))
    return rec
