"""Result objects of a comparison run: per set, per pipeline, and the whole report.

The runner (:mod:`workbench.runs.runner`) produces them; the summary, the recording
(:mod:`workbench.tracking`) and the application's writers only read them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.analysis.hysteresis import BoundingStructure
from workbench.core.results import ModelDescription, SimulationResult
from workbench.data import DataBundle
from workbench.narx.stability import KStepProfile
from workbench.pipelines.base import Fitted
from workbench.runs.settings import AnalysisSettings


@dataclass
class SetResult:
    """One pipeline on one validation set."""

    name: str
    simulation: SimulationResult
    one_step: np.ndarray
    metrics: dict[str, float]
    simulate_seconds: float
    loop_area: dict[str, float | None] = field(default_factory=dict)
    local_memory: dict[str, float] | None = None
    operating_range: float | None = None
    containment: float | None = None
    branch_distance: float | None = None  # RMS(ŷ - ȳ_active)/RMS(ŷ) along the loop record
    measured_branch_distance: float | None = None  # the same for the measured output
    not_applicable: dict[str, str] = field(default_factory=dict)  # analysis -> why it does not apply here
    # free-run RRSE inside / outside the identification inputs' coverage (analysis.coverage.CoverageSplit.to_dict)
    coverage: dict[str, float | None] | None = None
    unrefined: SimulationResult | None = None  # free run of the model before simulation-error refinement
    k_step_rrse: dict[str, float] = field(default_factory=dict)  # "1", "2", ..., "free" -> RRSE of ŷ_k
    k_step_profile: KStepProfile | None = None  # every k = 1..horizon: RRSE and excursion (stability verdict)


@dataclass
class EquilibriumAnalysis:
    """Bounding structure on a grid of the velocity input, and along the loop record."""

    grid: BoundingStructure
    grid_input: str
    path: BoundingStructure
    path_index: np.ndarray
    path_set: str
    fixed: dict[str, float]


@dataclass
class PipelineRun:
    """One pipeline of a run: status (ok | poor | failed | timeout), the fitted model and its evaluation;
    ``poor``: why the model is useless as a simulator (:mod:`workbench.runs.quality`), else None."""

    name: str
    target: str
    status: str = "ok"
    error: str | None = None
    traceback: str | None = None
    fitted: Fitted | None = None
    description: ModelDescription | None = None
    fit_seconds: float = 0.0
    sets: dict[str, SetResult] = field(default_factory=dict)
    equilibria: EquilibriumAnalysis | None = None
    analysis_error: str | None = None
    residual_tests: list[Any] = field(default_factory=list)  # ResidualAnalysis per one-step predictor
    residual_error: str | None = None  # why the correlation tests could not be computed
    uncertainty: Any = None  # runs.validation.UncertaintyAnalysis (polynomial models with a covariance)
    poor: str | None = None

    @property
    def ok(self) -> bool:
        """Fitted and evaluated (a poor model is a result, not a failure)."""
        return self.status in ("ok", "poor")


@dataclass
class Report:
    """Everything a run computed. ``config`` is the resolved configuration as recorded in the summary;
    ``output_dir``/``files`` are filled in by whoever writes the outputs (``workbench.app``)."""

    config: dict[str, Any]
    data: DataBundle | None
    runs: dict[str, PipelineRun]
    summary: dict[str, Any]
    summary_markdown: str
    run_id: str
    failed: bool
    analysis: AnalysisSettings = field(default_factory=AnalysisSettings)
    error: str | None = None
    output_dir: Path | None = None
    files: dict[str, str] = field(default_factory=dict)
    compensation: Any = None  # experiment=compensation: an ``runs.compensation.CompensationResult``
