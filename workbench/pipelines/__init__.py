"""The identification pipelines, each ``fit(train: Dataset)`` or ``fit(U, y)`` -> a fitted model
(docs/design.md, "Contracts"): classical (ERR + AIC), cluster (term clusters), sem (simulation-error
selection), rbf (torch RBF-NARX), neural_ss (torch neural state-space model), and the linear baselines arx
(least squares) and oe (output error). Imported on first use: the RBF and neural state-space pipelines import
torch when they fit."""

from importlib import import_module
from typing import Any

#: public name -> defining module
_EXPORTS = {
    "ClassicalPipeline": "classical",
    "ClusterPipeline": "cluster",
    "SEMPipeline": "sem",
    "RBFPipeline": "rbf",
    "ARXPipeline": "linear",
    "OEPipeline": "linear",
    "NeuralSSPipeline": "neural_ss",
    "PolynomialFitted": "polynomial_fitted",
    "RBFFitted": "rbf",
    "Fitted": "base",
    "Pipeline": "base",
    "load_model": "io",
    "save_model": "io",
}
#: the pipelines by their config name (``conf/pipeline/<name>.yaml``)
PIPELINES = {
    "classical": "ClassicalPipeline",
    "cluster": "ClusterPipeline",
    "sem": "SEMPipeline",
    "rbf": "RBFPipeline",
    "arx": "ARXPipeline",
    "oe": "OEPipeline",
    "neural_ss": "NeuralSSPipeline",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'workbench.pipelines' has no attribute {name!r}")
    return getattr(import_module(f"workbench.pipelines.{_EXPORTS[name]}"), name)
