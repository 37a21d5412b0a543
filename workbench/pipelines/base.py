"""The pipeline protocol: every identification method is fitted and judged alike (docs/design.md, contracts).

``Pipeline.fit(train) -> Fitted``; a ``Fitted`` simulates (free run), predicts one step and k steps ahead
(``predict(ds, steps=k)``) on any ``Dataset`` with the same channels, gives its one-step residuals (per
predictor: the full NARMAX model and its NARX part for a polynomial model with noise terms), reports equilibria for constant inputs, describes itself, and carries
its polynomial form (``polynomial()``: the NARX model on the signals y, x1, …, with its parameter
covariance; None for a network), its selection record (``steps``) and training record (``training_``, ``loss_history_``) — None/empty where a
method has no such stage. Estimators follow scikit-learn: ``__init__`` stores parameters,
``get_params``/``set_params``, ``fit`` validates and returns the fitted model.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any, Protocol, runtime_checkable

import numpy as np

from workbench.core.results import ModelDescription, SimulationResult, TrainingReport
from workbench.data import Dataset
from workbench.narx.equilibria import Equilibrium
from workbench.narx.model import PolynomialNARX
from workbench.narx.steps import SelectionSteps

__all__ = ["Fitted", "ModelDescription", "Pipeline", "SelectionSteps", "TrainingReport"]


@runtime_checkable
class Fitted(Protocol):
    input_names: tuple[str, ...]
    max_lag: int
    steps: SelectionSteps
    training_: TrainingReport | None
    loss_history_: Mapping[str, np.ndarray]

    def simulate(self, ds: Dataset, *, bound: float | None = None) -> SimulationResult: ...

    def predict_one_step(self, ds: Dataset) -> np.ndarray: ...

    def predict(self, ds: Dataset, steps: int | float | None = 1, *, bound: float | None = None) -> np.ndarray: ...

    def one_step_residuals(self, ds: Dataset) -> Mapping[str, np.ndarray]: ...

    def polynomial(self) -> PolynomialNARX | None: ...

    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float]) -> list[Equilibrium]: ...

    def describe(self) -> ModelDescription: ...

    def to_dict(self) -> dict[str, Any]: ...


@runtime_checkable
class Pipeline(Protocol):
    name: str

    def fit(self, train: Dataset) -> Fitted: ...

    def get_params(self, deep: bool = True) -> dict[str, Any]: ...

    def set_params(self, **params: Any) -> Pipeline: ...
