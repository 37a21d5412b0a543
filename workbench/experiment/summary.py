"""The run summary: ``summary.json`` (JSON-safe, timings under ``*_seconds`` keys) and ``summary.md``.

Pure functions of the run's results (:mod:`workbench.experiment.results`).
"""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from workbench.analysis.hysteresis import last_cycle, loop_area
from workbench.core.io import json_safe
from workbench.data import DataBundle, Dataset
from workbench.experiment.results import EquilibriumAnalysis, PipelineRun
from workbench.experiment.settings import AnalysisSettings
from workbench.pipelines.base import Fitted

SUMMARY_SCHEMA = "workbench.summary/1"


def loop_areas(ds: Dataset, y: np.ndarray, velocity: str) -> dict[str, float | None]:
    """Loop areas over the last full cycle of x: force–displacement and force–velocity."""
    if "x" not in ds.aux:
        return {}
    try:
        cyc = last_cycle(ds.aux["x"])
    except ValueError:
        return {}
    out: dict[str, float | None] = {"F-x": loop_area(ds.aux["x"][cyc], y[cyc])}
    if velocity in ds.inputs:
        out["F-v"] = loop_area(ds.inputs[velocity][cyc], y[cyc])
    return out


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
        out["sem"] = {"criterion": sem.criterion, "chosen_step": sem.chosen_step, "message": sem.message,
                      "evaluations": sem.n_evaluations, "prerank": [str(t) for t in sem.ranked],
                      "history": sem.history_table(), "selection_seconds": sem.seconds}
    if steps.refinement is not None:
        out["refinement"] = steps.refinement.summary()
    els = steps.els
    if els is not None:
        out["els"] = {"iterations": els.iterations, "converged": els.converged,
                      "noise_terms": [str(t) for t in els.noise_terms]}
    training = fitted.training_
    if training is not None:
        out["training"] = {k: v for k, v in vars(training).items() if isinstance(v, (int, float, str, bool))}
    return out


def _equilibria_summary(eq: EquilibriumAnalysis | None) -> dict[str, Any] | None:
    if eq is None:
        return None
    out = {"grid_input": eq.grid_input, "fixed_inputs": eq.fixed, "path_set": eq.path_set, "branches": {}}
    for name, br in eq.grid.branches.items():
        g = br.points[:, eq.grid.input_names.index(eq.grid_input)]
        reach = g > 0 if br.phi > 0 else g < 0  # the half of the grid where φ = sign(v) is consistent
        has = br.stable.any(axis=1)
        out["branches"][name] = {
            "phi": br.phi,
            "stable_fraction": float(np.mean(has)),
            "stable_fraction_consistent_half": float(np.mean(has[reach])) if reach.any() else None,
            "max_equilibria_per_point": int(np.max(np.sum(np.isfinite(br.y), axis=1))),
        }
    return out


def make_summary(cfg: dict[str, Any], bundle: DataBundle | None, runs: Mapping[str, PipelineRun],
                 run_id: str, env: Mapping[str, Any], error: str | None = None,
                 analysis: AnalysisSettings | None = None, interrupted: str | None = None) -> dict[str, Any]:
    """The JSON document of a run (schema ``workbench.summary/1``); ``cfg`` is recorded as given.

    ``interrupted``: where a KeyboardInterrupt stopped the run (the pipelines finished before it are kept;
    the one interrupted and those after it have status ``interrupted``/``not run``).
    """
    analysis = analysis or AnalysisSettings()
    pipelines = {}
    for name, r in runs.items():
        entry: dict[str, Any] = {"target": r.target, "status": r.status, "error": r.error}
        if r.fitted is not None:
            d = r.description
            entry.update({
                "n_parameters": d.n_parameters if d else None,
                "n_terms": d.n_terms if d else None,
                "model": d.text if d else None,
                "fit_seconds": r.fit_seconds,
                "data_fingerprint": bundle.fingerprint if bundle else None,
                # None = not evaluated (no validation set): never "stable" without a free run
                "stable_in_free_run": bool(all(not s.simulation.diverged for s in r.sets.values()))
                if r.sets else None,
                "validation_sets_evaluated": len(r.sets),
                "diverged_sets": [k for k, s in r.sets.items() if s.simulation.diverged],
                "validation": {k: {**s.metrics, "diverged": s.simulation.diverged,
                                   "diverged_at": s.simulation.diverged_at,
                                   "simulate_seconds": s.simulate_seconds, "loop_area": s.loop_area,
                                   "local_memory": s.local_memory, "operating_range": s.operating_range,
                                   "containment": s.containment, "branch_distance": s.branch_distance,
                                   "measured_branch_distance": s.measured_branch_distance}
                               for k, s in r.sets.items()},
                "selection": _selection_summary(r.fitted),
                "equilibria": _equilibria_summary(r.equilibria),
                "analysis_error": r.analysis_error,
            })
        pipelines[name] = entry
    data = None
    if bundle is not None:
        measured = {}
        for k, ds in bundle.validation.items():
            measured[k] = {"n_samples": len(ds),
                           "loop_area": loop_areas(ds, ds.output, analysis.velocity_input)}
        data = {"fingerprint": bundle.fingerprint, "identification_samples": len(bundle.identification),
                "inputs": list(bundle.identification.input_names), "output": bundle.identification.output_name,
                "scaling": bundle.scaling.to_dict(), "validation": measured}
    failed = [n for n, r in runs.items() if not r.ok]
    return json_safe({
        "schema": SUMMARY_SCHEMA, "run_id": run_id,
        "status": "interrupted" if interrupted else ("failed" if (failed or error) else "ok"),
        "error": error, "failed_pipelines": failed, "interrupted": interrupted, "seed": cfg.get("seed"),
        "config": cfg, "data": data,
        "pipelines": pipelines, "environment": dict(env),
    })


def _analysis_of(summary: Mapping[str, Any]) -> AnalysisSettings:
    """The analysis settings recorded in a summary's config (defaults for keys it lacks)."""
    given = ((summary.get("config") or {}).get("analysis") or {})
    known = AnalysisSettings.__dataclass_fields__
    try:
        return AnalysisSettings(**{k: v for k, v in given.items() if k in known})
    except (TypeError, ValueError):  # a run that failed on its analysis settings: describe it with defaults
        return AnalysisSettings()


def _fmt(v: Any, spec: str = ".4f") -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return format(v, spec)
    return str(v)


def _hysteresis_table(summary: Mapping[str, Any]) -> list[str]:
    """Loops and bounding structures on the loop set (the set with equilibria analysed)."""
    analysis = _analysis_of(summary)
    loop_set = analysis.loop_set
    measured = (((summary.get("data") or {}).get("validation") or {}).get(loop_set) or {}).get("loop_area") or {}
    rows = []
    for name, p in summary["pipelines"].items():
        v = (p.get("validation") or {}).get(loop_set)
        if not v:
            continue
        lm = v.get("local_memory") or {}
        area = v.get("loop_area") or {}
        rows.append(f"| {name} | {_fmt(area.get('F-x'), '.3f')} | {_fmt(area.get('F-v'), '.4f')} | "
                    f"{_fmt(v.get('branch_distance'), '.3f')} / {_fmt(v.get('measured_branch_distance'), '.3f')} | "
                    f"{_fmt(v.get('containment'), '.0%')} | {_fmt(v.get('operating_range'), '.0%')} | "
                    f"{_fmt(lm.get('ratio'), '.2f')} |")
    if not rows:
        return []
    return [f"Hysteresis on `{loop_set}` (normalised units; measured loop areas: F–x {_fmt(measured.get('F-x'), '.3f')}, "
            f"F–v {_fmt(measured.get('F-v'), '.4f')}). Distance to H: RMS(y − ȳ of the branch sign(v) selects) / RMS(y), "
            "for the model's free run and for the measured force; inside H: share of the loop between the branches; "
            f"local memory: RMSE within {analysis.local_memory_window} samples after a reversal of x / elsewhere.", "",
            "| pipeline | F–x loop area | F–v loop area | distance to H (free run / measured) | inside H | "
            "operating range | local memory |", "|---|---|---|---|---|---|---|", *rows, ""]


def summary_markdown(summary: Mapping[str, Any], timings: bool = True) -> str:
    """The comparison table a person reads first (``timings=False``: without the wall-clock column,
    for outputs that must be identical across identical runs, such as the recording)."""
    sets = list((summary.get("data") or {}).get("validation", {}))
    lines = [f"# Comparison {summary['run_id']} (seed {summary.get('seed')})", ""]
    if summary.get("error"):
        lines += [f"**Run failed:** {summary['error']}", ""]
    if summary.get("interrupted"):
        lines += [f"**Run interrupted** {summary['interrupted']}: the table holds the pipelines finished before.", ""]
    if summary.get("data"):
        d = summary["data"]
        lines += [f"Data: {d['identification_samples']} identification samples, inputs {', '.join(d['inputs'])} "
                  f"-> {d['output']}; fingerprint `{d['fingerprint'][:12]}`.", ""]
    head = (["pipeline", "status", "params", "stable (free run)"] + (["fit s"] if timings else [])
            + [f"RRSE {s}" for s in sets] + ["one-step RRSE (random)" if "random" in sets else "one-step RRSE"])
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, p in summary["pipelines"].items():
        val = p.get("validation") or {}
        first = "random" if "random" in val else (sets[0] if sets else None)
        stable = p.get("stable_in_free_run")
        stable_cell = "not evaluated" if stable is None and p.get("n_parameters") is not None else _fmt(stable)
        row = [name, p["status"], _fmt(p.get("n_parameters")), stable_cell]
        row += [_fmt(p.get("fit_seconds"), ".2f")] if timings else []
        for s in sets:
            v = val.get(s)
            row.append("—" if v is None else ("diverged" if v.get("diverged") else _fmt(v.get("rrse"))))
        row.append(_fmt((val.get(first) or {}).get("one_step_rrse")) if first else "—")
        lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    lines += _hysteresis_table(summary)
    for name, p in summary["pipelines"].items():
        if p.get("error"):
            lines.append(f"- **{name} failed**: {p['error']}")
        elif p.get("model"):
            lines.append(f"- **{name}**: `{p['model']}`")
            sel = p.get("selection") or {}
            if sel.get("genuine_clusters") is not None:
                lines.append(f"  - genuine clusters ({len(sel['genuine_clusters'])} of {sel.get('clusters_evaluated')} "
                             f"evaluated): {', '.join(f'`{c}`' for c in sel['genuine_clusters'])}")
            red = sel.get("sign_reduction") or {}
            if red.get("mapping"):
                lines.append("  - clusters reduced under sign² ≡ 1: "
                             + ", ".join(f"`{a}` → `{b}`" for a, b in red["mapping"]))
            if sel.get("sem"):
                sem = sel["sem"]
                steps = [h for h in sem["history"] if h["action"] != "start"]
                lines.append(f"  - simulation-error selection: {len(steps)} steps "
                             f"({sum(h['action'] == 'added' for h in steps)} added, "
                             f"{sum(h['action'] == 'pruned' for h in steps)} pruned), chosen at step "
                             f"{sem['chosen_step']} by {sem['criterion']}; {sem['message']}")
            ref = sel.get("refinement")
            if ref:
                lines.append(f"  - simulation-error refinement: free-run RRSE on the identification record "
                             f"{_fmt(ref['free_run_rrse_before'])} → {_fmt(ref['free_run_rrse_after'])}, one-step "
                             f"{_fmt(ref['one_step_rrse_before'])} → {_fmt(ref['one_step_rrse_after'])}, "
                             f"{ref['nfev']} evaluations; stability domain "
                             f"{'changed' if ref['stability_domain_changed'] else 'unchanged'} "
                             f"({_fmt(ref['stable_fraction_before'], '.0%')} → "
                             f"{_fmt(ref['stable_fraction_after'], '.0%')} of {ref['stability_points']} points)")
            eq = p.get("equilibria")
            if eq:
                parts = [f"{b}: stable on {_fmt(v['stable_fraction_consistent_half'], '.0%')} of the consistent half"
                         for b, v in eq["branches"].items()]
                lines.append(f"  - bounding structure over {eq['grid_input']} ({'; '.join(parts)})")
    return "\n".join(lines) + "\n"


