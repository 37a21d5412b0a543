"""The paper reproduction as an experiment: ``run_reproduction(spec) -> ReproductionReport`` (computes; writes
nothing), like the comparison's ``run(spec) -> Report``.

Martins & Aguirre (2016): the bounding structures of Examples 3.1 and 3.2 with their loops and Property 3.1,
the closed forms of Propositions 3.1 and 3.2 against the root solver on random stable models, and the analysis
of the identified model (19) on damper data (stability domain, operating range, local memory, the Fig. 9(b)
family). The settings are the typed nodes of ``conf/bounding_structure.yaml`` (``app.schema``); each checks its
values when built and names the config key of a bad one. Writing the outputs is the application's job
(``workbench.app.reproduction``).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from workbench.analysis.paper import (
    MODEL_19_TERMS,
    ExampleResult,
    Model19Result,
    analyse_model_19,
    check_propositions,
    example_results,
    model_19_reestimated,
)
from workbench.core.io import json_safe
from workbench.core.validation import finite_number, integer, positive_number
from workbench.data import DataBundle
from workbench.narx.terms import Term
from workbench.runs.environment import environment
from workbench.runs.errors import ConfigError
from workbench.runs.runner import DataBuilder, build_data

SCHEMA = "workbench.bounding_structure/1"


def _numbers(values: Any, key: str, *, positive: bool) -> list[float]:
    """``values`` as a non-empty list of finite floats (``positive``: each > 0), else ValueError naming ``key``."""
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ValueError(f"{key} must be a list of numbers, got {values!r}")
    out = [
        positive_number(v, f"{key}[{i}]") if positive else finite_number(v, f"{key}[{i}]") for i, v in enumerate(values)
    ]
    if not out:
        raise ValueError(f"{key} must not be empty")
    return out


@dataclass
class ExamplesSettings:
    """Examples 3.1 and 3.2 (``examples`` in ``conf/bounding_structure.yaml``).

    Parameters
    ----------
    omegas : list of float
        Angular frequencies (rad/sample) of the loops x = sin(ωk) drawn inside the bounding structure.
    rih_omegas : list of float
        Decreasing frequencies of Property 3.1's check (the loop tends to the bounding structure as ω -> 0).
    periods : float
        Periods of x simulated per frequency.
    """

    omegas: list[float] = field(default_factory=lambda: [1.0, 0.1])
    rih_omegas: list[float] = field(default_factory=lambda: [0.5, 0.1, 0.02, 0.004])
    periods: float = 4.0

    def __post_init__(self) -> None:
        self.omegas = _numbers(self.omegas, "examples.omegas", positive=True)
        self.rih_omegas = _numbers(self.rih_omegas, "examples.rih_omegas", positive=True)
        self.periods = positive_number(self.periods, "examples.periods")


@dataclass
class FamilySettings:
    """Fig. 9(b): the loop of one record for several values of one parameter of model (19).

    Parameters
    ----------
    term : str
        The term of model (19) whose parameter is varied (e.g. ``y(k-1)*x2(k-1)*x3(k-1)``).
    values : list of float
        The parameter values (dimensionless; the model works on normalised data).
    set : str
        The validation record of the data whose loop is drawn.
    """

    term: str = "y(k-1)*x2(k-1)*x3(k-1)"
    values: list[float] = field(default_factory=lambda: [-0.6, -0.4407, -0.3, -0.15])
    set: str = "sine_1hz"

    def __post_init__(self) -> None:
        terms = {Term.parse(t): t for t in MODEL_19_TERMS}
        try:
            parsed = Term.parse(self.term) if isinstance(self.term, str) else None
        except ValueError:
            parsed = None
        if parsed not in terms:
            raise ValueError(
                f"model_19.family.term: {self.term!r} is not a term of model (19); its terms: {list(terms.values())}"
            )
        self.values = _numbers(self.values, "model_19.family.values", positive=False)
        if not isinstance(self.set, str) or not self.set:
            raise ValueError(f"model_19.family.set must be the name of a validation record, got {self.set!r}")


@dataclass
class Model19Settings:
    """The analysis of model (19) (``model_19``).

    Parameters
    ----------
    local_memory_window : int
        Samples after a reversal of x counted as "near" it (Remark 3.7's local memory).
    family : FamilySettings
        The Fig. 9(b) parameter family.
    """

    local_memory_window: int = 25
    family: FamilySettings = field(default_factory=FamilySettings)

    def __post_init__(self) -> None:
        integer(self.local_memory_window, "model_19.local_memory_window", 1)
        if isinstance(self.family, Mapping):
            self.family = FamilySettings(**self.family)


@dataclass
class ReproductionSpec:
    """What the reproduction needs, as objects (``workbench.app.reproduction`` builds it from the config).

    ``n_random_models``: random stable models per proposition (>= 1); ``config``: the resolved configuration,
    recorded verbatim in the report.
    """

    data: DataBuilder | None
    seed: int = 0
    n_random_models: int = 50
    examples: ExamplesSettings = field(default_factory=ExamplesSettings)
    model_19: Model19Settings = field(default_factory=Model19Settings)
    config: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        integer(self.seed, "seed", 0)
        integer(self.n_random_models, "n_random_models", 1)


@dataclass
class ReproductionReport:
    """The results (``examples`` 3.1 and 3.2, ``model_19``, the data ``bundle``), the summary document
    (``bounding_structure.json``) and its Markdown (``bounding_structure.md``)."""

    examples: tuple[ExampleResult, ExampleResult]
    model_19: Model19Result
    bundle: DataBundle
    summary: dict[str, Any]
    markdown: str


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


def _reestimated_summary(bundle: DataBundle) -> dict[str, Any]:
    """Model (19)'s structure re-estimated by LS on the identification record, with the delta-method ends of
    its stability domain (docs/design.md, "Model validation: uncertainty")."""
    ds = bundle.identification
    try:
        refit, bounds = model_19_reestimated(ds)
    except ValueError as exc:
        return {"not_applicable": str(exc)}
    return {
        "record": ds.name,
        "model": refit.equation(),
        "parameters": {
            str(t): {"value": float(v), "se": float(se)}
            for t, v, se in zip(refit.terms, refit.theta, refit.standard_errors)
        },
        "stability_bounds": {**bounds.to_dict(), "statement": bounds.statement()},
    }


def _reestimated_lines(r: Mapping[str, Any]) -> list[str]:
    if not r:
        return []
    if "not_applicable" in r:
        return [f"Re-estimation of model (19)'s structure: not applicable ({r['not_applicable']}).", ""]
    pars = ", ".join(f"`{t}` {v['value']:+.4f} ± {1.96 * v['se']:.4f}" for t, v in r["parameters"].items())
    return [
        f"Model (19)'s structure re-estimated by least squares on `{r['record']}` (± 95 %): {pars}; "
        f'{r["stability_bounds"]["statement"]} (delta method, docs/design.md "Model validation: uncertainty"; '
        "conditional on this input record and on the structure being right).",
        "",
    ]


def _examples_markdown(s: Mapping[str, Any]) -> list[str]:
    lines = []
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
    return lines


def _model19_markdown(m: Mapping[str, Any]) -> list[str]:
    lo, hi = m["stability_interval_x2x3"]
    lines = [
        "## The identified model (19)",
        "",
        f"`{m['model']}`",
        "",
        f"Stable where x̄2·x̄3 ∈ ({lo:.4f}, {hi:.4f}).",
        "",
        *_reestimated_lines(m.get("reestimated") or {}),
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
    return lines


def markdown(s: Mapping[str, Any]) -> str:
    """``bounding_structure.md`` from the summary document ``s``."""
    p = s["propositions"]
    lines = ["# Bounding structures: Martins & Aguirre (2016), section 3 and model (19)", ""]
    lines += _examples_markdown(s)
    lines += [
        "## Propositions 3.1 and 3.2",
        "",
        f"{p['n_models']} random stable models each: max relative error of the closed forms "
        f"{p['max_rel_error_31']:.1e} (3.1), {p['max_rel_error_32']:.1e} (3.2); stability test agrees: "
        f"{p['stability_agrees']}",
        "",
    ]
    return "\n".join(lines + _model19_markdown(s["model_19"]))


def run_reproduction(spec: ReproductionSpec) -> ReproductionReport:
    """Reproduce section 3 and the analysis of model (19) as ``spec`` describes; writes nothing.

    The data are built first, and a family record the data lack is a ConfigError naming
    ``model_19.family.set`` before anything else is computed.
    """
    bundle = build_data(spec.data, spec.seed)
    fam = spec.model_19.family
    if fam.set not in bundle.validation:
        raise ConfigError(
            f"model_19.family.set: {fam.set!r} is not a validation record of the data; they are {list(bundle.validation)}"
        )
    ex = spec.examples
    e31, e32 = example_results(ex.omegas, ex.rih_omegas, ex.periods)
    props = check_propositions(spec.n_random_models, spec.seed)
    r19 = analyse_model_19(
        bundle.validation,
        window=spec.model_19.local_memory_window,
        family_term=fam.term,
        family_values=fam.values,
        family_set=fam.set,
    )
    summary = json_safe(
        {
            "schema": SCHEMA,
            "config": spec.config,
            "environment": environment(),
            "data_fingerprint": bundle.fingerprint,
            "example_3_1": _example_summary(e31),
            "example_3_2": _example_summary(e32),
            "propositions": vars(props),
            "model_19": {**_model19_summary(r19), "reestimated": _reestimated_summary(bundle)},
        }
    )
    return ReproductionReport((e31, e32), r19, bundle, summary, markdown(summary))
