"""Neural state-space pipeline ``neural_ss``: x(k+1) = A x + B u + f(x, u), y = C x + D u + h(x, u), trained on the
simulation error with an encoder of the initial state (Beintema, Schoukens & Tóth 2021; Schoukens 2021, ECC;
docs/design.md, "Neural state-space baseline").

Composed of three parts, like the polynomial pipelines (:mod:`workbench.pipelines.parts`):

- :class:`LinearInit`: the linear part's start, an output-error model of each order in ``orders``, the best on
  the held-out tail;
- :class:`Networks`: the residual networks f, h and the encoder;
- :class:`SimulationTraining`: truncated simulation-error training (subsections, Adam, clipping, cosine decay,
  early stopping on the held-out free run, wall-clock and CPU-time budgets, period averaging).

The model and its training live in :mod:`workbench.neural` (torch, imported when a fit starts: building or
validating a configuration never imports torch).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.core.parts import ComposedParams, Part
from workbench.core.validation import check_finite, fraction, integer, positive
from workbench.data import Dataset
from workbench.neural.activations import check as check_activation
from workbench.pipelines.arrays import ArrayPipeline

if TYPE_CHECKING:
    from workbench.neural.fitted import NeuralSSFitted


@dataclass(frozen=True)
class LinearInit(Part):
    """The linear part's initialisation (:mod:`workbench.neural.linear`).

    Parameters
    ----------
    orders : list of int
        State orders tried (default one state, the damper's: chosen on its held-out tails, docs/design.md,
        "Neural state-space baseline"; ``[1, 2, 3, 4]`` lets the linear start choose): per order an ARX
        least-squares fit refined on the output error; the order whose free
        run has the lowest RMSE on the held-out tail is the model's state dimension (one entry: that order).
    max_nfev : int
        Residual evaluations of each output-error refinement at most.
    """

    orders: Sequence[int] = (1,)
    max_nfev: int = 100

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        if isinstance(self.orders, (str, bytes)) or not isinstance(self.orders, Sequence) or not len(self.orders):
            raise ValueError(f"orders must be a non-empty list of integers >= 1, got {self.orders!r}")
        object.__setattr__(self, "orders", tuple(integer(n, "orders", 1) for n in self.orders))
        integer(self.max_nfev, "max_nfev", 1)


@dataclass(frozen=True)
class Networks(Part):
    """The residual networks and the encoder (:mod:`workbench.neural.network`).

    Parameters
    ----------
    hidden : int
        Hidden units of f and of h (one hidden layer each; 0: the linear model alone).
    na, nb : int
        The encoder reads the past ``na`` outputs and ``nb`` inputs (the model's ``max_lag`` = max(na, nb)).
    encoder_hidden : int
        tanh units of the encoder's residual network (0: a linear encoder).
    activation_f, activation_h : str
        The activation of f's (the state map's) and of h's (the output map's) hidden units: ``tanh`` (bounded:
        with a stable A a bounded f keeps every free run bounded) or ``relu`` (piecewise linear, extrapolates
        linearly; h does not feed back, so it cannot make a run unbounded). Defaults tanh in f, relu in h, chosen
        on the damper's held-out tails (docs/design.md, "Neural state-space baseline");
        ``experiment=bouc_wen_neural`` keeps tanh in both, what its figures were measured with.
    """

    hidden: int = 16
    na: int = 10
    nb: int = 10
    encoder_hidden: int = 16
    activation_f: str = "tanh"
    activation_h: str = "relu"

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        integer(self.hidden, "hidden", 0)
        integer(self.na, "na", 1)
        integer(self.nb, "nb", 1)
        integer(self.encoder_hidden, "encoder_hidden", 0)
        check_activation(self.activation_f, "activation_f")
        check_activation(self.activation_h, "activation_h")


@dataclass(frozen=True)
class SimulationTraining(Part):
    """Training on the truncated simulation error (:mod:`workbench.neural.training`). The defaults are a small
    size for the default damper record (1,500 samples: 6,000 Adam steps at most); ``experiment=bouc_wen_neural``
    sets the full size (T = 100, batches of 128, 25,000 steps on the mean period of the oscillator's record).

    Parameters
    ----------
    horizon : int
        Samples T of each simulated subsection.
    batch_size : int
        Subsections per Adam step, drawn at random across the training part.
    batches_per_epoch : int
        Adam steps per epoch; the held-out free run is scored after each epoch.
    epochs : int
        Epochs at most; the learning rate decays (cosine) over ``epochs × batches_per_epoch`` steps.
    lr, lr_final : float
        Learning rate at the start and at the end of the cosine decay.
    clip : float
        Largest gradient norm (the gradient is rescaled beyond it).
    patience : int
        Stop after this many epochs without a lower held-out free-run error (the best parameters are kept).
    validation_fraction : float
        Held-out tail of the record for the order choice and early stopping, in [0, 1) (0: the training part).
    time_budget_s : float or None
        Wall-clock budget of the fit, s: training stops before an epoch that would pass it (the time spent plus
        the mean epoch's; the first epoch always runs; None: none).
    cpu_budget_s : float or None
        CPU-time budget of the fit (``time.process_time`` of the fitting process, s), kept the same way (None:
        none). Unlike the wall clock it does not count other processes' time.
    average_period : int
        Samples per period of a periodic record in steady state (0: none). The training part's whole periods
        are averaged into one (output noise std / √n for n periods; a partial period left before the held-out
        tail is dropped), and its subsections wrap around that period; the held-out tail stays as recorded.
    """

    horizon: int = 50
    batch_size: int = 32
    batches_per_epoch: int = 20
    epochs: int = 300
    lr: float = 3e-3
    lr_final: float = 1e-5
    clip: float = 1.0
    patience: int = 100
    validation_fraction: float = 0.2
    time_budget_s: float | None = 600.0
    cpu_budget_s: float | None = None
    average_period: int = 0

    def check(self) -> None:
        """ValueError naming the field for a bad value."""
        for key in ("horizon", "batch_size", "batches_per_epoch", "epochs", "patience"):
            integer(getattr(self, key), key, 1)
        positive(self.lr, "lr")
        positive(self.lr_final, "lr_final")
        positive(self.clip, "clip")
        fraction(self.validation_fraction, "validation_fraction")
        for key in ("time_budget_s", "cpu_budget_s"):
            if getattr(self, key) is not None:
                positive(getattr(self, key), key)
        integer(self.average_period, "average_period", 0)


class NeuralSSPipeline(ArrayPipeline, ComposedParams):
    """Neural state-space model trained on the simulation error: ``fit(train: Dataset) -> NeuralSSFitted``.

    Parameters
    ----------
    name : str
        The run's name (the catalog key in a comparison).
    linear : LinearInit
        The linear part's initialisation and the state order.
    networks : Networks
        Sizes of f, h and the encoder.
    training : SimulationTraining
        The simulation-error training.
    seed : int
        All randomness (network initialisation, subsections).
    device : str
        ``cpu``, ``cuda`` or ``auto`` (a GPU when present); the fitted model evaluates on the CPU.
    num_threads : int or None
        torch intra-op threads during ``fit`` (restored after; None: torch's setting).
    """

    PARTS = {"linear": LinearInit, "networks": Networks, "training": SimulationTraining}

    @property
    def SCHEDULE_WEIGHT(self) -> float:  # the workers' scheduling attribute (workbench.runs.workers)
        """Relative cost for the order in which parallel workers take pipelines (longest first; wall time only,
        never results): 1 + the training's simulated samples (epochs × batches × batch size × horizon) / 10⁶ —
        10.6 at the default 300 epochs (the damper comparison's longest fit: 9–22 s), 2.0 at the 30 of
        ``experiment=bouc_wen``."""
        t = self.training
        return 1.0 + t.epochs * t.batches_per_epoch * t.batch_size * t.horizon / 1e6

    def __init__(
        self,
        name: str = "neural_ss",
        linear: LinearInit = LinearInit(),
        networks: Networks = Networks(),
        training: SimulationTraining = SimulationTraining(),
        seed: int = 0,
        device: str = "cpu",
        num_threads: int | None = 1,
    ) -> None:
        self.name = name
        self.linear = linear
        self.networks = networks
        self.training = training
        self.seed = seed
        self.device = device
        self.num_threads = num_threads

    def check_params(self) -> None:
        """ValueError naming the parameter for a bad value (runs first in ``fit``)."""
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"name must be a non-empty string, got {self.name!r}")
        for key, cls in self.PARTS.items():
            if not isinstance(getattr(self, key), cls):
                raise ValueError(f"{key} must be a {cls.__module__}.{cls.__name__}, got {getattr(self, key)!r}")
        integer(self.seed, "seed", 0)
        if self.num_threads is not None:
            integer(self.num_threads, "num_threads", 1)

    def _settings(self) -> Any:
        from workbench.neural.training import TrainingSettings
        from workbench.rbf.device import resolve_device

        lin, net, tr = self.linear, self.networks, self.training
        return TrainingSettings(
            orders=tuple(lin.orders),
            oe_max_nfev=lin.max_nfev,
            hidden=net.hidden,
            na=net.na,
            nb=net.nb,
            encoder_hidden=net.encoder_hidden,
            activation_f=net.activation_f,
            activation_h=net.activation_h,
            **{k: v for k, v in tr.get_params().items()},
            seed=self.seed,
            device=resolve_device(self.device),
        )

    def fit_dataset(self, train: Dataset) -> NeuralSSFitted:
        """Fit on the identification record ``train``; a diverging loss keeps the best parameters with
        ``training_.success`` False. ValueError for bad parameters, NaN in the data or too short a record."""
        try:
            self.check_params()
        except ValueError as exc:
            raise ValueError(f"{self.name}: {exc}") from None
        if not isinstance(train, Dataset):
            raise ValueError(f"train must be a workbench.data.Dataset, got {type(train).__name__}")
        for col, arr in list(train.inputs.items()) + [(train.output_name, train.output)]:
            check_finite(arr, f"training dataset {train.name!r}: column {col!r}")
        if not train.input_names:
            raise ValueError(f"{self.name}: a state-space model needs at least one input")
        from workbench.neural.training import train as train_nss
        from workbench.rbf.device import deterministic, torch_threads

        t0 = time.perf_counter()
        s = self._settings()
        with torch_threads(self.num_threads), deterministic(self.seed):
            fitted = train_nss(
                np.asarray(train.output, dtype=float),
                np.asarray(train.input_matrix, dtype=float),
                input_names=train.input_names,
                output_name=train.output_name,
                s=s,
                hyper=self.plain_params(),
                name=self.name,
                t0=t0,
            )
        fitted.record_identification(train)  # the channels' units and scales (the trainer builds it without)
        return fitted
