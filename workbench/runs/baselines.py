"""Every model's free-run error as a ratio to the best linear baseline (docs/design.md, "Linear baselines").

The linear baselines are the pipelines whose constructor is one of :data:`LINEAR_TARGETS` (``arx``, ``oe``). On each
validation set the *best linear baseline* is the evaluated baseline with the smallest finite free-run RRSE; every
evaluated pipeline's RRSE on that set is divided by it (``ratio_to_linear``, dimensionless: 0.41 is written
"0.41× ARX"). A model that is not a baseline and whose ratio is ≥ 1 (a diverged free run included) is *no better
than linear* on that set.

This is the one place the ratio is computed: :func:`workbench.runs.summary.make_summary` writes it into
``summary.json``; ``summary.md``, the sweep tables, the run index and the recordings read it from there.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, MutableMapping
from typing import Any

from workbench.runs.quality import EVALUATED

#: constructor path -> the baseline's kind, as the tables write it
LINEAR_TARGETS = {"workbench.pipelines.linear.ARXPipeline": "ARX", "workbench.pipelines.linear.OEPipeline": "OE"}
#: what a table says of a model that does not beat its linear baseline
NO_BETTER = "no better than linear"


def baseline_label(name: str, target: str | None) -> str | None:
    """``"ARX"``/``"OE"`` for a linear baseline under its default catalog name, ``"ARX (arx_long)"`` under another;
    None for a pipeline that is not a baseline."""
    kind = LINEAR_TARGETS.get(str(target))
    if kind is None:
        return None
    return kind if name == kind.lower() else f"{kind} ({name})"


def _finite(v: Any) -> float | None:
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) else None


def best_linear(pipelines: Mapping[str, Mapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per validation set: ``{"pipeline", "label", "rrse"}`` of the evaluated linear baseline with the smallest
    finite free-run RRSE (sets where no baseline is bounded are absent); ``pipelines``: the summary's entries."""
    best: dict[str, dict[str, Any]] = {}
    for name, entry in pipelines.items():
        label = baseline_label(name, entry.get("target"))
        if label is None or entry.get("status") not in EVALUATED:
            continue
        for set_name, v in (entry.get("validation") or {}).items():
            r = None if v.get("diverged") else _finite(v.get("rrse"))
            if r is not None and (set_name not in best or r < best[set_name]["rrse"]):
                best[set_name] = {"pipeline": name, "label": label, "rrse": r}
    return best


def ratio(rrse: Any, baseline: float) -> float:
    """``rrse`` / ``baseline`` (dimensionless); inf for a diverged or non-finite ``rrse``, and for a positive one over
    an exact (zero) baseline; 1 where both are zero."""
    r = _finite(rrse)
    if r is None:
        return math.inf
    if baseline == 0.0:
        return 1.0 if r == 0.0 else math.inf
    return r / baseline


def add_linear_ratios(pipelines: MutableMapping[str, MutableMapping[str, Any]]) -> dict[str, dict[str, Any]]:
    """Write the ratios into the summary's pipeline entries (module docstring); returns :func:`best_linear`.

    Each evaluated entry gains ``linear_baseline`` (whether it is one) and, if not one, ``no_better_than_linear``
    (the sets where its ratio is ≥ 1); each of its validation sets with a bounded baseline gains
    ``ratio_to_linear``, ``linear_baseline`` (the baseline's pipeline name) and ``linear_label`` ("ARX")."""
    best = best_linear(pipelines)
    for name, entry in pipelines.items():
        if entry.get("status") not in EVALUATED or "validation" not in entry:
            continue
        is_base = baseline_label(name, entry.get("target")) is not None
        entry["linear_baseline"] = is_base
        worse = []
        for set_name, v in (entry.get("validation") or {}).items():
            b = best.get(set_name)
            if b is None:
                continue
            r = math.inf if v.get("diverged") else ratio(v.get("rrse"), b["rrse"])
            v.update({"ratio_to_linear": r, "linear_baseline": b["pipeline"], "linear_label": b["label"]})
            if not is_base and r >= 1.0:
                worse.append(set_name)
        if not is_base:
            entry["no_better_than_linear"] = worse
    return best


def ratio_text(value: Any, label: str | None) -> str:
    """``"0.41× ARX"`` (two decimals below 10, "∞× ARX" for a diverged run); "—" without a baseline."""
    if not label:
        return "—"
    r = _finite(value)
    if r is None:
        return f"∞× {label}"
    return f"{r:.2f}× {label}" if r < 10 else f"{r:.0f}× {label}"


def set_ratio_text(v: Mapping[str, Any] | None) -> str:
    """:func:`ratio_text` of one validation-set entry of a summary (``ratio_to_linear``, ``linear_label``); a JSON
    summary writes an infinite ratio as null."""
    v = v or {}
    if not v.get("linear_label"):
        return "—"
    return ratio_text(v.get("ratio_to_linear"), v["linear_label"])
