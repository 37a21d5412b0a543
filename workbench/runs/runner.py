"""The side-by-side comparison: ``run(spec) -> Report`` (computes; writes nothing).

Builds the data once, fits every pipeline on the same identification set, simulates each on every
validation set, and analyses equilibria / bounding structures / loops. One pipeline failing (exception,
timeout) is recorded with its message and does not stop the others. Writing the outputs (summary,
models, recording) is the application's job (``workbench.app.outputs``).

What is done to each pipeline -- the fit under its time limit, the evaluation and the analyses -- is
:func:`workbench.runs.evaluation.run_pipeline`, run here one pipeline after another or side by side
in processes (:mod:`workbench.runs.workers`); this module orchestrates: the data, the run id, the
order of the pipelines, the progress reports, the compensation experiment and the report.
"""

from __future__ import annotations

import hashlib
import json
import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

from workbench.core.interrupts import Terminated
from workbench.core.threads import blas_threads
from workbench.core.validation import divergence_bound
from workbench.data import DataBundle
from workbench.data.cache import cached_build
from workbench.runs.compensation import CompensationResult, CompensationSettings, compensate
from workbench.runs.environment import PACKAGES, environment
from workbench.runs.errors import ConfigError
from workbench.runs.evaluation import PipelineSpec, PipelineTimeout, output_scale, run_pipeline
from workbench.runs.results import PipelineRun, Report
from workbench.runs.settings import AnalysisSettings
from workbench.runs.summary import make_summary
from workbench.runs.summary_markdown import summary_markdown
from workbench.runs.workers import DataNotSendable, RunInterrupted, run_parallel

log = logging.getLogger("workbench.runs")

__all__ = ["PACKAGES", "ConfigError", "PipelineSpec", "PipelineTimeout", "RunSpec", "config_hash", "run"]


class DataBuilder(Protocol):
    """What builds the data of a run (a data recipe of :mod:`workbench.data`, e.g. the damper's)."""

    def build(self, seed: int) -> DataBundle:
        """The identification and validation records drawn with ``seed`` (the same seed, the same data)."""
        ...


@dataclass
class RunSpec:
    """What a comparison run needs, as objects (``workbench.app.config`` builds it from the Hydra config).

    ``config`` is the resolved configuration recorded verbatim in the summary (and hashed into the run id).
    """

    data: DataBuilder | None
    pipelines: Sequence[PipelineSpec]
    seed: int = 0
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    blas_threads: int = 1
    #: processes fitting the pipelines side by side, this one included (1: here, one after another;
    #: ``workbench.runs.workers``); the results do not depend on it
    pipeline_jobs: int = 1
    pipeline_timeout_s: float = 900.0
    data_cache: str | None = None  # directory of the data cache (workbench.data.cache); None: off
    config: dict[str, Any] = field(default_factory=dict)
    error: str | None = None  # a configuration error found while building the spec
    #: called with a partial :class:`Report` (``status: incomplete``) after every finished pipeline, so
    #: that the application writes each result as soon as it exists (a SIGKILL then loses only the
    #: pipeline running); an exception it raises is logged, never stops the run
    on_pipeline_done: Callable[[Report], None] | None = None
    compensation: CompensationSettings | None = None  # experiment=compensation: invert the models (docs/design.md)


#: config keys that say where and how fast a run goes, not what it computes: left out of the run id
NOT_HASHED = ("output_dir", "hydra", "run_index", "data_cache", "pipeline_jobs")


def config_hash(config: Mapping[str, Any]) -> str:
    """sha256 (16 hex) of the resolved config without the keys of :data:`NOT_HASHED` (output locations, the
    run index's and the data cache's, the number of pipeline workers)."""
    c = {k: v for k, v in config.items() if k not in NOT_HASHED}
    return hashlib.sha256(json.dumps(c, sort_keys=True, default=str).encode()).hexdigest()[:16]


# -- building blocks -----------------------------------------------------------------


def build_data(builder: DataBuilder | None, seed: int, cache_dir: str | None = None) -> DataBundle:
    """``builder.build(seed)`` (through the data cache in ``cache_dir`` for a cacheable builder, see
    :mod:`workbench.data.cache`); a missing builder or a bad data setting -> ConfigError."""
    if builder is None:
        raise ConfigError("data: no data builder (the config has no data node)")
    try:
        if cache_dir:
            return cached_build(builder, seed, cache_dir)[0]
        return builder.build(seed)
    except (ValueError, FileNotFoundError, OSError) as exc:
        raise ConfigError(data_error(builder, exc)) from exc


def data_error(builder: DataBuilder, exc: BaseException) -> str:
    """A data builder's error as the config names it: ``data.inputs: ...`` where the message starts with one
    or more of the builder's settings (``inputs: ...``, ``time_column, inputs: ...``), else ``data: ...``."""
    msg = str(exc)
    head, sep, rest = msg.partition(": ")
    try:
        params = builder.get_params()
    except Exception:  # a builder without constructor parameters: the message as it is
        params = {}
    keys = [k.strip() for k in head.split(",")] if sep else []
    if keys and all(k in params for k in keys):
        return f"{', '.join(f'data.{k}' for k in keys)}: {rest}"
    return f"data: {msg}"


def _report_progress(
    spec: RunSpec, config: dict[str, Any], bundle: DataBundle, runs: dict[str, PipelineRun], run_id: str, env: Any
) -> None:
    """``spec.on_pipeline_done`` with the pipelines finished so far (``status: incomplete``)."""
    if spec.on_pipeline_done is None:
        return
    summary = make_summary(config, bundle, runs, run_id, env, analysis=spec.analysis)
    summary["status"] = "incomplete"
    summary["incomplete"] = f"{len(runs)} of {len(spec.pipelines)} pipelines finished when this was written"
    md = summary_markdown(summary)
    partial = Report(config, bundle, dict(runs), summary, md, run_id, False, analysis=spec.analysis)
    try:
        spec.on_pipeline_done(partial)
    except Exception as exc:  # writing progress must not cost the run
        log.error("could not write the finished pipelines so far: %s: %s", type(exc).__name__, exc)


def fit_pipelines(
    spec: RunSpec, bundle: DataBundle, on_done: Callable[[dict[str, PipelineRun]], None]
) -> tuple[dict[str, PipelineRun], str | None]:
    """Every pipeline of ``spec`` fitted and evaluated (in ``spec.pipeline_jobs`` processes, this one included;
    one after another here for 1), ``on_done`` called with the finished ones (in ``spec`` order) after each; returns the
    runs in ``spec`` order and where a Ctrl-C came (None without one)."""
    order = [e.name for e in spec.pipelines]
    runs: dict[str, PipelineRun] = {}

    def finished(r: PipelineRun) -> None:
        runs[r.name] = r
        on_done({n: runs[n] for n in order if n in runs})

    timeout = float(spec.pipeline_timeout_s or 0)
    jobs = min(int(spec.pipeline_jobs or 1), len(spec.pipelines))
    if jobs > 1:
        try:
            run_parallel(spec.pipelines, bundle, spec.analysis, timeout, jobs, int(spec.blas_threads or 1), finished)
            return {n: runs[n] for n in order}, None
        except RunInterrupted as exc:
            log.error("interrupted %s", exc.where)
            return exc.runs, exc.where
        except DataNotSendable as exc:
            log.warning("%s: the pipelines are fitted in this process, one after another", exc)
    for i, entry in enumerate(spec.pipelines):
        log.info("fitting %s", entry.name)
        try:
            finished(run_pipeline(entry, bundle, spec.analysis, timeout))
        except KeyboardInterrupt as exc:  # keep what finished; the application writes it and re-raises
            where = f"during pipeline {entry.name!r}" + (f" ({exc.signal_name})" if isinstance(exc, Terminated) else "")
            log.error("interrupted %s", where)
            runs[entry.name] = PipelineRun(entry.name, entry.target, "interrupted", "KeyboardInterrupt")
            for rest in spec.pipelines[i + 1 :]:  # recorded as not run
                runs[rest.name] = PipelineRun(rest.name, rest.target, "not run", "run interrupted before it")
            return runs, where
    return runs, None


def check_settings_against_data(spec: RunSpec, bundle: DataBundle) -> None:
    """Settings whose meaning depends on the data, checked once it is built and before anything is fitted
    (ConfigError naming the key): ``analysis.loop_set`` set to a name that is no validation set (the analysis
    would silently run on the identification set), compensation demands at or above the Nyquist frequency."""
    sets = sorted(bundle.validation)
    name = spec.analysis.loop_set
    if name not in bundle.validation and name != AnalysisSettings().loop_set:
        raise ConfigError(f"analysis.loop_set {name!r} names no validation set of the data; its sets: {sets}")
    t = bundle.identification.t
    if spec.compensation is not None and t.shape[0] > 1:
        try:
            spec.compensation.check_sampling(float(t[1] - t[0]))
        except ValueError as exc:
            raise ConfigError(str(exc)) from None


@dataclass(frozen=True)
class CompensationRun:
    """The compensation experiment of a run (``experiment=compensation``): its ``result``, or the ``error``
    that stopped it (``"ValueError: ..."``); exactly one of them is set."""

    result: CompensationResult | None = None
    error: str | None = None

    @property
    def summary(self) -> dict[str, Any]:
        """The summary's ``compensation`` entry: the result's summary, or ``{"error": message}``."""
        return self.result.summary if self.result is not None else {"error": self.error}


def run(spec: RunSpec) -> Report:
    """Run the comparison described by ``spec``; returns the :class:`Report` (writes nothing).

    A KeyboardInterrupt while a pipeline runs does not propagate: the report keeps the pipelines finished
    before it and ``summary["interrupted"]`` says where it came (the caller writes the outputs, then
    re-raises; ``workbench.app.main.run`` does).
    """
    config = dict(spec.config) or {"seed": spec.seed, "analysis": asdict(spec.analysis)}
    run_id = f"{config_hash(config)}-s{spec.seed}"
    env = environment()
    runs: dict[str, PipelineRun] = {}
    bundle: DataBundle | None = None
    error, interrupted, comp = spec.error, None, None
    with blas_threads(int(spec.blas_threads or 1)):  # BLAS and OpenMP (torch); the fits inside keep it
        if error is None:
            bundle, error = _data_for(spec)
        if bundle is not None and error is None:
            runs, interrupted = fit_pipelines(
                spec, bundle, lambda done: _report_progress(spec, config, bundle, done, run_id, env)
            )
            if spec.compensation is not None and not interrupted:
                comp = run_compensation(spec, bundle, runs)
    summary = make_summary(
        config, bundle, runs, run_id, env, error=error, analysis=spec.analysis, interrupted=interrupted
    )
    if comp is not None:
        summary["compensation"] = comp.summary
    md = summary_markdown(summary)
    failed = summary["status"] != "ok" or (comp is not None and comp.error is not None)
    report = Report(config, bundle, runs, summary, md, run_id, failed=failed, analysis=spec.analysis, error=error)
    report.compensation = comp.result if comp is not None else None
    return report


def _data_for(spec: RunSpec) -> tuple[DataBundle | None, str | None]:
    """(the data bundle of ``spec``, None) checked against the settings (:func:`check_settings_against_data`),
    or (None or the bundle, the configuration error's message)."""
    bundle = None
    try:
        bundle = build_data(spec.data, spec.seed, spec.data_cache)
        check_settings_against_data(spec, bundle)
    except ConfigError as exc:  # in the report: each caller says it once (the command line on stderr)
        log.debug("%s", exc)
        return bundle, str(exc)
    return bundle, None


def run_compensation(spec: RunSpec, bundle: DataBundle, runs: Mapping[str, PipelineRun]) -> CompensationRun:
    """The compensation experiment on the fitted models (``runs/compensation.py``), or its error message."""
    fitted = {name: r.fitted for name, r in runs.items() if r.ok and r.fitted is not None}
    bound = divergence_bound(bundle.identification.output, spec.analysis.divergence_factor) * output_scale(
        bundle.identification
    )
    log.info("compensation: inverting %s", ", ".join(fitted) or "no model")
    try:
        return CompensationRun(result=compensate(bundle, fitted, spec.compensation, spec.seed, bound))
    except (ValueError, ArithmeticError, KeyError) as exc:
        log.error("compensation failed: %s", exc)
        return CompensationRun(error=f"{type(exc).__name__}: {exc}")
