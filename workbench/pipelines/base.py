"""The pipeline protocol: every identification method is fitted and judged alike (docs/design.md, contracts).

``Pipeline.fit(train) -> Fitted`` (or ``fit(U, y)`` from arrays; the base class
:class:`~workbench.pipelines.arrays.ArrayPipeline` has it, a pipeline implements ``fit_dataset(train)``); a
``Fitted`` simulates (free run), predicts one step and k steps ahead (``predict(ds, steps=k)``) on any
``Dataset`` with the same channels or on arrays, in physical units unless told ``scaled=True`` (its
``scales``: channel names, units, scales), gives its one-step residuals (per predictor: the full NARMAX model
and its NARX part for a polynomial model with noise terms), reports equilibria for constant inputs, describes
itself, and carries its polynomial form (``polynomial()``: the NARX model on the signals y, x1, …, with its
parameter covariance; None for a network), its selection record (``steps``) and training record (``training_``,
``loss_history_``) — None/empty where a method has no such stage. Estimators follow scikit-learn: ``__init__`` stores parameters,
``get_params``/``set_params``, ``fit`` validates and returns the fitted model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.core.scales import ChannelScales
from workbench.data import Dataset
from workbench.narx.equilibria import Equilibrium
from workbench.narx.model import PolynomialNARX
from workbench.narx.steps import SelectionSteps

__all__ = ["Fitted", "ModelDescription", "Pipeline", "SelectionSteps", "TrainingReport"]


@runtime_checkable
class Fitted(Protocol):
    """A fitted model: free run, one-step prediction, equilibria, description and its records."""

    input_names: tuple[str, ...]
    max_lag: int
    steps: SelectionSteps
    training_: TrainingReport | None
    loss_history_: Mapping[str, np.ndarray]

    scales: ChannelScales

    def simulate(
        self, data: Any, y0: Any = None, *, bound: float | None = None, scaled: bool | None = None
    ) -> SimulationResult:
        """Free run over the inputs of ``data`` (a Dataset, or arrays with ``y0``) from its first ``max_lag``
        outputs, physical values unless ``scaled`` (a scaled Dataset: its own units); |y| > ``bound`` counts as
        divergence."""
        ...

    def predict_one_step(self, data: Any, y: Any = None, *, scaled: bool | None = None) -> np.ndarray:
        """One-step-ahead prediction (N,) on ``data`` (a Dataset, or arrays with ``y``), units as ``simulate``."""
        ...

    def predict(self, ds: Dataset, steps: int | float | None = 1, *, bound: float | None = None) -> np.ndarray:
        """k-step-ahead prediction on ``ds`` (N,): 1 = one-step, None / inf = free run (docs/design.md,
        "Model validation: k-step-ahead prediction")."""
        ...

    def predict_horizons(
        self, ds: Dataset, horizons: Sequence[int], *, bound: float | None = None
    ) -> Mapping[int, np.ndarray]:
        """{k: k-step-ahead prediction (N,)} on ``ds`` for several horizons 1 ≤ k < N − max_lag, from one
        recursion of max(k) steps (cheaper than one ``predict`` per k)."""
        ...

    def one_step_residuals(self, ds: Dataset) -> Mapping[str, np.ndarray]:
        """One-step residuals (N - max_lag,) per predictor ("NARMAX" and "NARX part", "NARX", "one-step")."""
        ...

    def polynomial(self) -> PolynomialNARX | None:
        """The polynomial NARX model with its parameter covariance; None for a network."""
        ...

    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float]) -> list[Equilibrium]:
        """Equilibria for constant inputs ``u_bar`` (by channel name or in input order)."""
        ...

    def describe(self) -> ModelDescription:
        """The model as text and Markdown with its size."""
        ...

    def to_dict(self) -> dict[str, Any]:
        """The model as a JSON-safe document (the model file)."""
        ...


@runtime_checkable
class Pipeline(Protocol):
    """An identification method: parameters in ``__init__``, ``fit(train) -> Fitted`` (or ``fit(U, y)``)."""

    name: str

    def fit(self, U: Any, y: Any = None, **options: Any) -> Fitted:
        """Identify a model on the identification record ``U`` (a Dataset), or on the arrays U (N, n_inputs) and
        y (N,) with the array options of :meth:`~workbench.pipelines.arrays.ArrayPipeline.fit`."""
        ...

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Constructor parameters (scikit-learn convention; ``deep``: nested parts as ``part__field``)."""
        ...

    def set_params(self, **params: Any) -> Pipeline:
        """Set constructor parameters by name (``part__field`` for a part's field); returns the pipeline."""
        ...
