"""A comparison run as computation: typed settings in, result objects out (docs/design.md, "Layers").

- :mod:`~workbench.experiment.runner`: ``run(RunSpec) -> Report`` (orchestrates the run; writes nothing);
- :mod:`~workbench.experiment.evaluation`: ``run_pipeline``, one pipeline fitted, evaluated and analysed
  (``PipelineSpec``, ``PipelineTimeout``); its bounding-structure analyses in :mod:`~workbench.experiment.equilibria`;
- :mod:`~workbench.experiment.workers`: the pipelines of a run fitted side by side in processes;
- :mod:`~workbench.experiment.results`: ``SetResult``, ``PipelineRun``, ``EquilibriumAnalysis``, ``Report``;
- :mod:`~workbench.experiment.settings`: ``AnalysisSettings``;
- :mod:`~workbench.experiment.summary`: ``summary.json`` document and its Markdown table;
- :mod:`~workbench.experiment.sweep`: aggregation of a multirun directory (tables, no files written);
- :mod:`~workbench.experiment.environment`: versions and git commit of a run;
- :mod:`~workbench.experiment.errors`: ``ConfigError``, the user's mistakes (one line, exit code 2).
"""

from importlib import import_module
from typing import Any

#: public name -> defining module; imported on first use, so that ``workbench.experiment.sweep`` (aggregation)
#: does not pay for the runner's imports (data, analysis, pipelines). ``environment()`` lives in
#: ``workbench.experiment.environment`` (a package attribute of that name would be the submodule)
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
        raise AttributeError(f"module 'workbench.experiment' has no attribute {name!r}")
    return getattr(import_module(f"workbench.experiment.{_EXPORTS[name]}"), name)
