"""The side-by-side comparison: ``run(spec) -> Report`` (computes; writes nothing).

Builds the data once, fits every pipeline on the same identification set, simulates each on every
validation set, and analyses equilibria / bounding structures / loops. One pipeline failing (exception,
timeout) is recorded with its message and does not stop the others. Writing the outputs (summary,
models, recording) is the application's job (``workbench.app.outputs``).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import signal
import time
import traceback
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field
from typing import Any, Protocol

import numpy as np

from workbench.analysis.hysteresis import (
    bounding_structure,
    branch_distance,
    containment,
    local_memory,
    operating_range,
    output_bounding_structure,
)
from workbench.core.interrupts import Terminated
from workbench.core.metrics import all_metrics, physical_metrics, rrse
from workbench.core.threads import blas_threads
from workbench.core.validation import divergence_bound
from workbench.data import DataBundle, Dataset, Scaling
from workbench.data.cache import cached_build
from workbench.experiment.compensation import CompensationResult, CompensationSettings, compensate
from workbench.experiment.environment import PACKAGES, environment
from workbench.experiment.errors import ConfigError
from workbench.experiment.quality import poor_reason
from workbench.experiment.results import EquilibriumAnalysis, PipelineRun, Report, SetResult
from workbench.experiment.settings import AnalysisSettings
from workbench.experiment.summary import bounding_structure_reason, loop_analysis, make_summary, output_driven
from workbench.experiment.summary_markdown import summary_markdown
from workbench.experiment.validation import k_step_validation, residual_tests, uncertainty_analysis
from workbench.experiment.workers import DataNotSendable, RunInterrupted, run_parallel
from workbench.pipelines.base import Fitted

log = logging.getLogger("workbench.experiment")

__all__ = ["PACKAGES", "ConfigError", "PipelineSpec", "PipelineTimeout", "RunSpec", "config_hash", "run"]


class PipelineTimeout(Exception):
    """A pipeline ran past ``pipeline_timeout_s``."""


class DataBuilder(Protocol):
    def build(self, seed: int) -> DataBundle: ...


@dataclass(frozen=True)
class PipelineSpec:
    """One entry of the comparison: its name, the constructor path, and the pipeline (or the exception
    its construction raised: a bad constructor argument fails that pipeline only)."""

    name: str
    target: str
    pipeline: Any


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
    #: ``workbench.experiment.workers``); the results do not depend on it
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


# -- helpers -----------------------------------------------------------------------


@contextlib.contextmanager
def time_limit(seconds: float, what: str) -> Iterator[None]:
    """Raise PipelineTimeout in the main thread after ``seconds`` (SIGALRM; no-op elsewhere)."""
    use = seconds and seconds > 0 and hasattr(signal, "SIGALRM")
    try:
        use = use and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, None, signal.default_int_handler)
        if use:

            def handler(signum, frame):
                raise PipelineTimeout(f"{what} exceeded pipeline_timeout_s={seconds:g}")

            signal.signal(signal.SIGALRM, handler)
            signal.setitimer(signal.ITIMER_REAL, float(seconds))
    except ValueError:  # not the main thread
        use = False
    try:
        yield
    finally:
        if use:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, signal.SIG_DFL)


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


def output_scale(ds: Dataset) -> float:
    """The scale of ``ds``'s output (physical = scale × scaled; 1 for unscaled data)."""
    if not ds.metadata.get("scaled", False):
        return 1.0
    return Scaling.from_dict(ds.metadata["scaling"]).scale(ds.output_name)


def evaluate(
    fitted: Fitted,
    ds: Dataset,
    analysis: AnalysisSettings,
    bound: float | None = None,
    loops: Sequence[tuple[str, str]] = (),
) -> SetResult:
    """Free run and one-step prediction of ``fitted`` on ``ds`` with their metrics (and RMSE/MAE in the
    output's unit), the areas of the declared ``loops`` and local memory (reversals of the first loop's x)."""
    t0 = time.perf_counter()
    sim = fitted.simulate(ds, bound=bound)
    dt = time.perf_counter() - t0
    skip = fitted.max_lag
    one = fitted.predict_one_step(ds)
    metrics = all_metrics(ds.output, sim.y, skip)
    metrics["one_step_rrse"] = rrse(ds.output, one, skip)
    metrics.update(physical_metrics(ds.output, sim.y, skip, output_scale(ds)))
    lm, areas, notes = None, {}, {}
    if not sim.diverged:
        areas, notes = loop_analysis(ds, sim.y, loops)
        lm, why = _local_memory(ds, sim.y, loops, analysis.local_memory_window, skip)
        if why:
            notes["local_memory"] = why
    out = SetResult(ds.name, sim, one, metrics, dt, areas, lm, not_applicable=notes)
    out.k_step_rrse, out.k_step_profile = k_step_validation(
        fitted,
        ds,
        bound=bound,
        horizon=analysis.kstep_horizon,
        excursion_limit=analysis.kstep_excursion_limit,
        one_step=one,
        free_run=sim.y,
    )
    return out


def _local_memory(
    ds: Dataset, yhat: np.ndarray, loops: Sequence[tuple[str, str]], window: int, skip: int
) -> tuple[dict[str, float] | None, str | None]:
    """Remark 3.7's local memory around reversals of the first loop's x channel, or why it does not apply."""
    if not loops:
        return None, "no loop pair declared by the data: no reversals to measure local memory around"
    ref = loops[0][0]
    m = local_memory(ds.output, yhat, ds.channels[ref], window, skip)
    if m.n_near == 0:
        return None, f"{ref} has no reversal"
    if m.n_far == 0:
        return None, f"every sample lies within {window} samples after a reversal of {ref}"
    return {"rmse_near_reversal": m.rmse_near, "rmse_elsewhere": m.rmse_far, "ratio": m.ratio}, None


def compare_unrefined(fitted: Fitted, ds: Dataset, sr: SetResult, bound: float | None) -> None:
    """For a refined model: the free run of its start (before simulation-error refinement) on ``ds``, and its
    RRSE as ``metrics["rrse_unrefined"]`` (the before/after comparison on held-out records)."""
    rec = fitted.steps.refinement
    if rec is None or not rec.result.improved:
        return
    start = rec.result.start
    sr.unrefined = start.simulate(ds.input_matrix, ds.output[: start.max_lag], bound=bound)
    sr.metrics["rrse_unrefined"] = rrse(ds.output, sr.unrefined.y, fitted.max_lag)


def _subsample(n: int, k: int) -> np.ndarray:
    return np.unique(np.linspace(0, n - 1, max(2, min(k, n))).round().astype(int))


def analyse_equilibria(fitted: Fitted, bundle: DataBundle, analysis: AnalysisSettings) -> EquilibriumAnalysis | None:
    """Bounding structure over the grid input (the first declared loop x channel that is a model input,
    else the first input besides φ; others at the loop set's means), and along the loop set; None where the
    data declare no multi-valued input φ (``bundle.multi_valued``) or the model lacks it."""
    names = tuple(fitted.input_names)
    phi = bundle.multi_valued
    if bounding_structure_reason(names, phi, output_driven(fitted)) is not None:
        return None
    if phi is None:
        return analyse_output_branches(fitted, bundle, analysis)
    set_name = analysis.loop_set
    ds = bundle.validation.get(set_name) or bundle.identification
    loop_inputs = [x for x, _ in bundle.loops if x in names and x != phi]
    grid_input = loop_inputs[0] if loop_inputs else next(n for n in names if n != phi)
    fixed = {n: float(np.mean(ds.inputs[n])) for n in names if n not in (phi, grid_input)}
    G = analysis.grid_points
    lo, hi = float(np.min(ds.inputs[grid_input])), float(np.max(ds.inputs[grid_input]))
    path = {grid_input: np.linspace(lo, hi, G), **fixed}
    grid = bounding_structure(fitted, path, phi)
    idx = _subsample(len(ds), analysis.path_points)
    along = bounding_structure(fitted, {n: ds.inputs[n][idx] for n in names if n != phi}, phi)
    return EquilibriumAnalysis(grid, grid_input, along, idx, ds.name, fixed)


def analyse_output_branches(fitted: Fitted, bundle: DataBundle, analysis: AnalysisSettings) -> EquilibriumAnalysis:
    """H of a model driven by sign(Δy)/|Δy| (docs/design.md, "Output-driven hysteresis"): loading and unloading
    equilibria (sign(Δy) = ±1, |Δy| = 0) over the first declared loop's x input (else the first input), the
    other inputs at the loop set's means, and along the loop set."""
    names = tuple(fitted.input_names)
    ds = bundle.validation.get(analysis.loop_set) or bundle.identification
    loop_inputs = [x for x, _ in bundle.loops if x in names]
    grid_input = loop_inputs[0] if loop_inputs else names[0]
    fixed = {n: float(np.mean(ds.inputs[n])) for n in names if n != grid_input}
    lo, hi = float(np.min(ds.inputs[grid_input])), float(np.max(ds.inputs[grid_input]))
    grid = output_bounding_structure(fitted, {grid_input: np.linspace(lo, hi, analysis.grid_points), **fixed})
    idx = _subsample(len(ds), analysis.path_points)
    along = output_bounding_structure(fitted, {n: ds.inputs[n][idx] for n in names})
    return EquilibriumAnalysis(grid, grid_input, along, idx, ds.name, fixed)


def _branch_selector(eq: EquilibriumAnalysis, ds: Dataset, y: np.ndarray) -> np.ndarray:
    """φ at the path points: the declared multi-valued input, or sign(Δy) of ``y`` (N,) for an output-driven H."""
    if eq.path.phi_input in ds.inputs:
        return np.asarray(ds.inputs[eq.path.phi_input])[eq.path_index]
    return np.sign(np.diff(np.asarray(y, dtype=float), prepend=np.nan))[eq.path_index]


def analyse_sets(run: PipelineRun, bundle: DataBundle, analysis: AnalysisSettings) -> None:
    """Operating range per set; containment of the loop in the bounding structure and its distance from
    the branch that φ selects, for the simulated and the measured output."""
    fitted = run.fitted
    for name, sr in run.sets.items():
        ds = bundle.validation[name]
        idx = _subsample(len(ds), analysis.path_points)
        sr.operating_range = float(np.mean(operating_range(fitted, ds.input_matrix[idx])))
    eq = run.equilibria
    if eq is not None and eq.path_set in run.sets:
        lo, hi = eq.path.envelope()
        sim = run.sets[eq.path_set].simulation.y[eq.path_index]
        sr = run.sets[eq.path_set]
        sr.containment = containment(sim, lo, hi, tol=1e-6)
        ds = bundle.validation[eq.path_set]
        phi = _branch_selector(eq, ds, run.sets[eq.path_set].simulation.y)
        sr.branch_distance = branch_distance(sim, eq.path, phi)
        sr.measured_branch_distance = branch_distance(
            ds.output[eq.path_index], eq.path, _branch_selector(eq, ds, ds.output)
        )


def evaluate_fitted(run: PipelineRun, bundle: DataBundle, analysis: AnalysisSettings) -> PipelineRun:
    """Free run and one-step prediction of ``run.fitted`` on every validation set of ``bundle`` and the
    equilibria / bounding-structure analyses (an analysis error is recorded in ``run.analysis_error``), the
    residual correlation tests on the identification record and the parameter-uncertainty analysis; a model no
    better than useless gets status ``poor`` with the reason in ``run.poor`` (``experiment.quality``).
    Also what re-evaluates a saved model on its run's data (``workbench.experiment.replay``)."""
    bound = divergence_bound(bundle.identification.output, analysis.divergence_factor)
    for set_name, ds in bundle.validation.items():
        run.sets[set_name] = evaluate(run.fitted, ds, analysis, bound, bundle.loops)
        compare_unrefined(run.fitted, ds, run.sets[set_name], bound)
    run.residual_tests, run.residual_error = residual_tests(
        run.fitted, bundle.identification, analysis.residual_max_lag, bundle.multi_valued
    )
    run.poor = poor_reason(run.fitted, {k: sr.metrics["rrse"] for k, sr in run.sets.items()})
    if run.poor and run.status == "ok":
        run.status = "poor"
        log.warning("pipeline %s: poor model: %s", run.name, run.poor)
    if analysis.equilibria:
        try:
            run.equilibria = analyse_equilibria(run.fitted, bundle, analysis)
            analyse_sets(run, bundle, analysis)
        except (ValueError, ArithmeticError) as exc:
            run.analysis_error = f"{type(exc).__name__}: {exc}"
    source = ((run.description.details if run.description else None) or {}).get("covariance_source", "")
    try:
        run.uncertainty = uncertainty_analysis(run.fitted, run.equilibria, source)
    except (ValueError, ArithmeticError) as exc:
        run.analysis_error = f"uncertainty: {type(exc).__name__}: {exc}"
    return run


def run_pipeline(entry: PipelineSpec, bundle: DataBundle, analysis: AnalysisSettings, timeout: float) -> PipelineRun:
    """Fit, evaluate on every validation set and analyse one pipeline; failures are recorded, not raised."""
    name, pipeline = entry.name, entry.pipeline
    run = PipelineRun(name, entry.target)
    if isinstance(pipeline, Exception):
        run.status, run.error = "failed", f"config: {pipeline}"
        return run
    try:
        with time_limit(timeout, f"pipeline {name!r}"):
            t0 = time.perf_counter()
            run.fitted = pipeline.fit(bundle.identification)
            run.fit_seconds = time.perf_counter() - t0
            run.description = run.fitted.describe()
            evaluate_fitted(run, bundle, analysis)
    except Exception as exc:
        run.status = "timeout" if isinstance(exc, PipelineTimeout) else "failed"
        run.error = f"{type(exc).__name__}: {exc}"
        run.traceback = traceback.format_exc()
        log.error("pipeline %s failed: %s", name, run.error)
    return run


def _report_progress(
    spec: RunSpec, config: dict[str, Any], bundle: DataBundle, runs: dict[str, PipelineRun], run_id: str, env: Any
) -> None:
    """``spec.on_pipeline_done`` with the pipelines finished so far (``status: incomplete``)."""
    if spec.on_pipeline_done is None:
        return
    summary = make_summary(config, bundle, runs, run_id, env, None, spec.analysis, None)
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
    error = spec.error
    with blas_threads(int(spec.blas_threads or 1)):  # BLAS and OpenMP (torch); the fits inside keep it
        if error is None:
            try:
                bundle = build_data(spec.data, spec.seed, spec.data_cache)
                check_settings_against_data(spec, bundle)
            except ConfigError as exc:  # in the report: each caller says it once (the command line on stderr)
                error = str(exc)
                log.debug("%s", error)
        interrupted = None
        if error is None:
            runs, interrupted = fit_pipelines(
                spec, bundle, lambda done: _report_progress(spec, config, bundle, done, run_id, env)
            )
        comp = None
        if spec.compensation is not None and bundle is not None and not interrupted and error is None:
            comp = run_compensation(spec, bundle, runs)
    summary = make_summary(config, bundle, runs, run_id, env, error, spec.analysis, interrupted)
    if isinstance(comp, CompensationResult):
        summary["compensation"] = comp.summary
    elif comp is not None:
        summary["compensation"] = {"error": comp}
    md = summary_markdown(summary)
    failed = summary["status"] != "ok" or isinstance(comp, str)
    report = Report(config, bundle, runs, summary, md, run_id, failed=failed, analysis=spec.analysis, error=error)
    report.compensation = comp if isinstance(comp, CompensationResult) else None
    return report


def run_compensation(spec: RunSpec, bundle: DataBundle, runs: Mapping[str, PipelineRun]) -> CompensationResult | str:
    """The compensation experiment on the fitted models (``experiment/compensation.py``), or its error message."""
    fitted = {name: r.fitted for name, r in runs.items() if r.ok and r.fitted is not None}
    bound = divergence_bound(bundle.identification.output, spec.analysis.divergence_factor) * output_scale(
        bundle.identification
    )
    log.info("compensation: inverting %s", ", ".join(fitted) or "no model")
    try:
        return compensate(bundle, fitted, spec.compensation, spec.seed, bound)
    except (ValueError, ArithmeticError, KeyError) as exc:
        log.error("compensation failed: %s", exc)
        return f"{type(exc).__name__}: {exc}"
