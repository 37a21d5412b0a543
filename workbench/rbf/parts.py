"""The parts an RBF-NARX fit is composed of (docs/design.md, "RBF at scale"), like the polynomial pipelines'
(:mod:`workbench.pipelines.parts`):

- :class:`Network`: the Gaussian units and their initialisation (k-means centres, ridge output layer);
- :class:`OneStep`: phase 1, Adam on the teacher-forced one-step MSE;
- :class:`FreeRun`: phase 2, Adam on the free-run (simulation) MSE with truncated back-propagation through time;
- :class:`Stopping`: the held-out tail, early stopping and the time budget of both phases;
- :class:`Runtime`: where and how the fit runs (device, torch threads, progress lines), no effect on the result
  on one device.

Each is a frozen :class:`workbench.core.parts.Part` checked when it is built (ValueError starting with the field's
name; the application prefixes the config path, e.g. ``catalog.rbf.free_run.epochs``). This module imports no
torch: building or validating a configuration never pays torch's import.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.core.parts import Part
from workbench.core.validation import fraction, integer, nonnegative, number


def _optional_integer(value: int | None, name: str) -> None:
    """None, or an integer >= 1 (ValueError naming ``name``)."""
    if value is not None:
        integer(value, name, 1)


@dataclass(frozen=True)
class Network(Part):
    """The Gaussian units and their initialisation (:func:`workbench.rbf.training.initial_network`).

    Parameters
    ----------
    n_centers : int
        Gaussian units C (>= 1).
    width_init : float
        Initial widths, in standardised units (> 0).
    linear : bool
        Add a direct linear connection z -> output (D parameters): the model extrapolates like an ARX model outside
        the training range (Gaussian units decay to zero there); ``False`` gives the plain RBF network.
    ridge : float
        Ridge of the initial least-squares output layer (dimensionless, >= 0).
    kmeans_points : int or None
        k-means for the initial centres on at most this many training rows (a seeded random subsample, at least
        ``n_centers``; None: all).
    """

    n_centers: int = 40
    width_init: float = 2.0
    linear: bool = True
    ridge: float = 1e-6
    kmeans_points: int | None = 10_000

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.n_centers, "n_centers", 1)
        number(self.width_init, "width_init")
        nonnegative(self.ridge, "ridge")
        if not isinstance(self.linear, (bool, np.bool_)):
            raise ValueError(f"linear must be True or False, got {self.linear!r}")
        _optional_integer(self.kmeans_points, "kmeans_points")
        if self.kmeans_points is not None and self.kmeans_points < self.n_centers:
            raise ValueError(f"kmeans_points must be at least n_centers={self.n_centers}, got {self.kmeans_points!r}")


@dataclass(frozen=True)
class OneStep(Part):
    """Phase 1: Adam on the teacher-forced one-step MSE.

    Parameters
    ----------
    epochs : int
        Epochs at most (>= 1). An epoch uses every training row once, in minibatches of ``batch_size`` rows, or of
        ceil(n_train / ``max_batches``) rows where that is larger, so that an epoch costs a bounded number of
        optimiser steps on long records.
    lr : float
        Adam's learning rate (> 0).
    batch_size : int
        Rows per minibatch at least (>= 1).
    max_batches : int or None
        Minibatches per epoch at most (None: no cap).
    """

    epochs: int = 600
    lr: float = 0.003
    batch_size: int = 64
    max_batches: int | None = 64

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.epochs, "epochs", 1)
        number(self.lr, "lr")
        integer(self.batch_size, "batch_size", 1)
        _optional_integer(self.max_batches, "max_batches")


@dataclass(frozen=True)
class FreeRun(Part):
    """Phase 2: Adam on the free-run (simulation) MSE, truncated back-propagation through time.

    Parameters
    ----------
    epochs : int
        Epochs at most (>= 0; 0: no free-run phase).
    lr : float or None
        Adam's learning rate (> 0; None: the one-step phase's ``lr`` / 3).
    window : int
        Samples per training window; the windows tile the training part from a random offset per epoch (>= 1).
    tbptt : int
        Steps back-propagated through at a time (>= 1).
    windows_per_epoch : int or None
        Windows per epoch at most, drawn at random (None: all).
    heldout_window : int or None
        The held-out free run runs in segments of this many samples, each started from the measured outputs
        before it, batched (None: one segment).
    """

    epochs: int = 200
    lr: float | None = 0.001
    window: int = 150
    tbptt: int = 50
    windows_per_epoch: int | None = 64
    heldout_window: int | None = 500

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.epochs, "epochs", 0)
        if self.lr is not None:
            number(self.lr, "lr")
        integer(self.window, "window", 1)
        integer(self.tbptt, "tbptt", 1)
        _optional_integer(self.windows_per_epoch, "windows_per_epoch")
        _optional_integer(self.heldout_window, "heldout_window")


@dataclass(frozen=True)
class Stopping(Part):
    """When a phase, or the fit, stops (:class:`workbench.rbf.training.EarlyStopping`, ``Clock``).

    Parameters
    ----------
    validation_fraction : float
        Held-out tail of the record for early stopping (one-step MSE in phase 1, free-run MSE in phase 2), in
        [0, 1).
    patience : int
        A phase stops after this many epochs without a relative improvement of at least ``min_improvement``
        (the best parameters are kept whatever the improvement; >= 1).
    min_improvement : float
        Relative improvement that resets the patience, in [0, 1).
    time_budget_s : float or None
        Wall-clock budget of ``fit``, s (> 0; None: none). When it is reached, training stops at the end of the
        current epoch and returns the best parameters so far, ``training_.success`` True, ``stopped_early`` True
        and the message saying so. The default (600 s) leaves a third of the experiment's default
        ``pipeline_timeout_s`` (900 s) for the evaluation.
    """

    validation_fraction: float = 0.2
    patience: int = 80
    min_improvement: float = 0.0
    time_budget_s: float | None = 600.0

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        fraction(self.validation_fraction, "validation_fraction")
        integer(self.patience, "patience", 1)
        fraction(self.min_improvement, "min_improvement")
        if self.time_budget_s is not None:
            number(self.time_budget_s, "time_budget_s")


@dataclass(frozen=True)
class Runtime(Part):
    """Where and how the fit runs.

    Parameters
    ----------
    device : str
        ``cpu``, ``cuda`` (``cuda:N``) or ``auto`` (a GPU when present); a GPU's presence is checked when the fit
        starts.
    num_threads : int or None
        torch intra-op threads during ``fit`` (scoped, restored after; >= 1); 1 by default because the tensors are
        tiny and extra threads only add synchronisation cost; None keeps torch's setting.
    log_every : int
        An INFO line on ``workbench.rbf`` every this many epochs (>= 0; 0: none).
    """

    device: str = "cpu"
    num_threads: int | None = 1
    log_every: int = 25

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        d = self.device.strip().lower() if isinstance(self.device, str) else None
        if d is None or not (d in ("cpu", "cuda", "auto") or d.startswith("cuda:")):
            raise ValueError(f"device must be 'cpu', 'cuda' or 'auto', got {self.device!r}")
        _optional_integer(self.num_threads, "num_threads")
        integer(self.log_every, "log_every", 0)
