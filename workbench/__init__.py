"""Identification of hysteretic systems: polynomial NARX (ERR/AIC, term clusters, simulation-error
selection), an RBF-NARX baseline, equilibria and bounding structures (Martins & Aguirre 2016).

The library's entry points (imported on first use, so ``import workbench`` stays light)::

    import workbench
    from workbench.pipelines import ClusterPipeline
    fitted = ClusterPipeline().fit(U, y)            # U (N, n_inputs), y (N,), physical units
    fitted.save("cluster.json")
    model = workbench.load_model("cluster.json")   # or workbench.load_run(run_directory).models
    model.simulate(U_new, y0).y                     # physical units in and out
    print(model.equation())

``Dataset`` (``Dataset.from_arrays``), ``load_model``, ``save_model``, ``load_run``, ``blas_threads``.
"""

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

#: public name -> defining module (imported on first use)
_EXPORTS = {
    "Dataset": "workbench.core.dataset",
    "ChannelScales": "workbench.core.scales",
    "blas_threads": "workbench.core.threads",
    "load_model": "workbench.pipelines.io",
    "save_model": "workbench.pipelines.io",
    "load_run": "workbench.runs.loading",
    "RunOutputs": "workbench.runs.loading",
}
__all__ = ["__version__", *sorted(_EXPORTS)]


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'workbench' has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name]), name)
