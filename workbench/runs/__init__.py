"""A comparison run as computation: typed settings in, result objects out (docs/design.md, "Layers").

- :mod:`~workbench.runs.runner`: ``run(RunSpec) -> Report`` (orchestrates the run; writes nothing);
- :mod:`~workbench.runs.evaluation`: ``run_pipeline``, one pipeline fitted, evaluated and analysed
  (``PipelineSpec``, ``PipelineTimeout``); its bounding-structure analyses in :mod:`~workbench.runs.equilibria`;
- :mod:`~workbench.runs.workers`: the pipelines of a run fitted side by side in processes;
- :mod:`~workbench.runs.results`: ``SetResult``, ``PipelineRun``, ``EquilibriumAnalysis``, ``Report``;
- :mod:`~workbench.runs.settings`: ``AnalysisSettings``;
- :mod:`~workbench.runs.summary`: ``summary.json`` document and its Markdown table;
- :mod:`~workbench.runs.sweep`: aggregation of a multirun directory (tables, no files written);
- :mod:`~workbench.runs.environment`: versions and git commit of a run;
- :mod:`~workbench.runs.errors`: ``ConfigError``, the user's mistakes (one line, exit code 2).
"""

from importlib import import_module
from typing import Any

#: public name -> defining module; imported on first use, so that ``workbench.runs.sweep`` (aggregation)
#: does not pay for the runner's imports (data, analysis, pipelines). ``environment()`` lives in
#: ``workbench.runs.environment`` (a package attribute of that name would be the submodule)
_EXPORTS = {
    "PACKAGES": "environment",
    "AnalysisSettings": "settings",
    "EquilibriumAnalysis": "results",
    "PipelineRun": "results",
    "Report": "results",
    "SetResult": "results",
    "ConfigError": "errors",
    "PipelineSpec": "evaluation",
    "PipelineTimeout": "evaluation",
    "RunSpec": "runner",
    "config_hash": "runner",
    "run": "runner",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'workbench.runs' has no attribute {name!r}")
    return getattr(import_module(f"workbench.runs.{_EXPORTS[name]}"), name)
