"""Typed settings of a comparison run (the Hydra schemas are these dataclasses; docs/design.md, "Config")."""

from __future__ import annotations

import math
from dataclasses import dataclass

from workbench.analysis.coverage import COVERAGE_QUANTILE
from workbench.core.validation import boolean, fraction, integer, positive_number
from workbench.narx.stability import EXCURSION_LIMIT, KSTEP_HORIZON

#: the largest grid of the bounding-structure analysis (each point solves for the equilibria of every
#: branch; 10^4 points take minutes, 10^8 would run for days)
MAX_GRID_POINTS = 10_000


def _positive_int(name: str, value: object, minimum: int, maximum: int | None = None) -> None:
    """ValueError naming ``analysis.<name>`` unless ``value`` is an int >= ``minimum`` (and <= ``maximum``)."""
    integer(value, f"analysis.{name}", minimum)
    if maximum is not None and value > maximum:
        raise ValueError(f"analysis.{name}={value} is above the limit of {maximum} (checked before computing)")


@dataclass
class AnalysisSettings:
    """Post-fit analysis: bounding structures, loops, operating range, local memory, divergence.

    ``loop_set``: validation set whose loop is analysed against the bounding structure;
    ``grid_points``/``path_points``: equilibria over a grid of the velocity input / along the loop record;
    (the multi-valued input φ and the input the grid runs over are the data's declarations,
    ``data.multi_valued`` and ``data.loops``);
    ``local_memory_window``: samples after a reversal of x counted as "near" (local memory);
    ``equilibria``: run the equilibrium analysis at all;
    ``divergence_factor``: |y| > factor × max |identification output| counts as a diverged free run;
    ``residual_max_lag``: lags −L..L of the residual correlation tests (docs/design.md, "Model validation");
    ``kstep_horizon``: the stability verdict's horizon H: k-step predictions for every k = 1..H from every
    measured start (capped at a record's length); ``kstep_excursion_limit``: their span over the measured
    output's span above which they count as unbounded (docs/design.md, "Stability as a verdict");
    ``coverage_quantile``: α of the identification inputs' coverage [q(α), q(1 − α)] per channel, against which
    each free-run error is split into inside and outside (docs/design.md, "Model validation", *Coverage split*).

    Validated on construction (``ValueError`` naming ``analysis.<key>``): a grid of fewer than 2 points
    would silently drop the analysis, and one above ``MAX_GRID_POINTS`` would run for days.
    """

    loop_set: str = "sine_1hz"
    grid_points: int = 41
    path_points: int = 150
    local_memory_window: int = 25
    equilibria: bool = True
    divergence_factor: float = 100.0
    residual_max_lag: int = 20
    kstep_horizon: int = KSTEP_HORIZON
    kstep_excursion_limit: float = EXCURSION_LIMIT
    coverage_quantile: float = COVERAGE_QUANTILE

    def __post_init__(self) -> None:
        _positive_int("grid_points", self.grid_points, 2, MAX_GRID_POINTS)
        _positive_int("path_points", self.path_points, 2)
        _positive_int("local_memory_window", self.local_memory_window, 1)
        _positive_int("residual_max_lag", self.residual_max_lag, 1)
        _positive_int("kstep_horizon", self.kstep_horizon, 1)
        positive_number(self.kstep_excursion_limit, "analysis.kstep_excursion_limit")
        if self.kstep_excursion_limit < 1:  # the measured output's own span is 1
            raise ValueError(
                f"analysis.kstep_excursion_limit must be >= 1 (the measured output's span), got "
                f"{self.kstep_excursion_limit!r}"
            )
        if fraction(self.coverage_quantile, "analysis.coverage_quantile") >= 0.5:
            raise ValueError(f"analysis.coverage_quantile must lie in [0, 0.5), got {self.coverage_quantile!r}")
        for key in ("loop_set",):
            v = getattr(self, key)
            if not isinstance(v, str) or not v.strip():
                raise ValueError(f"analysis.{key} must be a non-empty name, got {v!r}")
        boolean(self.equilibria, "analysis.equilibria")
        positive_number(self.divergence_factor, "analysis.divergence_factor")
        if self.divergence_factor < 1:  # the bound would lie below the identification output's own peak
            raise ValueError(
                f"analysis.divergence_factor must be >= 1, got {self.divergence_factor!r}: a bound below the "
                "largest |output| of the identification data would mark a correct free run diverged"
            )


def pipeline_jobs(value: object, n_pipelines: int, cores: int, multirun: bool) -> int:
    """Worker processes for ``n_pipelines`` pipelines from the ``pipeline_jobs`` setting: an integer >= 1
    (at most one per pipeline), or ``"auto"``: ``min(cores, n_pipelines)``, and 1 in a multirun job (its
    launcher runs jobs side by side already); ValueError naming the key for anything else."""
    if value == "auto":
        return 1 if multirun else max(1, min(cores, n_pipelines))
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise ValueError(f"pipeline_jobs must be an integer >= 1 or 'auto', got {value!r}")
    return max(1, min(value, n_pipelines))


def check_run_limits(blas_threads: object, pipeline_timeout_s: object) -> None:
    """``blas_threads`` an integer >= 1 and ``pipeline_timeout_s`` a number > 0 (``0``: no limit);
    ValueError naming the key otherwise (a negative timeout or zero threads would be ignored)."""
    if isinstance(blas_threads, bool) or not isinstance(blas_threads, int) or blas_threads < 1:
        raise ValueError(f"blas_threads must be an integer >= 1, got {blas_threads!r}")
    t = pipeline_timeout_s
    if isinstance(t, bool) or not isinstance(t, (int, float)) or not (t >= 0 and math.isfinite(t)):
        raise ValueError(f"pipeline_timeout_s must be a number of seconds > 0 (0: no limit), got {t!r}")
