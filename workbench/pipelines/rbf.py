"""RBF-NARX pipeline adapter: hyper-parameters (mirrored by the Hydra config), validation, and
``fit(train: Dataset) -> RBFFitted`` via :func:`workbench.rbf.training.train` (Du, Lam & Zhang 2006).

The network, its training and persistence live in :mod:`workbench.rbf`; this module only adapts them to
the pipeline protocol (docs/design.md, contracts).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from importlib import import_module
from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.core.params import ConstructorParams, constructor_params, set_constructor_params
from workbench.core.validation import check_finite, integer, number
from workbench.data import Dataset
from workbench.pipelines.arrays import ArrayFit

if TYPE_CHECKING:
    from workbench.rbf.device import resolve_device
    from workbench.rbf.fitted import MODEL_KIND, MODEL_VERSION, RBFFitted
    from workbench.rbf.kmeans import kmeans

__all__ = ["MODEL_KIND", "MODEL_VERSION", "RBFFitted", "RBFPipeline", "kmeans", "resolve_device"]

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


class RBFPipeline(ArrayFit, ConstructorParams):
    """RBF-NARX pipeline: ``fit(train: Dataset) -> RBFFitted`` (Du, Lam & Zhang 2006).

    ``__init__`` stores plain parameters only (mirrored by the Hydra config
    ``_target_: workbench.pipelines.rbf.RBFPipeline``); ``fit`` validates them.

    Args:
        ylag, xlag: output / input lags (regressors y(k-1..k-ylag), u_j(k-1..k-xlag_j)); ``xlag`` is
            one int for every input or a list with one int per input (in the dataset's input order).
            The default 1 / 1 suits the default damper data (a first-order hysteretic state with v and
            sign(v) given as inputs): free-run RRSE on its four validation sets, seeds 0 and 1, was
            lowest with lag 1 on random, sine_3hz and sine_1hz (mean over the sets 0.20 / 0.24 against
            0.34 / 0.29 with lag 2 and 0.34 with lag 3; lag 2 won only on loading_unloading). A
            second-order system needs ylag >= 2 (the Bouc–Wen oscillator: ``experiment=bouc_wen`` sets lags 6,
            chosen on its validation period; docs/design.md, "RBF at scale").
        n_centers: Gaussian units C. epochs: max teacher-forced epochs (Adam, lr ``lr``). An epoch
            uses every training row once, in minibatches of ``batch_size`` rows, or of
            ceil(n_train / ``max_batches``) rows where that is larger (None: no cap), so that an
            epoch costs a bounded number of optimiser steps on long records.
            width_init: initial widths in standardised units.
        free_run_epochs: max free-run fine-tuning epochs (0: none), over windows of
            ``window`` samples tiling the training part (random offset per epoch; at most
            ``windows_per_epoch`` of them, drawn at random, None: all), back-propagating
            through ``tbptt`` steps at a time; lr ``free_run_lr`` (None: ``lr``/3).
        validation_fraction: held-out tail of the record for early stopping (one-step
            MSE in phase 1, free-run MSE in phase 2): a phase stops after ``patience`` epochs without
            a relative improvement of at least ``min_improvement`` (the best parameters are kept
            whatever the improvement). The held-out free
            run runs in segments of ``heldout_window`` samples (None: one), each started from the
            measured outputs before it, batched.
        kmeans_points: k-means for the initial centres on at most this many training rows (a seeded
            random subsample; None: all).
        time_budget_s: wall-clock budget of ``fit`` in seconds (None: none). When it is reached,
            training stops at the end of the current epoch and returns the best parameters so far,
            ``training_.success`` True, ``stopped_early`` True and the message saying so. The default
            (600 s) leaves a third of the experiment's default ``pipeline_timeout_s`` (900 s) for
            the evaluation.
        ridge: ridge of the initial least-squares output layer.
        seed: all randomness (k-means++, shuffling, offsets). device: ``cpu``, ``cuda``, ``auto``.
        log_every: INFO line on ``workbench.rbf`` every this many epochs (0: none).
        linear: add a direct linear connection z -> output (D parameters); it lets the
            model extrapolate like an ARX model outside the training range (Gaussian
            units decay to zero there). ``False`` gives the plain RBF network.
        num_threads: torch intra-op threads during ``fit`` (scoped, restored after);
            1 by default because the tensors are tiny and extra threads only add
            synchronisation cost; ``None`` keeps torch's setting.
    """

    #: relative cost for the order in which parallel workers take pipelines (longest first; wall time only;
    #: ``workbench.experiment.workers``): gradient training over many epochs
    SCHEDULE_WEIGHT = 2

    def __init__(
        self,
        name: str = "rbf",
        ylag: int = 1,
        xlag: int | Sequence[int] = 1,
        n_centers: int = 40,
        epochs: int = 600,
        lr: float = 0.003,
        batch_size: int = 64,
        width_init: float = 2.0,
        free_run_epochs: int = 200,
        window: int = 150,
        tbptt: int = 50,
        validation_fraction: float = 0.2,
        patience: int = 80,
        seed: int = 0,
        device: str = "cpu",
        log_every: int = 25,
        free_run_lr: float | None = 0.001,
        ridge: float = 1e-6,
        linear: bool = True,
        num_threads: int | None = 1,
        max_batches: int | None = 64,
        windows_per_epoch: int | None = 64,
        heldout_window: int | None = 500,
        kmeans_points: int | None = 10_000,
        time_budget_s: float | None = 600.0,
        min_improvement: float = 0.0,
    ) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.n_centers = n_centers
        self.epochs = epochs
        self.lr = lr
        self.batch_size = batch_size
        self.width_init = width_init
        self.free_run_epochs = free_run_epochs
        self.window = window
        self.tbptt = tbptt
        self.validation_fraction = validation_fraction
        self.patience = patience
        self.seed = seed
        self.device = device
        self.log_every = log_every
        self.free_run_lr = free_run_lr
        self.ridge = ridge
        self.linear = linear
        self.num_threads = num_threads
        self.max_batches = max_batches
        self.windows_per_epoch = windows_per_epoch
        self.heldout_window = heldout_window
        self.kmeans_points = kmeans_points
        self.time_budget_s = time_budget_s
        self.min_improvement = min_improvement

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters (scikit-learn convention)."""
        return constructor_params(self)

    def set_params(self, **params: Any) -> RBFPipeline:
        """Set constructor parameters by name (unknown names -> ValueError listing the allowed ones)."""
        return set_constructor_params(self, params)

    def _validated(self) -> dict[str, Any]:
        p: dict[str, Any] = {}
        p["ylag"] = integer(self.ylag, "ylag", 1)
        p["xlag"] = self.xlag  # checked in fit, against the number of inputs
        p["n_centers"] = integer(self.n_centers, "n_centers", 1)
        p["epochs"] = integer(self.epochs, "epochs", 1)
        p["free_run_epochs"] = integer(self.free_run_epochs, "free_run_epochs", 0)
        p["batch_size"] = integer(self.batch_size, "batch_size", 1)
        p["window"] = integer(self.window, "window", 1)
        p["tbptt"] = integer(self.tbptt, "tbptt", 1)
        p["patience"] = integer(self.patience, "patience", 1)
        p["log_every"] = integer(self.log_every, "log_every", 0)
        p["seed"] = integer(self.seed, "seed", 0)
        p["lr"] = number(self.lr, "lr")
        p["free_run_lr"] = p["lr"] / 3.0 if self.free_run_lr is None else number(self.free_run_lr, "free_run_lr")
        p["width_init"] = number(self.width_init, "width_init")
        p["ridge"] = number(self.ridge, "ridge", positive=False)
        if p["ridge"] < 0:
            raise ValueError(f"ridge must be >= 0, got {self.ridge!r}")
        vf = number(self.validation_fraction, "validation_fraction", positive=False)
        if not 0.0 <= vf < 1.0:
            raise ValueError(f"validation_fraction must be in [0, 1), got {self.validation_fraction!r}")
        p["validation_fraction"] = vf
        if not isinstance(self.linear, (bool, np.bool_)):
            raise ValueError(f"linear must be True or False, got {self.linear!r}")
        p["linear"] = bool(self.linear)
        p["num_threads"] = None if self.num_threads is None else integer(self.num_threads, "num_threads", 1)
        for key in ("max_batches", "windows_per_epoch", "heldout_window", "kmeans_points"):
            v = getattr(self, key)
            p[key] = None if v is None else integer(v, key, 1)
        if p["kmeans_points"] is not None and p["kmeans_points"] < p["n_centers"]:
            raise ValueError(f"kmeans_points={p['kmeans_points']} must be at least n_centers={p['n_centers']}")
        p["time_budget_s"] = None if self.time_budget_s is None else number(self.time_budget_s, "time_budget_s")
        mi = number(self.min_improvement, "min_improvement", positive=False)
        if not 0.0 <= mi < 1.0:
            raise ValueError(f"min_improvement must be in [0, 1), got {self.min_improvement!r}")
        p["min_improvement"] = mi
        from workbench.rbf.device import resolve_device

        p["device"] = resolve_device(self.device)
        return p

    def fit(self, train: Dataset) -> RBFFitted:
        """Fit on ``train`` (the identification record); returns an :class:`RBFFitted`.

        Raises ValueError for bad hyper-parameters, NaN in the data (naming the
        column and row) or an empty training window. A diverging loss does not
        raise: training stops, the best parameters are kept and
        ``fitted.training_.success`` is False with the reason in ``message``.
        """
        from workbench.rbf.device import deterministic, torch_threads
        from workbench.rbf.network import input_lags
        from workbench.rbf.training import TrainingSettings
        from workbench.rbf.training import train as train_rbf

        p = self._validated()
        if not isinstance(train, Dataset):
            raise ValueError(f"train must be a workbench.data.Dataset, got {type(train).__name__}")
        for col, arr in list(train.inputs.items()) + [(train.output_name, train.output)]:
            check_finite(arr, f"training dataset {train.name!r}: column {col!r}")
        lags = input_lags(p["xlag"], len(train.input_names))  # ValueError naming xlag
        p["xlag"] = int(p["xlag"]) if isinstance(p["xlag"], (int, np.integer)) else lags
        t0 = time.perf_counter()
        threads = p.pop("num_threads")
        settings = TrainingSettings(**p)
        y = np.asarray(train.output, dtype=float)
        U = train.input_matrix if train.input_names else np.empty((len(train), 0))
        with torch_threads(threads), deterministic(settings.seed):
            return train_rbf(
                y,
                U,
                input_names=train.input_names,
                output_name=train.output_name,
                s=settings,
                hyper={
                    **self.get_params(),
                    "device": str(settings.device),
                    "xlag": p["xlag"] if isinstance(p["xlag"], int) else list(p["xlag"]),
                },
                name=self.name,
                t0=t0,
            )
