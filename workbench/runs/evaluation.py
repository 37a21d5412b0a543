"""One pipeline of a comparison fitted and judged: ``run_pipeline(entry, bundle, analysis, timeout) -> PipelineRun``.

What the serial runner (:mod:`workbench.runs.runner`) and the worker processes
(:mod:`workbench.runs.workers`) both run for each pipeline: the fit under the run's time limit
(:func:`time_limit`, SIGALRM), the free run, one-step and k-step prediction on every validation set with their
metrics, the residual tests, the bounding-structure analyses (:mod:`workbench.runs.equilibria`) and the
parameter uncertainty. A failure (exception, timeout) is recorded in the :class:`PipelineRun`, never raised.
"""

from __future__ import annotations

import contextlib
import logging
import signal
import time
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.analysis.coverage import InputCoverage, coverage_split
from workbench.analysis.hysteresis import local_memory
from workbench.core.metrics import all_metrics, physical_metrics, rrse
from workbench.core.validation import divergence_bound
from workbench.data import DataBundle, Dataset, Scaling
from workbench.pipelines.base import Fitted, Pipeline
from workbench.runs.equilibria import analyse_equilibria, analyse_sets
from workbench.runs.quality import poor_reason
from workbench.runs.results import PipelineRun, SetResult
from workbench.runs.settings import AnalysisSettings
from workbench.runs.summary import loop_analysis
from workbench.runs.validation import k_step_validation, residual_tests, uncertainty_analysis

log = logging.getLogger("workbench.runs")

__all__ = ["PipelineSpec", "PipelineTimeout", "evaluate", "evaluate_fitted", "output_scale", "run_pipeline"]


class PipelineTimeout(Exception):
    """A pipeline ran past ``pipeline_timeout_s``."""


@dataclass(frozen=True)
class PipelineSpec:
    """One entry of the comparison: its name, the constructor path, and either the constructed ``pipeline`` or
    the ``error`` its construction raised (a bad constructor argument fails that pipeline only).

    Exactly one of ``pipeline`` and ``error`` is set (:meth:`failed` builds the second kind)."""

    name: str
    target: str
    pipeline: Pipeline | None = None
    error: str | None = None

    def __post_init__(self) -> None:
        if (self.pipeline is None) == (self.error is None):
            raise ValueError(f"pipeline {self.name!r}: give either the pipeline or its construction error, not both")

    @classmethod
    def failed(cls, name: str, target: str, exc: BaseException) -> PipelineSpec:
        """The entry of a pipeline whose construction raised ``exc`` (its message kept)."""
        return cls(name, target, error=str(exc))


@contextlib.contextmanager
def time_limit(seconds: float, what: str) -> Iterator[None]:
    """Raise :class:`PipelineTimeout` in the main thread after ``seconds`` (SIGALRM; no-op elsewhere, and
    where another SIGALRM handler is installed)."""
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
    coverage: InputCoverage | None = None,
) -> SetResult:
    """Free run and one-step prediction of ``fitted`` on ``ds`` with their metrics (and RMSE/MAE in the
    output's unit), the areas of the declared ``loops``, local memory (reversals of the first loop's x) and the
    free-run error split by the identification inputs' ``coverage`` (:mod:`workbench.analysis.coverage`)."""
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
    if coverage is not None and not sim.diverged:
        out.coverage = coverage_split(ds.output, sim.y, coverage.outside(ds.input_matrix), skip).to_dict()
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


def evaluate_fitted(run: PipelineRun, bundle: DataBundle, analysis: AnalysisSettings) -> PipelineRun:
    """Free run and one-step prediction of ``run.fitted`` on every validation set of ``bundle`` and the
    equilibria / bounding-structure analyses (an analysis error is recorded in ``run.analysis_error``), the
    residual correlation tests on the identification record and the parameter-uncertainty analysis; a model no
    better than useless gets status ``poor`` with the reason in ``run.poor`` (``runs.quality``).
    Also what re-evaluates a saved model on its run's data (``workbench.runs.replay``)."""
    bound = divergence_bound(bundle.identification.output, analysis.divergence_factor)
    ident = bundle.identification
    coverage = InputCoverage.of_record(ident.input_matrix, ident.input_names, analysis.coverage_quantile)
    for set_name, ds in bundle.validation.items():
        run.sets[set_name] = evaluate(run.fitted, ds, analysis, bound, bundle.loops, coverage)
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
    """Fit ``entry``'s pipeline on ``bundle.identification`` (within ``timeout`` seconds, 0: none), evaluate it on
    every validation set and analyse it (:func:`evaluate_fitted`); failures are recorded, not raised."""
    run = PipelineRun(entry.name, entry.target)
    if entry.pipeline is None:
        run.status, run.error = "failed", f"config: {entry.error}"
        return run
    try:
        with time_limit(timeout, f"pipeline {entry.name!r}"):
            t0 = time.perf_counter()
            run.fitted = entry.pipeline.fit(bundle.identification)
            run.fit_seconds = time.perf_counter() - t0
            run.description = run.fitted.describe()
            evaluate_fitted(run, bundle, analysis)
    except Exception as exc:
        run.status = "timeout" if isinstance(exc, PipelineTimeout) else "failed"
        run.error = f"{type(exc).__name__}: {exc}"
        run.traceback = traceback.format_exc()
        log.error("pipeline %s failed: %s", entry.name, run.error)
    return run
