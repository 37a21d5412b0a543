"""RBF-NARX pipeline adapter: its parts (:mod:`workbench.rbf.parts`, mirrored by the Hydra config), their check,
and ``fit(train: Dataset) -> RBFFitted`` via :func:`workbench.rbf.training.train` (Du, Lam & Zhang 2006).

The network, its training and persistence live in :mod:`workbench.rbf`; this module only adapts them to
the pipeline protocol (docs/design.md, contracts).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from importlib import import_module
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from workbench.core.parts import ComposedParams, Part
from workbench.core.validation import check_finite, integer
from workbench.data import Dataset
from workbench.pipelines.arrays import ArrayPipeline
from workbench.rbf.parts import FreeRun, Network, OneStep, Runtime, Stopping

if TYPE_CHECKING:
    from workbench.rbf.device import resolve_device
    from workbench.rbf.fitted import MODEL_KIND, MODEL_VERSION, RBFFitted
    from workbench.rbf.kmeans import kmeans
    from workbench.rbf.training import TrainingSettings

__all__ = [
    "MODEL_KIND",
    "MODEL_VERSION",
    "FreeRun",
    "Network",
    "OneStep",
    "RBFFitted",
    "RBFPipeline",
    "Runtime",
    "Stopping",
    "kmeans",
    "resolve_device",
]

#: names of the torch-backed modules re-exported here, imported on first use: building or validating a
#: configuration (``workbench.app.schema`` reads this constructor) must not pay torch's ~2 s import
_LAZY = {
    "MODEL_KIND": "workbench.rbf.fitted",
    "MODEL_VERSION": "workbench.rbf.fitted",
    "RBFFitted": "workbench.rbf.fitted",
    "kmeans": "workbench.rbf.kmeans",
    "resolve_device": "workbench.rbf.device",
}


def __getattr__(name: str) -> Any:
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(_LAZY[name]), name)


class RBFPipeline(ArrayPipeline, ComposedParams):
    """RBF-NARX pipeline: ``fit(train: Dataset) -> RBFFitted`` (Du, Lam & Zhang 2006), composed of parts like the
    polynomial pipelines (:mod:`workbench.rbf.parts`; docs/design.md, "RBF at scale").

    ``__init__`` stores its arguments as given (mirrored by the Hydra config
    ``_target_: workbench.pipelines.rbf.RBFPipeline``); the parts check themselves when built, ``fit`` checks the
    rest. ``get_params(deep=True)`` lists every part's fields as ``part__field``; ``set_params(part__field=v)``
    replaces the part by a checked copy.

    Parameters
    ----------
    name : str
        The run's name (the catalog key in a comparison).
    ylag : int
        Output lags: regressors y(k-1..k-ylag) (>= 1).
    xlag : int or list of int
        Input lags u_j(k-1..k-xlag_j): one int for every input or one per input (in the dataset's input order).
        The default 1 / 1 suits the default damper data (a first-order hysteretic state with v and sign(v) given
        as inputs): free-run RRSE on its four validation sets, seeds 0 and 1, was lowest with lag 1 on random,
        sine_3hz and sine_1hz (mean over the sets 0.20 / 0.24 against 0.34 / 0.29 with lag 2 and 0.34 with lag
        3; lag 2 won only on loading_unloading). A second-order system needs ylag >= 2 (the Bouc–Wen
        oscillator: ``experiment=bouc_wen`` sets lags 6, chosen on its validation period).
    network : Network
        The Gaussian units and their initialisation.
    one_step : OneStep
        Phase 1: teacher-forced one-step training.
    free_run : FreeRun
        Phase 2: free-run fine-tuning (``epochs: 0``: none).
    stopping : Stopping
        The held-out tail, early stopping and the time budget.
    runtime : Runtime
        Device, torch threads and progress lines.
    seed : int
        All randomness (k-means++, shuffling, offsets).
    """

    #: the part parameters and the class each must be an instance of
    PARTS: ClassVar[dict[str, type[Part]]] = {
        "network": Network,
        "one_step": OneStep,
        "free_run": FreeRun,
        "stopping": Stopping,
        "runtime": Runtime,
    }
    #: relative cost for the order in which parallel workers take pipelines (longest first; wall time only;
    #: ``workbench.runs.workers``): gradient training over many epochs
    SCHEDULE_WEIGHT = 2

    def __init__(
        self,
        name: str = "rbf",
        ylag: int = 1,
        xlag: int | Sequence[int] = 1,
        network: Network = Network(),
        one_step: OneStep = OneStep(),
        free_run: FreeRun = FreeRun(),
        stopping: Stopping = Stopping(),
        runtime: Runtime = Runtime(),
        seed: int = 0,
    ) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.network = network
        self.one_step = one_step
        self.free_run = free_run
        self.stopping = stopping
        self.runtime = runtime
        self.seed = seed

    def check_params(self) -> None:
        """ValueError naming the parameter for a bad value (runs first in ``fit``); ``xlag`` is checked in
        ``fit``, against the number of inputs."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        integer(self.ylag, "ylag", 1)
        for key, cls in self.PARTS.items():
            value = getattr(self, key)
            if not isinstance(value, cls):
                raise ValueError(f"{key} must be a {cls.__module__}.{cls.__name__}, got {value!r}")
        integer(self.seed, "seed", 0)

    def _settings(self, xlag: int | list[int]) -> TrainingSettings:
        """The checked settings of one fit: ``free_run.lr`` None resolved to ``one_step.lr`` / 3, the device."""
        from workbench.rbf.device import resolve_device
        from workbench.rbf.training import TrainingSettings

        free_run = self.free_run
        if free_run.lr is None:
            free_run = free_run.replace(lr=float(self.one_step.lr) / 3.0)
        return TrainingSettings(
            ylag=int(self.ylag),
            xlag=xlag,
            network=self.network,
            one_step=self.one_step,
            free_run=free_run,
            stopping=self.stopping,
            seed=int(self.seed),
            log_every=self.runtime.log_every,
            device=resolve_device(self.runtime.device),
        )

    def fit_dataset(self, train: Dataset) -> RBFFitted:
        """Fit on ``train`` (the identification record); returns an :class:`RBFFitted` with the record's channel
        units and scales.

        Raises ValueError for bad parameters, NaN in the data (naming the column and row) or an empty training
        window. A diverging loss does not raise: training stops, the best parameters are kept and
        ``fitted.training_.success`` is False with the reason in ``message``. The model file's ``hyper`` is
        :meth:`plain_params` with the resolved device and lags (before this layout, a flat ``{key: value}``
        object: both load alike, ``hyper`` is a record only).
        """
        from workbench.rbf.device import deterministic, torch_threads
        from workbench.rbf.network import input_lags
        from workbench.rbf.training import train as train_rbf

        self.check_params()
        if not isinstance(train, Dataset):
            raise ValueError(f"train must be a workbench.data.Dataset, got {type(train).__name__}")
        for col, arr in list(train.inputs.items()) + [(train.output_name, train.output)]:
            check_finite(arr, f"training dataset {train.name!r}: column {col!r}")
        lags = input_lags(self.xlag, len(train.input_names))  # ValueError naming xlag
        xlag = int(self.xlag) if isinstance(self.xlag, (int, np.integer)) else lags
        t0 = time.perf_counter()
        settings = self._settings(xlag)
        y = np.asarray(train.output, dtype=float)
        U = train.input_matrix if train.input_names else np.empty((len(train), 0))
        hyper = self.plain_params()
        hyper.update(xlag=xlag if isinstance(xlag, int) else list(xlag))
        hyper["runtime"]["device"] = str(settings.device)
        with torch_threads(self.runtime.num_threads), deterministic(settings.seed):
            fitted = train_rbf(
                y,
                U,
                input_names=train.input_names,
                output_name=train.output_name,
                s=settings,
                hyper=hyper,
                name=self.name,
                t0=t0,
            )
        fitted.record_identification(train)  # the channels' units and scales (the trainer builds it without)
        return fitted
