"""``summary.md``: the comparison table a person reads first, the physical-unit errors, the hysteresis
table of the loop set and each model's selection record, from a ``summary.json`` document."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from workbench.narx.uncertainty import Z95
from workbench.runs.baselines import NO_BETTER, set_ratio_text
from workbench.runs.compensation_markdown import compensation_markdown
from workbench.runs.settings import AnalysisSettings


def _analysis_of(summary: Mapping[str, Any]) -> AnalysisSettings:
    """The analysis settings recorded in a summary's config (defaults for keys it lacks)."""
    given = (summary.get("config") or {}).get("analysis") or {}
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


def _loop_label(key: str) -> str:
    return key.replace("-", "–", 1)


def _hysteresis_table(summary: Mapping[str, Any]) -> list[str]:
    """Loops and bounding structures on the loop set (the set with equilibria analysed)."""
    analysis = _analysis_of(summary)
    loop_set = analysis.loop_set
    data = summary.get("data") or {}
    measured = ((data.get("validation") or {}).get(loop_set) or {}).get("loop_area") or {}
    keys = list(measured) or next(
        (
            list(((p.get("validation") or {}).get(loop_set) or {}).get("loop_area") or {})
            for p in summary["pipelines"].values()
        ),
        [],
    )
    loops = data.get("loops") or []
    ref = loops[0][0] if loops else "x"
    phi = data.get("multi_valued")
    rows = []
    for name, p in summary["pipelines"].items():
        v = (p.get("validation") or {}).get(loop_set)
        if not v:
            continue
        lm = v.get("local_memory") or {}
        area = v.get("loop_area") or {}
        rows.append(
            "| " + " | ".join([name, *(_fmt(area.get(k), ".4g") for k in keys)]) + " | "
            f"{_fmt(v.get('branch_distance'), '.3f')} / {_fmt(v.get('measured_branch_distance'), '.3f')} | "
            f"{_fmt(v.get('containment'), '.0%')} | {_fmt(v.get('operating_range'), '.0%')} | "
            f"{_fmt(lm.get('ratio'), '.2f')} |"
        )
    if not rows:
        return []
    areas = ", ".join(f"{_loop_label(k)} {_fmt(measured.get(k), '.4g')}" for k in keys) or "none"
    head = [
        "pipeline",
        *(f"{_loop_label(k)} loop area" for k in keys),
        "distance to H (free run / measured)",
        "inside H",
        "operating range",
        "local memory",
    ]
    return [
        f"Hysteresis on `{loop_set}` (normalised units; measured loop areas: {areas}). "
        f"Distance to H: RMS(y − ȳ of the branch {phi or 'φ (sign(Δy) of the output itself, where H is output-driven)'} "
        "selects) / RMS(y), "
        "for the model's free run and for the measured output; inside H: share of the loop between the branches; "
        f"local memory: RMSE within {analysis.local_memory_window} samples after a reversal of {ref} / elsewhere.",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *rows,
        "",
    ]


def _physical_table(summary: Mapping[str, Any], sets: list[str]) -> list[str]:
    """Free-run RMSE and MAE per validation set in the output's own unit (``rmse_physical``, ``mae_physical``)."""
    data = summary.get("data") or {}
    unit = (data.get("units") or {}).get(data.get("output"), "")
    rows = []
    for name, p in summary["pipelines"].items():
        val = p.get("validation") or {}
        if not val:
            continue
        cells = []
        for s in sets:
            v = val.get(s) or {}
            cells += (
                ["diverged"] * 2
                if v.get("diverged")
                else [_fmt(v.get("rmse_physical"), ".4g"), _fmt(v.get("mae_physical"), ".4g")]
            )
        rows.append("| " + " | ".join([name, *cells]) + " |")
    if not rows or not sets:
        return []
    head = ["pipeline", *(f"{m} {s}" for s in sets for m in ("RMSE", "MAE"))]
    return [
        f"Free-run error in physical units (output {data.get('output')}{f' [{unit}]' if unit else ''}):",
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *rows,
        "",
    ]


def _coverage_cell(v: Mapping[str, Any]) -> str:
    """One set's cell: RRSE inside / outside (the share outside), "diverged", or "—" where there is no split."""
    if v.get("diverged"):
        return "diverged"
    c = v.get("coverage")
    if not c:
        return "—"
    return f"{_fmt(c.get('rrse_inside'), '.3g')} / {_fmt(c.get('rrse_outside'), '.3g')} ({c['outside_fraction']:.0%})"


def _coverage_table(summary: Mapping[str, Any], sets: list[str]) -> list[str]:
    """Free-run RRSE inside / outside the identification inputs' coverage per validation set (``coverage``)."""
    rows = [
        "| " + " | ".join([name, *(_coverage_cell((p.get("validation") or {}).get(s) or {}) for s in sets)]) + " |"
        for name, p in summary["pipelines"].items()
        if p.get("validation")
    ]
    if not rows or not sets:
        return []
    q = _analysis_of(summary).coverage_quantile
    return [
        f"Free-run RRSE inside / outside the identification inputs' coverage (every input within its {q:.1%}–"
        f"{1 - q:.1%} quantiles of the identification record, or not; both over the set's output std, the share "
        'of samples outside in brackets; docs/design.md, "Model validation"):',
        "",
        "| pipeline | " + " | ".join(sets) + " |",
        "|" + "---|" * (len(sets) + 1),
        *rows,
        "",
    ]


K_COLUMNS = ("1", "5", "20", "free")
TEST_COLUMNS = (
    ("xi_xi", "φ_ξξ"),
    ("u_xi", "φ_uξ"),
    ("xi_xiu", "φ_ξ(ξu)"),
    ("u2_xi", "φ_(u²)'ξ"),
    ("u2_xi2", "φ_(u²)'ξ²"),
)


def _k_cell(ks: Mapping[str, Any], k: str) -> str:
    """One horizon's RRSE; "∞" where the prediction diverged (inf, written as null in JSON), "—" where the
    record is too short for that horizon."""
    if k not in ks:
        return "—"
    v = ks[k]
    return "∞" if v is None or (isinstance(v, float) and v == float("inf")) else _fmt(v, ".3f")


def _k_step_table(summary: Mapping[str, Any], sets: list[str]) -> list[str]:
    """RRSE of the k-step-ahead prediction, k = 1 / 5 / 20 / free run, per validation set."""
    rows = []
    for name, p in summary["pipelines"].items():
        val = p.get("validation") or {}
        if not val:
            continue
        cells = []
        for s in sets:
            ks = (val.get(s) or {}).get("k_step_rrse") or {}
            prof = (val.get(s) or {}).get("k_step_stability") or {}
            worst = f" · max {_k_cell(prof, 'max_rrse')} (k={prof['worst_k']})" if prof else ""
            cells.append(" / ".join(_k_cell(ks, k) for k in K_COLUMNS) + worst)
        rows.append("| " + " | ".join([name, *cells]) + " |")
    if not rows or not sets:
        return []
    return [
        "k-step-ahead prediction RRSE, k = 1 / 5 / 20 / free run (∞: some k-step run diverged; ŷ_k(t) is the "
        "free run started k − 1 samples earlier from the measured outputs, so k = 1 is the one-step predictor); "
        f"max: the largest over k = 1..{_analysis_of(summary).kstep_horizon} and the k where it is:",
        "",
        "| pipeline | " + " | ".join(sets) + " |",
        "|" + "---|" * (len(sets) + 1),
        *rows,
        "",
    ]


def _test_cell(tests: list[Mapping[str, Any]], function: str) -> str:
    """One function over every input: pass/fail (all inputs must pass) and the largest share outside the band."""
    mine = [t for t in tests if t["function"] == function and t.get("passed") is not None]
    if not mine:
        return "n/a"
    worst = max(mine, key=lambda t: (not t["passed"], t["share_outside"]))
    ok = all(t["passed"] for t in mine)
    where = f" [{worst['input']}]" if worst.get("input") and not ok else ""
    return ("pass" if ok else "**fail**") + f" {worst['share_outside']:.0%}{where}"


def _residual_table(summary: Mapping[str, Any]) -> list[str]:
    """Billings–Voon verdicts on the identification record, per pipeline and one-step predictor."""
    rows = []
    lags = None
    for name, p in summary["pipelines"].items():
        for a in p.get("residual_tests") or []:
            cells = [_test_cell(a["tests"], f) for f, _ in TEST_COLUMNS]
            verdict = {True: "adequate", False: "**inadequate**", None: "—"}[a.get("passed")]
            rows.append("| " + " | ".join([name, a["predictor"], *cells, verdict]) + " |")
            lags = lags or next((t["lags_tested"] for t in a["tests"] if t["function"] == "u_xi"), None)
    if not rows:
        return []
    head = ["pipeline", "residuals", *(label for _, label in TEST_COLUMNS), "all five"]
    return [
        "Residual correlation tests (Billings & Voon) on the identification record: share of lags outside the "
        f"95 % band ±1.96/√N ({lags or '2L+1'} lags for φ_uξ; worst input). A function fails when more lags lie "
        "outside than white residuals would give at the 1 % level, or one lag lies beyond the Bonferroni bound "
        '(docs/design.md, "Model validation").',
        "",
        "| " + " | ".join(head) + " |",
        "|" + "---|" * len(head),
        *rows,
        "",
    ]


def _uncertainty_lines(p: Mapping[str, Any]) -> list[str]:
    """Parameters ± 1.96 s.e. and the stability statement of one pipeline."""
    unc = p.get("uncertainty")
    if not unc:
        return []
    pars = ", ".join(
        f"`{v.get('label', t)}` {v['value']:+.4g} ± {Z95 * v['se']:.2g}" for t, v in unc["parameters"].items()
    )
    out = [f"  - parameters (± 95 %): {pars}"]
    sb = unc.get("stability_bounds")
    if sb:
        out.append(f"  - {sb['statement']} ({' × '.join(sb['channels'])}; eq. (22) form)")
    return out


def _lag_part_lines(p: Mapping[str, Any]) -> list[str]:
    """The output polynomial's linear lag part y(k) = Σ a_i y(k−i): its spectral radius; flagged when unstable."""
    lag = (p.get("stability") or {}).get("lag_part")
    if not lag or not lag.get("coefficients"):
        return []
    a = ", ".join(f"{v:+.4g}" for v in lag["coefficients"])
    head = (
        "  - lag part stable"
        if lag["stable"]
        else "  - **the output polynomial's lag part alone is unstable** (held bounded only by its nonlinear terms)"
    )
    return [
        f"{head}: y(k) = Σ a_i y(k−i), a = [{a}], Σ a = {lag['sum']:.4g}, spectral radius {lag['spectral_radius']:.4g}"
    ]


def _poor_lines(summary: Mapping[str, Any]) -> list[str]:
    """Why each poor model is poor (``workbench.runs.quality``)."""
    poor = [f"- **{n} is poor**: {p['poor']}" for n, p in summary["pipelines"].items() if p.get("poor")]
    return [*poor, ""] if poor else []


def _scaling_table(summary: Mapping[str, Any]) -> list[str]:
    """The channels' units and scales (models live in the normalised units: value / scale)."""
    data = summary.get("data") or {}
    scaling = data.get("scaling") or {}
    if not data:
        return []
    units = data.get("units") or {}
    chans = [*data.get("inputs", []), data.get("output")]
    if scaling.get("kind", "none") == "none":
        return ["Scaling: none (the models are in physical units).", ""]
    scales = scaling.get("scales") or {}
    rows = [
        f"| {c} | {'output' if c == data.get('output') else 'input'} | {units.get(c) or '—'} | {_fmt(scales.get(c), '.6g')} |"
        for c in chans
    ]
    return [
        f"Scaling ({scaling['kind']}, fitted on the identification set): normalised value = value / scale.",
        "",
        "| channel | role | unit | scale |",
        "|---|---|---|---|",
        *rows,
        "",
    ]


def _equation_lines(name: str, eq: Mapping[str, str]) -> list[str]:
    """A polynomial model's equation in physical units (coefficients with their units) and normalised."""

    def block(text: str) -> list[str]:
        return ["", "  ```", *(f"  {line}" for line in text.splitlines()), "  ```", ""]

    return [
        f"- **{name}**, in physical units:",
        *block(eq["physical"]),
        "  in normalised units (value / scale):",
        *block(eq["normalised"]),
    ]


def _not_applicable(summary: Mapping[str, Any]) -> list[str]:
    """One line per (analysis, reason) that does not apply, with where."""
    where: dict[tuple[str, str], list[str]] = {}
    for k, v in ((summary.get("data") or {}).get("validation") or {}).items():
        for a, why in (v.get("not_applicable") or {}).items():
            where.setdefault((a, why), []).append(f"measured {k}")
    for name, p in summary["pipelines"].items():
        for a, why in (p.get("not_applicable") or {}).items():
            where.setdefault((a, why), []).append(name)
        for k, v in (p.get("validation") or {}).items():
            for a, why in (v.get("not_applicable") or {}).items():
                where.setdefault((a, why), []).append(f"{name} on {k}")
    return [f"- not applicable: {a.replace('_', ' ')} ({', '.join(w)}): {why}" for (a, why), w in where.items()]


def summary_markdown(summary: Mapping[str, Any], timings: bool = True) -> str:
    """The comparison table a person reads first (``timings=False``: without the wall-clock column,
    for outputs that must be identical across identical runs, such as the recording)."""
    sets = list((summary.get("data") or {}).get("validation", {}))
    lines = _heading(summary)
    lines += _comparison_table(summary, sets, timings)
    lines += _poor_lines(summary)
    lines += _physical_table(summary, sets)
    lines += _scaling_table(summary)
    lines += _coverage_table(summary, sets)
    lines += _k_step_table(summary, sets)
    lines += _residual_table(summary)
    lines += _hysteresis_table(summary)
    na = _not_applicable(summary)
    lines += [*na, ""] if na else []
    for name, p in summary["pipelines"].items():
        if p.get("error"):
            lines.append(f"- **{name} failed**: {p['error']}")
        elif p.get("model"):
            eqs = p.get("equations")
            lines += _equation_lines(name, eqs) if eqs else [f"- **{name}**: `{p['model']}`"]
            lines += _selection_notes(p.get("selection") or {})
            lines += _uncertainty_lines(p)
            lines += _lag_part_lines(p)
            eq = p.get("equilibria")
            if eq:
                lines.append(_bounding_structure_note(eq, (summary.get("data") or {}).get("multi_valued")))
    if summary.get("compensation"):
        lines += ["", *compensation_markdown(summary["compensation"])]
    return "\n".join(lines) + "\n"


def _heading(summary: Mapping[str, Any]) -> list[str]:
    """Title, failure or interruption notice, and the data line."""
    lines = [f"# Comparison {summary['run_id']} (seed {summary.get('seed')})", ""]
    if summary.get("error"):
        lines += [f"**Run failed:** {summary['error']}", ""]
    if summary.get("interrupted"):
        lines += [f"**Run interrupted** {summary['interrupted']}: the table holds the pipelines finished before.", ""]
    if summary.get("data"):
        d = summary["data"]
        lines += [
            f"Data: {d['identification_samples']} identification samples, inputs {', '.join(d['inputs'])} "
            f"-> {d['output']}; fingerprint `{d['fingerprint'][:12]}`.",
            "",
        ]
    return lines


def _stable_cell(p: Mapping[str, Any]) -> str:
    """The stability verdict (free run and k-step predictions bounded) with the largest k-step excursion."""
    stable = p.get("stable")
    if stable is None:
        return "not evaluated" if p.get("n_parameters") is not None else "—"
    st = p.get("stability") or {}
    if "largest_excursion" not in st:  # no k-step profile (records too short)
        return _fmt(stable)
    ex = st["largest_excursion"]  # None in JSON: inf (a k-step prediction diverged)
    where = f" ({st.get('largest_excursion_set')})" if not stable else ""
    return f"{_fmt(stable)}, {'∞' if ex is None else _fmt(ex, '.3g')}×{where}"


def _comparison_table(summary: Mapping[str, Any], sets: list[str], timings: bool) -> list[str]:
    """One row per pipeline: status, parameters, stability verdict, fit time, free-run RRSE per set, one-step RRSE;
    under it, what the verdict means (horizon, excursion limit)."""
    head = (
        ["pipeline", "status", "params", "stable, k-step excursion"]
        + (["fit s"] if timings else [])
        + [f"RRSE {s}" for s in sets]
        + ["one-step RRSE (random)" if "random" in sets else "one-step RRSE"]
    )
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, p in summary["pipelines"].items():
        val = p.get("validation") or {}
        first = "random" if "random" in val else (sets[0] if sets else None)
        row = [name, p["status"], _fmt(p.get("n_parameters")), _stable_cell(p)]
        row += [_fmt(p.get("fit_seconds"), ".2f")] if timings else []
        row += [_rrse_cell(p, val.get(s), s) for s in sets]
        row.append(_fmt((val.get(first) or {}).get("one_step_rrse")) if first else "—")
        lines.append("| " + " | ".join(row) + " |")
    analysis = _analysis_of(summary)
    note = (
        f"Stable: the free run bounded on every set and the k-step predictions for every k = 1..{analysis.kstep_horizon} "
        "from every measured start bounded on every set; k-step excursion: the span of those predictions over the "
        f"measured output's span, largest over the sets (bounded: ≤ {analysis.kstep_excursion_limit:g}×; "
        'docs/design.md, "Stability as a verdict").'
    )
    return [*lines, "", note, "", *_linear_lines(summary)]


def _rrse_cell(p: Mapping[str, Any], v: Mapping[str, Any] | None, set_name: str) -> str:
    """Free-run RRSE and its ratio to the best linear baseline ("0.0513 (0.14× OE)"), flagged where a model that is
    not a baseline does not beat it."""
    if v is None:
        return "—"
    text = "diverged" if v.get("diverged") else _fmt(v.get("rrse"))
    ratio = set_ratio_text(v)
    if ratio != "—" and not v.get("diverged"):
        text += f" ({ratio})"
    if set_name in (p.get("no_better_than_linear") or []):
        text += f" **{NO_BETTER}**"
    return text


def _linear_lines(summary: Mapping[str, Any]) -> list[str]:
    """What the ratios mean, which baseline is best per set, and every model that does not beat it."""
    best = summary.get("linear_baselines") or {}
    if not best:
        has = any(p.get("linear_baseline") for p in summary["pipelines"].values())
        return [] if not has else ["No linear baseline is bounded on any validation set: no ratios.", ""]
    per_set = ", ".join(f"{s}: {b['pipeline']} {b['rrse']:.4f}" for s, b in best.items())
    lines = [
        "In brackets: the free-run RRSE as a ratio to the best linear baseline on that set (the smaller of `arx`, "
        f"least squares, and `oe`, output error; below 1 beats it). Best linear baseline per set: {per_set}.",
        "",
    ]
    for name, p in summary["pipelines"].items():
        worse = p.get("no_better_than_linear") or []
        if worse:
            where = ", ".join(f"{s} ({set_ratio_text((p.get('validation') or {}).get(s))})" for s in worse)
            lines.append(f"- **{name} is {NO_BETTER}** on {where}")
        if p.get("linear_baseline") is False and p.get("polynomial_degree") == 1:
            lines.append(f"- **{name}'s model is itself linear** (every term of degree 1): a linear baseline in effect")
    return [*lines, ""] if len(lines) > 2 else lines


def _selection_notes(sel: Mapping[str, Any]) -> list[str]:
    """The selection record of one pipeline as bullet lines: genuine clusters, sign reduction, sem, refinement."""
    lines = []
    if sel.get("genuine_clusters") is not None:
        lines.append(
            f"  - genuine clusters ({len(sel['genuine_clusters'])} of {sel.get('clusters_evaluated')} "
            f"evaluated): {', '.join(f'`{c}`' for c in sel['genuine_clusters'])}"
        )
    red = sel.get("sign_reduction") or {}
    if red.get("mapping"):
        lines.append("  - clusters reduced under sign² ≡ 1: " + ", ".join(f"`{a}` → `{b}`" for a, b in red["mapping"]))
    if sel.get("sem"):
        sem = sel["sem"]
        steps = [h for h in sem["history"] if h["action"] != "start"]
        lines.append(
            f"  - simulation-error selection: {len(steps)} steps "
            f"({sum(h['action'] == 'added' for h in steps)} added, "
            f"{sum(h['action'] == 'pruned' for h in steps)} pruned), chosen at step "
            f"{sem['chosen_step']} by {sem['criterion']}; {sem['message']}"
        )
    orders = sel.get("orders")
    if orders:
        ch = orders["chosen"]
        lines.append(
            f"  - orders ylag {ch['ylag']}, xlag {ch['xlag']['min']}..{ch['xlag']['max']} chosen among "
            f"{len(orders['grid'])} by free-run RRSE {_fmt(orders['selection_rrse'])} on {orders['selection_on']}"
        )
    ch = sel.get("choice")
    if ch:
        lines.append(
            f"  - size chosen by validation free-run RRSE on {ch['record']}: {ch['chosen_size']} terms (RRSE "
            f"{_fmt(ch['chosen_free_run_rrse'], '.4g')}); {ch['criterion'].upper()} would choose "
            f"{ch['criterion_size']} (RRSE {_fmt(ch['criterion_free_run_rrse'], '.4g')}); candidates "
            f"bounded (k-step ≤ {ch['horizon']} within {ch['excursion_limit']:g}× the span, stress run"
            f"{_edge_note(ch)}): {sum(ch['bounded'])} of {len(ch['bounded'])}"
        )
    elif sel.get("criterion"):
        lines.append(f"  - size chosen by {sel['criterion'].upper()} ({sel.get('rule')}) on the one-step residuals")
    ref = sel.get("refinement")
    if ref:
        lines.append(
            f"  - simulation-error refinement: free-run RRSE on the identification record "
            f"{_fmt(ref['free_run_rrse_before'])} → {_fmt(ref['free_run_rrse_after'])}, one-step "
            f"{_fmt(ref['one_step_rrse_before'])} → {_fmt(ref['one_step_rrse_after'])}, "
            f"{ref['nfev']} evaluations; stability domain "
            f"{'changed' if ref['stability_domain_changed'] else 'unchanged'} "
            f"({_fmt(ref['stable_fraction_before'], '.0%')} → "
            f"{_fmt(ref['stable_fraction_after'], '.0%')} of {ref['stability_points']} points)"
        )
    return lines


def _edge_note(ch: Mapping[str, Any]) -> str:
    """ ", edge amplification ≤ L× (N refused by it alone)" for a choice record with the edge test; "" without."""
    limit = ch.get("amplification_limit") or 0
    if not limit:
        return ""
    return f", edge amplification ≤ {limit:g}× that inside the data ({ch.get('edge_refused', 0)} refused by it alone)"


def _bounding_structure_note(eq: Mapping[str, Any], data_phi: str | None) -> str:
    """One bullet line on a pipeline's bounding structure: per branch, the share of the grid with a stable
    equilibrium (of the consistent half for an input φ; of the whole grid for φ = sign(Δy) of the output)."""
    driven = eq.get("phi") not in (None, data_phi)  # docs/design.md, "Output-driven hysteresis"
    half = "of the grid" if driven else "of the consistent half"
    parts = [
        f"{b}: stable on {_fmt(v['stable_fraction_consistent_half'], '.0%')} {half}" for b, v in eq["branches"].items()
    ]
    via = f", branches of {eq['phi']} = ±1, |Δy| = 0" if driven else ""
    return f"  - bounding structure over {eq['grid_input']}{via} ({'; '.join(parts)})"
