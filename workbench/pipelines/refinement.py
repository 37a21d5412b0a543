"""The optional last step of every polynomial pipeline: simulation-error refinement of the parameters
(the ``refinement`` part, ``workbench.pipelines.parts.Refinement``; docs/design.md, "Simulation-error methods"), with the check of whether
the refined model's stability domain (constant inputs where it has a stable equilibrium) moved.

Extrapolation safeguard (identification information only): simulation-error refinement raises the
coefficients of cubic output/input terms, and a refined model can diverge on inputs slightly outside
the identification range. A refined model is therefore accepted only if its free run on the stress
record -- the identification inputs with every continuous (not multi-valued) input scaled by
``stress`` (default ``STRESS_SCALE``) -- stays within ``STRESS_BOUND``·max|y|. The ridge towards the start (``ridge``)
is raised along ``RIDGE_LADDER`` until a refinement passes; when none does, the start is kept.
"""

from __future__ import annotations

import dataclasses
import time

import numpy as np

from workbench.core.dataset import Dataset
from workbench.core.validation import nonnegative
from workbench.narx.equilibria import stability_domain
from workbench.narx.model import PolynomialNARX
from workbench.narx.refine import RefineResult, refine_simulation
from workbench.narx.sensitivity import free_run_sensitivity
from workbench.narx.steps import RefinementRecord
from workbench.narx.uncertainty import jacobian_covariance

#: constant-input points (rows of the identification record) at which the stability domain is compared
STABILITY_POINTS = 40
#: the stress record scales every continuous identification input by this factor
STRESS_SCALE = 1.5
#: a free run on the stress record beyond this multiple of max|y| (identification) fails the safeguard
STRESS_BOUND = 10.0
#: ridges tried after ``ridge`` (those above it), in order, until a refinement passes the stress test
RIDGE_LADDER = (1e-3, 1e-2, 1e-1)


def stability_points(train: Dataset, multi_valued: tuple[str, ...], n: int = STABILITY_POINTS) -> np.ndarray:
    """(G, n_inputs) constant inputs: ``n`` rows spread over the record, multi-valued inputs at each value."""
    U = train.input_matrix
    rows = U[np.unique(np.linspace(0, len(train) - 1, min(n, len(train))).round().astype(int))]
    for j, name in enumerate(train.input_names):
        if name in multi_valued:
            values = [v for v in np.unique(U[:, j]) if v != 0.0] or [0.0]
            rows = np.concatenate([np.where(np.arange(U.shape[1]) == j, v, rows) for v in values])
    return rows


def stress_inputs(train: Dataset, multi_valued: tuple[str, ...], scale: float = STRESS_SCALE) -> np.ndarray:
    """(N, n_inputs) identification inputs with every continuous (not multi-valued) input times ``scale``."""
    U = np.array(train.input_matrix, dtype=float)
    for j, name in enumerate(train.input_names):
        if name not in multi_valued:
            U[:, j] *= scale
    return U


def stress_peak(
    model: PolynomialNARX, U: np.ndarray, y0: np.ndarray, y_max: float, bound: float = STRESS_BOUND
) -> float:
    """max|ŷ| / ``y_max`` of the free run on the stress inputs ``U`` (N, n_inputs); inf beyond ``bound``·y_max."""
    run = model.simulate(U, y0[: model.max_lag], bound=bound * y_max)
    return float("inf") if run.diverged else float(np.max(np.abs(run.y))) / y_max


def _kept_start(res: RefineResult, why: str) -> RefineResult:
    """``res`` with the start as its model (nothing accepted), the after-figures set to the before-figures."""
    return dataclasses.replace(
        res,
        model=res.start,
        improved=False,
        success=False,
        free_run_rrse_after=res.free_run_rrse_before,
        one_step_rrse_after=res.one_step_rrse_before,
        message=f"{res.message}; {why}",
    )


def safeguarded_refinement(
    model: PolynomialNARX,
    train: Dataset,
    multi_valued: tuple[str, ...],
    *,
    max_nfev: int,
    ridge: float,
    stress: float = STRESS_SCALE,
    shooting: int = 0,
) -> RefineResult:
    """Refinement on ``train`` with the extrapolation safeguard (module docstring): the first ridge of
    ``ridge`` followed by the larger ``RIDGE_LADDER`` entries whose refined model passes the stress test.
    ``seconds``, ``nfev`` and ``njev`` of the result cover every rung tried. ``stress``: the stress record's
    factor on every continuous input; 0 turns the safeguard off (one refinement at ``ridge``). ``shooting`` > 0:
    the multi-step objective over segments of that many samples (``refine_simulation(shooting=)``; 0: the free
    run alone)."""
    opts = {"max_nfev": max_nfev, "shooting": int(shooting) if shooting else None}
    scale = nonnegative(stress, "stress")
    y = train.output
    if scale == 0:
        return refine_simulation(model, train.input_matrix, y, ridge=ridge, **opts)
    U_s = stress_inputs(train, multi_valued, scale)
    y_max = max(float(np.max(np.abs(y))), 1e-300)
    ladder = [float(ridge)] + [r for r in RIDGE_LADDER if r > ridge]
    verdicts: list[str] = []
    totals = {"nfev": 0, "njev": 0}
    t0 = time.perf_counter()
    head = f"safeguard ({scale:g}× continuous inputs, bound {STRESS_BOUND:g}·max|y|): "
    res = None
    for r in ladder:
        res = refine_simulation(model, train.input_matrix, y, ridge=r, **opts)
        totals["nfev"] += res.nfev
        totals["njev"] += res.njev
        peak = stress_peak(res.model, U_s, y, y_max, STRESS_BOUND)
        verdicts.append(f"ridge {r:g}: stress peak {peak:.3g}·max|y|")
        if np.isfinite(peak):
            return dataclasses.replace(
                res,
                message=f"{res.message}; {head}{', '.join(verdicts)} -> accepted",
                seconds=time.perf_counter() - t0,
                **totals,
            )
    assert res is not None
    res = dataclasses.replace(res, seconds=time.perf_counter() - t0, **totals)
    return _kept_start(res, f"{head}{', '.join(verdicts)} -> no refinement passes, start kept")


def refine_model(
    model: PolynomialNARX,
    train: Dataset,
    multi_valued: tuple[str, ...],
    *,
    max_nfev: int,
    ridge: float,
    stress: float = STRESS_SCALE,
    shooting: int = 0,
) -> tuple[PolynomialNARX, RefinementRecord]:
    """Refine ``model`` on the identification record ``train`` by simulation-error minimisation, safeguarded
    (``stress``, ``shooting`` of :func:`safeguarded_refinement`), with the stability domain before and after."""
    res = safeguarded_refinement(
        model, train, multi_valued, max_nfev=max_nfev, ridge=ridge, stress=stress, shooting=shooting
    )
    pts = stability_points(train, multi_valued)
    record = RefinementRecord(res, pts, stability_domain(model, pts), stability_domain(res.model, pts))
    # refined: the Gauss–Newton covariance at the new θ; kept start (same θ): the one-step estimate's
    cov = simulation_error_covariance(res.model, train) if res.improved else model.covariance
    return res.model.with_covariance(cov), record


def simulation_error_covariance(model: PolynomialNARX, train: Dataset) -> np.ndarray | None:
    """Gauss–Newton covariance σ̂²(JᵀJ)⁻¹ of a simulation-error estimate, J = ∂ŷ_s/∂θ the free-run
    sensitivities on ``train`` from sample ``max_lag`` (docs/design.md, "Model validation: uncertainty");
    None where the free run diverges or J is rank-deficient (no covariance is better than a wrong one).
    A ridge towards the start is not part of it (the covariance of the unregularised fit at this θ)."""
    L = model.max_lag
    run = free_run_sensitivity(model, train.input_matrix, train.output[:L])
    if run.diverged or run.S is None:
        return None
    try:
        return jacobian_covariance(run.S[L:], train.output[L:] - run.y[L:], [str(t) for t in model.terms])
    except ValueError:
        return None
