"""The run summary ``summary.json`` (JSON-safe, timings under ``*_seconds`` keys); its Markdown rendering is
:mod:`workbench.runs.summary_markdown`.

Pure functions of the run's results (:mod:`workbench.runs.results`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from workbench.analysis.hysteresis import last_cycle, loop_area
from workbench.core.io import json_safe
from workbench.data import DataBundle, Dataset
from workbench.narx.stability import lag_part
from workbench.pipelines.base import Fitted
from workbench.runs.baselines import add_linear_ratios
from workbench.runs.results import EquilibriumAnalysis, PipelineRun
from workbench.runs.settings import AnalysisSettings

SUMMARY_SCHEMA = "workbench.summary/1"


def loop_key(pair: tuple[str, str]) -> str:
    """The summary key of loop pair (x, y): ``f"{y}-{x}"`` (the damper: ``"F-x"``, ``"F-v"``)."""
    return f"{pair[1]}-{pair[0]}"


def loop_analysis(
    ds: Dataset, y: np.ndarray, loops: Sequence[tuple[str, str]]
) -> tuple[dict[str, float | None], dict[str, str]]:
    """Loop areas |∮ b da| of every declared pair (a, b) over the last full cycle of the first pair's
    x channel (the damper: x; the oscillator: u), with ``y`` (N,) in place of the output channel and the
    recorded channels elsewhere; and why the loops do not apply, when they do not ({"loop_area": why})."""
    if not loops:
        return {}, {"loop_area": "no loop pair declared by the data"}
    ref = loops[0][0]
    chans = ds.channels
    try:
        cyc = last_cycle(chans[ref])
    except ValueError:
        return {}, {"loop_area": f"{ref} holds no complete cycle (fewer than two maxima)"}

    def values(name: str) -> np.ndarray:
        return np.asarray(y if name == ds.output_name else chans[name])

    return {loop_key(p): loop_area(values(p[0])[cyc], values(p[1])[cyc]) for p in loops}, {}


def loop_areas(ds: Dataset, y: np.ndarray, loops: Sequence[tuple[str, str]]) -> dict[str, float | None]:
    """The areas of :func:`loop_analysis` (empty where loops do not apply)."""
    return loop_analysis(ds, y, loops)[0]


def bounding_structure_reason(
    input_names: Sequence[str], multi_valued: str | None, output_driven: bool = False
) -> str | None:
    """Why a model with inputs ``input_names`` has no bounding structure on data declaring
    ``multi_valued`` (None: it has one). ``output_driven``: the model has factors of sign(Δy)/|Δy|, whose
    branches need no multi-valued input (docs/design.md, "Output-driven hysteresis")."""
    if output_driven and multi_valued is None:
        return None if input_names else "the model has no input to run the bounding structure over"
    if multi_valued is None:
        return "no multi-valued input declared: no bounding structure"
    if multi_valued not in input_names:
        return f"the model has no input {multi_valued!r} (the declared multi-valued input): no bounding structure"
    if len(input_names) < 2:
        return f"the model has no input besides {multi_valued!r} to run the bounding structure over"
    return None


def output_driven(fitted: Any) -> bool:
    """Whether a fitted model's recursion has factors of its output's increments, sign(Δy) or |Δy|."""
    return bool(getattr(getattr(fitted, "model", None), "output_driven", False))


def _selection_summary(fitted: Fitted) -> dict[str, Any]:
    steps = fitted.steps
    out: dict[str, Any] = {}
    sel = steps.selection
    if sel is not None:
        out["criterion"] = sel.criterion
        out["rule"] = sel.rule
        out["chosen_size"] = sel.chosen_size
        out["terms_in_err_order"] = [str(t) for t in sel.terms]
        out["err"] = sel.err.tolist()
    pool = steps.pool
    if pool is not None:
        out["candidates"] = pool.n_generated
        out["candidates_after_dedupe"] = len(pool.terms)
        out["removed_duplicates"] = [[str(a), str(b)] for a, b in pool.dedupe.removed]
    ev = steps.evolution
    if ev is not None:
        out["clusters_evaluated"] = len(ev.clusters)
        out["candidate_clusters"] = len(ev.all_clusters)
        out["genuine_clusters"] = [str(c) for c in ev.genuine]
        out["cluster_verdicts"] = {str(c): v for c, v in ev.verdicts.items() if v != "absent"}
    if steps.sign_reduction is not None:
        out["sign_reduction"] = steps.sign_reduction.to_dict()
    if steps.sem is not None:
        sem = steps.sem
        out["sem"] = {
            "criterion": sem.criterion,
            "chosen_step": sem.chosen_step,
            "message": sem.message,
            "evaluations": sem.n_evaluations,
            "prerank": [str(t) for t in sem.ranked],
            "history": sem.history_table(),
            "selection_seconds": sem.seconds,
        }
    if steps.choice is not None:
        out["choice"] = steps.choice.to_dict()
    out["chosen_by"] = "validation free-run RRSE" if steps.choice is not None else out.get("criterion")
    if steps.refinement is not None:
        out["refinement"] = steps.refinement.summary()
    if steps.orders is not None:
        out["orders"] = steps.orders.summary()
    els = steps.els
    if els is not None:
        out["els"] = {
            "iterations": els.iterations,
            "converged": els.converged,
            "noise_terms": [str(t) for t in els.noise_terms],
        }
    training = fitted.training_
    if training is not None:
        out["training"] = {k: v for k, v in vars(training).items() if isinstance(v, (int, float, str, bool))}
    return out


def _degree(fitted: Fitted) -> int | None:
    """The largest total degree of a polynomial model's process terms (1: a linear model); None for a network."""
    model = fitted.polynomial()
    return None if model is None else max((t.degree for t in model.terms), default=0)


def _equations(fitted: Fitted) -> dict[str, str] | None:
    """The model's equation in physical and in normalised units (polynomial models; None otherwise)."""
    equation = getattr(fitted, "equation", None)
    if equation is None:
        return None
    return {"physical": equation(), "normalised": equation(scaled=True), "latex": equation(latex=True)}


def _equilibria_summary(eq: EquilibriumAnalysis | None) -> dict[str, Any] | None:
    if eq is None:
        return None
    out = {"grid_input": eq.grid_input, "fixed_inputs": eq.fixed, "path_set": eq.path_set, "branches": {}}
    out["phi"] = eq.grid.phi_input
    for name, br in eq.grid.branches.items():
        g = br.points[:, eq.grid.input_names.index(eq.grid_input)]
        reach = g > 0 if br.phi > 0 else g < 0  # the half of the grid where φ = sign(v) is consistent
        if eq.grid.phi_input not in eq.grid.input_names:  # φ = sign(Δy): every grid point can be on either branch
            reach = np.ones_like(g, dtype=bool)
        has = br.stable.any(axis=1)
        out["branches"][name] = {
            "phi": br.phi,
            "stable_fraction": float(np.mean(has)),
            "stable_fraction_consistent_half": float(np.mean(has[reach])) if reach.any() else None,
            "max_equilibria_per_point": int(np.max(np.sum(np.isfinite(br.y), axis=1))),
        }
    return out


def _set_summary(s: Any, bundle: DataBundle | None) -> dict[str, Any]:
    """One pipeline on one validation set: metrics (``rmse_physical``/``mae_physical`` in ``unit``), loops,
    local memory, equilibria-based measures, and ``not_applicable`` (analysis -> why) where some do not apply."""
    ds = bundle.validation.get(s.name) if bundle is not None else None
    out = {
        **s.metrics,
        "unit": ds.units.get(ds.output_name, "") if ds is not None else "",
        "diverged": s.simulation.diverged,
        "diverged_at": s.simulation.diverged_at,
        "simulate_seconds": s.simulate_seconds,
        "loop_area": s.loop_area,
        "local_memory": s.local_memory,
        "coverage": s.coverage,
        "operating_range": s.operating_range,
        "containment": s.containment,
        "branch_distance": s.branch_distance,
        "measured_branch_distance": s.measured_branch_distance,
        "k_step_rrse": dict(s.k_step_rrse),
        "k_step_stability": s.k_step_profile.to_dict() if s.k_step_profile is not None else None,
    }
    if s.not_applicable:
        out["not_applicable"] = dict(s.not_applicable)
    return out


def make_summary(
    cfg: dict[str, Any],
    bundle: DataBundle | None,
    runs: Mapping[str, PipelineRun],
    run_id: str,
    env: Mapping[str, Any],
    error: str | None = None,
    analysis: AnalysisSettings | None = None,
    interrupted: str | None = None,
) -> dict[str, Any]:
    """The JSON document of a run (schema ``workbench.summary/1``); ``cfg`` is recorded as given.

    ``interrupted``: where a KeyboardInterrupt stopped the run (the pipelines finished before it are kept;
    the one interrupted and those after it have status ``interrupted``/``not run``).
    """
    analysis = analysis or AnalysisSettings()
    pipelines = {name: _pipeline_summary(r, bundle, analysis) for name, r in runs.items()}
    linear = add_linear_ratios(pipelines)  # per set: the best linear baseline; each model's ratio to it
    failed = [n for n, r in runs.items() if not r.ok]
    return json_safe(
        {
            "schema": SUMMARY_SCHEMA,
            "run_id": run_id,
            "status": "interrupted" if interrupted else ("failed" if (failed or error) else "ok"),
            "error": error,
            "failed_pipelines": failed,
            "interrupted": interrupted,
            "seed": cfg.get("seed"),
            "config": cfg,
            "data": _data_summary(bundle) if bundle is not None else None,
            "pipelines": pipelines,
            "linear_baselines": linear,
            "environment": dict(env),
        }
    )


def _pipeline_summary(r: PipelineRun, bundle: DataBundle | None, analysis: AnalysisSettings) -> dict[str, Any]:
    """One pipeline's entry: status, model, stability, per-set metrics, selection record, equilibria."""
    entry: dict[str, Any] = {"target": r.target, "status": r.status, "error": r.error, "poor": r.poor}
    if r.fitted is None:
        return entry
    d = r.description
    entry.update(
        {
            "n_parameters": d.n_parameters if d else None,
            "n_terms": d.n_terms if d else None,
            "model": d.text if d else None,
            "equations": _equations(r.fitted),
            "polynomial_degree": _degree(r.fitted),
            "fit_seconds": r.fit_seconds,
            "data_fingerprint": bundle.fingerprint if bundle else None,
            # None = not evaluated (no validation set): never "stable" without a free run
            "stable_in_free_run": bool(all(not s.simulation.diverged for s in r.sets.values())) if r.sets else None,
            **stability_verdict(r, analysis),
            "validation_sets_evaluated": len(r.sets),
            "diverged_sets": [k for k, s in r.sets.items() if s.simulation.diverged],
            "validation": {k: _set_summary(s, bundle) for k, s in r.sets.items()},
            "selection": _selection_summary(r.fitted),
            "equilibria": _equilibria_summary(r.equilibria),
            "analysis_error": r.analysis_error,
            "residual_tests": [a.to_dict() for a in r.residual_tests],
            "residual_tests_error": r.residual_error,
            "uncertainty": r.uncertainty.to_dict() if r.uncertainty is not None else None,
        }
    )
    names = tuple(r.fitted.input_names)
    why = bounding_structure_reason(names, bundle.multi_valued, output_driven(r.fitted)) if bundle else None
    if why and analysis.equilibria:
        entry["not_applicable"] = {"bounding_structure": why}
    return entry


def stability_verdict(r: PipelineRun, analysis: AnalysisSettings) -> dict[str, Any]:
    """``stable``: the free run bounded on every set **and** the k-step predictions (k = 1..horizon, every
    measured start) bounded on every set (docs/design.md, "Stability as a verdict"); None without a set.
    ``stability``: the horizon, the largest excursion (span of the predictions over the measured output's
    span) with its set, the largest k-step RRSE with its k and set, and the lag part of an output polynomial."""
    profiles = {k: s.k_step_profile for k, s in r.sets.items() if s.k_step_profile is not None}
    free_ok = all(not s.simulation.diverged for s in r.sets.values())
    stable = bool(free_ok and len(profiles) == len(r.sets) and all(p.bounded for p in profiles.values()))
    info: dict[str, Any] = {"horizon": analysis.kstep_horizon, "excursion_limit": analysis.kstep_excursion_limit}
    if profiles:
        ex = max(profiles, key=lambda k: profiles[k].excursion)
        worst = max(profiles, key=lambda k: profiles[k].max_rrse)
        info.update(
            largest_excursion=profiles[ex].excursion,
            largest_excursion_set=ex,
            max_k_step_rrse=profiles[worst].max_rrse,
            max_k_step_rrse_k=profiles[worst].worst_k,
            max_k_step_rrse_set=worst,
            unbounded_sets=[k for k, p in profiles.items() if not p.bounded],
        )
    model = r.fitted.polynomial() if r.fitted is not None else None
    info["lag_part"] = lag_part(model.output, model.terms, model.theta).to_dict() if model is not None else None
    return {"stable": stable if r.sets else None, "stability": info}


def _data_summary(bundle: DataBundle) -> dict[str, Any]:
    """The data's fingerprint, channels, units, declarations, scaling and each validation record's measured loops."""
    measured = {}
    for k, ds in bundle.validation.items():
        areas, why = loop_analysis(ds, ds.output, bundle.loops)
        measured[k] = {"n_samples": len(ds), "loop_area": areas, **({"not_applicable": why} if why else {})}
    return {
        "fingerprint": bundle.fingerprint,
        "identification_samples": len(bundle.identification),
        "inputs": list(bundle.identification.input_names),
        "output": bundle.identification.output_name,
        "units": dict(bundle.identification.units),
        "loops": [list(p) for p in bundle.loops],
        "multi_valued": bundle.multi_valued,
        "scaling": bundle.scaling.to_dict(),
        "validation": measured,
    }
