"""``experiments/bounding_structure.py``: reproduce the paper's section 3 examples and
the analysis of its identified model (19); write ``bounding_structure.json``,
``bounding_structure.md`` and ``recording.rrd`` into the output directory.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from workbench.analysis.paper import ExampleResult, Model19Result, analyse_model_19, check_propositions, example_results
from workbench.app.config import data_builder, plain, tracking_options
from workbench.core.io import atomic_write, json_safe
from workbench.experiment import ConfigError
from workbench.experiment.environment import environment
from workbench.tracking import write_paper_recording

log = logging.getLogger("workbench.reproduction")


def _example_summary(e: ExampleResult) -> dict[str, Any]:
    return {
        "bounding_structure_max_error": e.max_error,
        "loops": [{"omega": lp.omega, "area": lp.area, "fraction_inside_H": lp.inside} for lp in e.loops],
        "rih": {
            "omegas": e.rih.omegas,
            "distance_to_H": e.rih.distances,
            "area": e.rih.areas,
            "converges": e.rih.converges,
            "area_persists": e.rih.area_persists,
        },
        "equilibria": {
            b: e.structure.branches[b].unique_stable[[0, 40, 80]].tolist() for b in ("loading", "unloading")
        },
        "x_at": [-1.0, 0.0, 1.0],
    }


def _model19_summary(r: Model19Result) -> dict[str, Any]:
    return {
        "model": r.model.equation(),
        "stability_interval_x2x3": r.stability_interval,
        "operating_range": r.operating_range,
        "free_run_rrse_on_this_data": r.rrse,
        "local_memory": r.local_memory,
        "family": {"term": r.family_term, "values": r.family_values, "set": r.family_set, "loop_areas": r.family_areas},
    }


def markdown(s: Mapping[str, Any]) -> str:
    lines = ["# Bounding structures: Martins & Aguirre (2016), section 3 and model (19)", ""]
    for name in ("example_3_1", "example_3_2"):
        e = s[name]
        lines += [
            f"## Example {name[-3:].replace('_', '.')}",
            "",
            f"- max |numeric − closed form| over the bounding structure: {e['bounding_structure_max_error']:.2e}",
            "- equilibria at x̄ = −1, 0, 1: "
            + "; ".join(f"{b} {', '.join(f'{v:.6g}' for v in e['equilibria'][b])}" for b in ("loading", "unloading")),
        ]
        for lp in e["loops"]:
            lines.append(
                f"- ω = {lp['omega']}: loop area {lp['area']:.3f}, {lp['fraction_inside_H']:.0%} of samples inside H"
            )
        r = e["rih"]
        lines.append(
            f"- Property 3.1 (ω → 0): distance to H {', '.join(f'{d:.3f}' for d in r['distance_to_H'])}; "
            f"area {', '.join(f'{a:.2f}' for a in r['area'])} (ω = {', '.join(str(o) for o in r['omegas'])}); "
            f"converges: {r['converges']}"
        )
        lines.append("")
    p = s["propositions"]
    lines += [
        "## Propositions 3.1 and 3.2",
        "",
        f"{p['n_models']} random stable models each: max relative error of the closed forms "
        f"{p['max_rel_error_31']:.1e} (3.1), {p['max_rel_error_32']:.1e} (3.2); stability test agrees: "
        f"{p['stability_agrees']}",
        "",
    ]
    m = s["model_19"]
    lo, hi = m["stability_interval_x2x3"]
    lines += [
        "## The identified model (19)",
        "",
        f"`{m['model']}`",
        "",
        f"Stable where x̄2·x̄3 ∈ ({lo:.4f}, {hi:.4f}).",
        "",
        "| record | operating range (inside) | free-run RRSE | RMSE near reversals / elsewhere |",
        "|---|---|---|---|",
    ]
    for k in m["operating_range"]:
        lm = m["local_memory"].get(k)
        ratio = "—" if not lm else f"{lm['rmse_near_reversal']:.4f} / {lm['rmse_elsewhere']:.4f} ({lm['ratio']:.2f}×)"
        rr = m["free_run_rrse_on_this_data"][k]
        lines.append(f"| {k} | {m['operating_range'][k]:.1%} | {'diverged' if rr is None else f'{rr:.4f}'} | {ratio} |")
    f = m["family"]
    lines += [
        "",
        f"Fig. 9(b): varying `{f['term']}` over {f['values']} changes the {f['set']} loop area to "
        f"{', '.join(f'{a:.3f}' for a in f['loop_areas'])}.",
        "",
    ]
    return "\n".join(lines)


def run(cfg: Any, output_dir: str | None = None) -> dict[str, Any]:
    """Reproduce section 3 and model (19); write ``bounding_structure.{json,md}`` and the recording."""
    record = plain(cfg)
    out = Path(output_dir or record.get("output_dir") or "outputs/bounding_structure")
    out.mkdir(parents=True, exist_ok=True)
    ex = record.get("examples", {})
    e31, e32 = example_results(
        ex.get("omegas", (1.0, 0.1)), ex.get("rih_omegas", (0.5, 0.1, 0.02, 0.004)), ex.get("periods", 4.0)
    )
    props = check_propositions(int(record.get("n_random_models", 50)), int(record.get("seed", 0)))
    try:
        bundle = data_builder(cfg).build(int(record.get("seed", 0)))
    except (ValueError, OSError) as exc:
        raise ConfigError(f"data: {exc}") from exc
    m19 = record.get("model_19", {})
    fam = m19.get("family", {})
    r19 = analyse_model_19(
        bundle.validation,
        window=int(m19.get("local_memory_window", 25)),
        family_term=fam.get("term", "y(k-1)*x2(k-1)*x3(k-1)"),
        family_values=fam.get("values", (-0.6, -0.4407, -0.3, -0.15)),
        family_set=fam.get("set", "sine_1hz"),
    )
    summary = json_safe(
        {
            "schema": "workbench.bounding_structure/1",
            "config": record,
            "environment": environment(),
            "data_fingerprint": bundle.fingerprint,
            "example_3_1": _example_summary(e31),
            "example_3_2": _example_summary(e32),
            "propositions": vars(props),
            "model_19": _model19_summary(r19),
        }
    )
    md = markdown(summary)
    tracking = tracking_options(cfg)
    if tracking.enabled:
        write_paper_recording((e31, e32), r19, bundle, out / tracking.recording, md, tracking)
    atomic_write(out / "bounding_structure.md", md)
    atomic_write(out / "bounding_structure.json", json.dumps(summary, indent=2))
    summary["markdown"] = md
    summary["output_dir"] = str(out)
    return summary
