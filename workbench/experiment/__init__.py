"""A comparison run as computation: typed settings in, result objects out (docs/design.md, "Layers").

- :mod:`~workbench.experiment.runner`: ``run(RunSpec) -> Report`` (fits, evaluates, analyses; writes nothing);
- :mod:`~workbench.experiment.results`: ``SetResult``, ``PipelineRun``, ``EquilibriumAnalysis``, ``Report``;
- :mod:`~workbench.experiment.settings`: ``AnalysisSettings``;
- :mod:`~workbench.experiment.summary`: ``summary.json`` document and its Markdown table;
- :mod:`~workbench.experiment.sweep`: aggregation of a multirun directory (tables, no files written);
- :mod:`~workbench.experiment.environment`: versions and git commit of a run.
"""
from workbench.experiment.environment import PACKAGES, environment
from workbench.experiment.results import EquilibriumAnalysis, PipelineRun, Report, SetResult
from workbench.experiment.runner import ConfigError, PipelineSpec, PipelineTimeout, RunSpec, config_hash, run
from workbench.experiment.settings import AnalysisSettings

__all__ = [
    "PACKAGES", "AnalysisSettings", "ConfigError", "EquilibriumAnalysis", "PipelineRun", "PipelineSpec",
    "PipelineTimeout", "Report", "RunSpec", "SetResult", "config_hash", "environment", "run",
]
