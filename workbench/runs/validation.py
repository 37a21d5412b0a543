"""Model validation as the field does it, for every fitted model of a run (docs/design.md, "Model
validation"): residual correlation tests on the identification record, k-step-ahead prediction errors
per validation record, and the uncertainty of the parameters, cluster coefficients, equilibria and
stability bounds. Pure functions of a fitted model and the data; the runner stores what they return.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from workbench.analysis.residuals import ResidualAnalysis, residual_analysis
from workbench.analysis.uncertainty import (
    ClusterUncertainty,
    StabilityBounds,
    cluster_uncertainty,
    equilibrium_standard_errors,
    stability_bounds,
)
from workbench.core.metrics import rrse
from workbench.data import Dataset
from workbench.narx.stability import EXCURSION_LIMIT, KStepProfile, k_step_profile
from workbench.narx.uncertainty import Z95
from workbench.pipelines.base import Fitted
from workbench.runs.results import EquilibriumAnalysis

#: horizons k of the RRSE-against-k curve (plus the free run); the summary table reports SUMMARY_STEPS
PREDICTION_STEPS = (1, 2, 3, 5, 10, 20, 50, 100)
SUMMARY_STEPS = (1, 5, 20)
FREE = "free"


def k_step_rrse(
    fitted: Fitted,
    ds: Dataset,
    steps: Sequence[int] = PREDICTION_STEPS,
    bound: float | None = None,
    *,
    one_step: np.ndarray | None = None,
    free_run: np.ndarray | None = None,
) -> dict[str, float]:
    """RRSE of the k-step-ahead prediction on ``ds`` for each k in ``steps`` and the free run (key "free"):
    {"1": ..., "2": ..., "free": ...}; inf where a prediction diverged. Horizons at or beyond N − max_lag are
    the free run and are left out. The horizons k > 1 come from one recursion of max(k) steps
    (``fitted.predict_horizons``); ``one_step`` / ``free_run`` (N,), where the caller already has them, are
    used for k = 1 and "free" instead of being computed again."""
    return k_step_validation(fitted, ds, steps, bound, one_step=one_step, free_run=free_run)[0]


def k_step_validation(
    fitted: Fitted,
    ds: Dataset,
    steps: Sequence[int] = PREDICTION_STEPS,
    bound: float | None = None,
    *,
    horizon: int = 0,
    excursion_limit: float = EXCURSION_LIMIT,
    one_step: np.ndarray | None = None,
    free_run: np.ndarray | None = None,
) -> tuple[dict[str, float], KStepProfile | None]:
    """:func:`k_step_rrse`'s figures and, for ``horizon`` H > 0, the :class:`~workbench.narx.stability.KStepProfile`
    of every k = 1..H (capped at N − max_lag − 1) with the excursion ``excursion_limit`` (docs/design.md,
    "Stability as a verdict"), all from **one** recursion of max(H, max(steps)) steps; ``(rrse, None)`` for
    H = 0 or a record too short for any k."""
    n, L = len(ds) - fitted.max_lag, fitted.max_lag
    ks = [int(k) for k in steps if k < n]
    H = min(int(horizon), n - 1)
    every = list(range(2, H + 1)) if H > 0 else []
    longer = sorted({k for k in ks if k > 1} | set(every))
    pred: dict[int, np.ndarray] = dict(fitted.predict_horizons(ds, longer, bound=bound)) if longer else {}
    if 1 in ks or H > 0:
        pred[1] = fitted.predict_one_step(ds) if one_step is None else one_step
    free = fitted.predict(ds, steps=None, bound=bound) if free_run is None else free_run
    out = {str(k): rrse(ds.output, pred[k], L) for k in ks}
    out[FREE] = rrse(ds.output, free, L)
    profile = k_step_profile({k: pred[k] for k in range(1, H + 1)}, ds.output, L, excursion_limit) if H > 0 else None
    return out, profile


def residual_tests(
    fitted: Fitted, ds: Dataset, max_lag: int, multi_valued: str | None
) -> tuple[list[ResidualAnalysis], str | None]:
    """The correlation tests of each one-step predictor's residuals on ``ds`` (the identification record),
    against every input; with why they could not be computed (None when they were)."""
    L = fitted.max_lag
    inputs = {n: np.asarray(ds.inputs[n], dtype=float)[L:] for n in fitted.input_names}
    out = []
    for predictor, xi in fitted.one_step_residuals(ds).items():
        if not np.all(np.isfinite(xi)):
            return out, f"the {predictor} residuals are not finite on {ds.name}"
        lag = min(max_lag, len(xi) // 2 - 1)
        out.append(residual_analysis(predictor, ds.name, xi, inputs, lag, [multi_valued] if multi_valued else []))
    return out, None


@dataclass
class UncertaintyAnalysis:
    """Parameter standard errors and their consequences for one polynomial model.

    ``parameters``: term -> (θ, s.e.); ``clusters``; ``equilibria_se``: per branch of the grid bounding
    structure (G, R) standard errors (the band is ȳ ± 1.96 s.e.); ``stability``: the ends of the stability
    domain in the grid-input × φ monomial, where the model has the paper's form; ``not_applicable``:
    analysis -> why not.
    """

    parameters: dict[str, tuple[float, float]]
    source: str
    labels: dict[str, str] = field(default_factory=dict)  # term -> its printed form with the channel names
    clusters: ClusterUncertainty | None = None
    equilibria_se: dict[str, np.ndarray] = field(default_factory=dict)
    equilibria_stable: dict[str, np.ndarray] = field(default_factory=dict)  # per branch (G, R): stable
    stability: StabilityBounds | None = None
    stability_names: tuple[str, ...] = ()
    not_applicable: dict[str, str] = field(default_factory=dict)

    def _stable_se(self, branch: str) -> dict[str, float] | None:
        """Median and largest s.e. of the stable equilibria of ``branch`` (an unstable one near a fold has a
        s.e. without bound: 1 − ∂F/∂ȳ → 0), None without any."""
        se = self.equilibria_se[branch]
        v = se[self.equilibria_stable.get(branch, np.zeros(se.shape, bool)) & np.isfinite(se)]
        return {"median": float(np.median(v)), "max": float(np.max(v))} if v.size else None

    def to_dict(self) -> dict:
        """The summary's JSON form: per term its value, s.e. and 95 % interval θ ± 1.96 s.e. and printed
        label; the clusters' uncertainty; the stability bounds with their channels and statement (None
        without); per branch the median and largest s.e. of the stable equilibria; ``not_applicable``
        when some analysis was not."""
        out: dict = {
            "source": self.source,
            "parameters": {
                t: {"value": v, "se": s, "ci95": [v - Z95 * s, v + Z95 * s], "label": self.labels.get(t, t)}
                for t, (v, s) in self.parameters.items()
            },
            "clusters": self.clusters.to_dict() if self.clusters is not None else None,
            "stability_bounds": None,
            "equilibria_se_stable": {b: self._stable_se(b) for b in self.equilibria_se},
        }
        if self.stability is not None:
            out["stability_bounds"] = {
                **self.stability.to_dict(),
                "channels": list(self.stability_names),
                "statement": self.stability.statement(),
            }
        if self.not_applicable:
            out["not_applicable"] = dict(self.not_applicable)
        return out


def uncertainty_analysis(fitted: Fitted, eq: EquilibriumAnalysis | None, source: str) -> UncertaintyAnalysis | None:
    """The delta-method consequences of ``fitted``'s parameter covariance (None for a model without a
    polynomial form or without a covariance: nothing to carry)."""
    model = fitted.polynomial()
    if model is None or model.covariance is None:
        return None
    se = model.standard_errors
    out = UncertaintyAnalysis({str(t): (float(v), float(s)) for t, v, s in zip(model.terms, model.theta, se)}, source)
    labels = getattr(fitted, "term_labels", None)
    out.labels = labels() if labels is not None else {}
    out.clusters = cluster_uncertainty(model)
    if eq is None:
        out.not_applicable["equilibria"] = "no bounding structure analysed"
        return out
    out.equilibria_se = equilibrium_standard_errors(model, eq.grid)
    out.equilibria_stable = {b: np.asarray(br.stable, bool) for b, br in eq.grid.branches.items()}
    names = list(eq.grid.input_names)
    if eq.grid.phi_input not in names:  # φ = sign(Δy) of the output: eq. (22)'s form has an input φ
        out.not_applicable["stability_bounds"] = "the bounding structure's φ is the output's sign(Δy), not an input"
        return out
    mono = [model.inputs[names.index(eq.grid_input)], model.inputs[names.index(eq.grid.phi_input)]]
    try:
        out.stability = stability_bounds(model, mono)
        out.stability_names = (eq.grid_input, eq.grid.phi_input)
    except ValueError as exc:
        out.not_applicable["stability_bounds"] = f"the model is not of the form of eq. (22): {exc}"
    return out
