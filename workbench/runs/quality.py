"""Honest status of a fitted model (docs/design.md, "Model quality"): ``poor`` where the model is useless
as a simulator, with the reason. A poor model is a result, not an error: the run's status and exit code do
not change, and its numbers are reported like any other's.

A model is **poor** when

1. its free-run RRSE on some validation set is at least :data:`POOR_RRSE` (1: no better than predicting
   that set's mean output; a diverged free run counts as infinite), or
2. it is bounded but useless:

   - its free-run RRSE exceeds :data:`USELESS_RRSE` (0.95) on every validation set: it explains less than
     10 % of the output's variance anywhere (1 - 0.95² ≈ 0.1), e.g. a near-constant free run; or
   - its free run does not depend on its inputs (no process term holds an input, e.g. ``y(k) = -0.14 y(k-1)``),
     so it can only decay to its equilibrium whatever the excitation.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

#: free-run RRSE at or above which a model is no better than the mean of the validation output
POOR_RRSE = 1.0
#: free-run RRSE above which, on every validation set, a bounded model explains < 10 % of the output variance
USELESS_RRSE = 0.95
#: pipeline statuses whose model was fitted and evaluated (their metrics are reported)
EVALUATED = ("ok", "poor")


def input_free(fitted: Any) -> bool:
    """Whether ``fitted``'s free run ignores its inputs: a polynomial model without an input factor in
    any process term (RBF models always read their inputs)."""
    model = getattr(fitted, "model", None)
    terms = getattr(model, "terms", None)
    if terms is None:
        return False
    inputs = set(getattr(model, "inputs", ()))
    return not any(t.signals & inputs for t in terms)


def poor_reason(fitted: Any, rrse_by_set: Mapping[str, float]) -> str | None:
    """Why the model is poor (module docstring), or None; ``rrse_by_set``: free-run RRSE per validation set
    (inf for a diverged run)."""
    reasons = []
    diverged = [k for k, v in rrse_by_set.items() if v is None or not math.isfinite(v)]
    if diverged:
        reasons.append(f"free run diverged on {', '.join(diverged)}")
    high = {k: v for k, v in rrse_by_set.items() if k not in diverged and v >= POOR_RRSE}
    if high:
        cells = ", ".join(f"{k} ({v:.4g})" for k, v in high.items())
        reasons.append(f"free-run RRSE >= {POOR_RRSE:g} (no better than the mean output) on {cells}")
    bad = [*diverged, *high]
    finite = [v for v in rrse_by_set.values() if v is not None and math.isfinite(v)]
    if not bad and finite and all(v > USELESS_RRSE for v in finite):
        cells = ", ".join(f"{k} {v:.4g}" for k, v in rrse_by_set.items())
        reasons.append(
            f"free-run RRSE > {USELESS_RRSE:g} on every validation set ({cells}): explains < 10 % of the output"
        )
    if input_free(fitted):
        reasons.append("no term holds an input: the free run ignores the excitation")
    return "; ".join(reasons) or None
