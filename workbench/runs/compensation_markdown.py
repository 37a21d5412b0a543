"""The compensation section of ``summary.md``: per demand, tracking NRMSE, saturated / unreachable shares and
RMS command of every model (per mode) and baseline, and the verdict against the baselines."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

BASELINE_LABELS = {
    "passive_off": "passive-off (E = 0)",
    "passive_on": "passive-on (E = E_max)",
    "constant": "constant E",
    "static_inverse": "static inverse (constant-velocity map)",
}


def _f(v: Any, spec: str) -> str:
    return "—" if v is None else format(v, spec)


def _row(label: str, m: Mapping[str, Any], rate: Any, has_ref: bool) -> str:
    note = f"model diverged at sample {m['diverged_at']}; command held" if m.get("diverged_at") is not None else ""
    cells = [
        label,
        _f(m.get("nrmse"), ".4f"),
        _f(m.get("saturated_share"), ".1%"),
        _f(m.get("unreachable_share"), ".1%"),
    ]
    cells += [_f(m.get("rms_command"), ".3f")] + ([_f(m.get("command_rmse"), ".3f")] if has_ref else [])
    cells += ["—" if rate == "—" else ("none" if rate is None else f"{rate:g}"), note]
    return "| " + " | ".join(cells) + " |"


def _verdict(v: Mapping[str, Any]) -> list[str]:
    if v.get("best_feedback") is None:
        return []
    ratio = v.get("improvement_over_passive")
    return [
        f"Best polynomial model in feedback mode: **{v['best_feedback']}**, NRMSE {_f(v['best_feedback_nrmse'], '.4f')} "
        f"({_f(ratio, '.1f')}× better than the best passive baseline, {v['best_passive']} at "
        f"{_f(v['best_passive_nrmse'], '.4f')}; static inverse {_f(v['static_inverse_nrmse'], '.4f')}). "
        f"Feedforward: {v.get('best_feedforward')} at {_f(v.get('best_feedforward_nrmse'), '.4f')}.",
        "",
    ]


def compensation_markdown(comp: Mapping[str, Any]) -> list[str]:
    """The lines of the section (empty when the run has no compensation experiment)."""
    if not comp:
        return []
    lines = ["## Compensation: the models inverted to command the damper", ""]
    if comp.get("error"):
        return lines + [f"**Compensation failed:** {comp['error']}", ""]
    s = comp["settings"]
    lines += [
        f"Command {s['command']} in [0, {s['e_max']:g}] V; rate limit chosen per model and mode among "
        f"{', '.join('none' if r is None else f'{r:g} V/s' for r in s['rate_limits'])} on the validation reference "
        "(the data's random validation motion); NRMSE = RMS(F − F_d)/RMS(F_d). Feedback: the model's past "
        "outputs are the plant's measured forces; feedforward: its own simulated forces.",
        "",
    ]
    for name, d in comp["demands"].items():
        has_ref = name != "sine"
        lines += [f"### {name}: {d['description']}", ""]
        lines += [
            f"{d['samples']} samples, scored from sample {d['scored_from_sample']}; F_d inside the passive band on "
            f"{d['target_inside_band_share']:.1%} of them.",
            "",
        ]
        head = ["controller", "NRMSE", "saturated", "unreachable", "RMS command [V]"]
        head += (["RMSE vs E_ref [V]"] if has_ref else []) + ["rate limit [V/s]", "note"]
        lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for p, modes in d["pipelines"].items():
            for m, met in modes.items():
                lines.append(_row(f"{p} ({m})", met, met.get("rate_limit"), has_ref))
        for b, met in d["baselines"].items():
            lines.append(_row(BASELINE_LABELS.get(b, b), met, "—", has_ref))
        lines.append("")
        lines += [f"- **{p}**: not inverted: {err}" for p, err in d.get("errors", {}).items()]
        lines += ([""] if d.get("errors") else []) + _verdict(d.get("verdict") or {})
    return lines
