"""A finished run evaluated again from its files: its saved models on the data rebuilt from its config.

The figures of a run (``experiments/figures.py``) need the free runs, loops and bounding structures as
arrays; the run wrote metrics and models, not arrays. :func:`replay` re-runs the evaluation (not the fits)
with the same code as the run (``evaluation.evaluate_fitted``), after :func:`check_same_data` has made sure
that the data built from the recorded config are the run's own (same fingerprint).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from threadpoolctl import threadpool_limits

from workbench.data import DataBundle
from workbench.pipelines.base import Fitted
from workbench.runs.evaluation import evaluate_fitted
from workbench.runs.results import PipelineRun
from workbench.runs.settings import AnalysisSettings


def check_same_data(bundle: DataBundle, summary: Mapping[str, Any], where: str) -> None:
    """ValueError naming ``where`` when ``bundle`` is not the data the run was fitted on (the data
    fingerprint differs: the recorded CSV changed, or the data code did)."""
    want = (summary.get("data") or {}).get("fingerprint")
    if want is None:
        raise ValueError(f"{where}: the run has no data (it failed before building them): nothing to plot")
    if bundle.fingerprint != want:
        raise ValueError(
            f"{where}: the data rebuilt from the run's config differ from the run's (fingerprint "
            f"{bundle.fingerprint[:12]}… vs {want[:12]}…): the data file or the data code changed since the run"
        )


def replay(
    bundle: DataBundle,
    models: Mapping[str, Fitted],
    analysis: AnalysisSettings,
    targets: Mapping[str, str] | None = None,
) -> dict[str, PipelineRun]:
    """Each saved model evaluated on every validation set of ``bundle`` (free run, one-step prediction,
    loops, equilibria and bounding structure), as the run evaluated it."""
    out = {}
    with threadpool_limits(limits=1):
        for name, fitted in models.items():
            run = PipelineRun(name, (targets or {}).get(name, ""), fitted=fitted)
            run.description = fitted.describe()
            out[name] = evaluate_fitted(run, bundle, analysis)
    return out
