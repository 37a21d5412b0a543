"""The pipeline protocol: every identification method is fitted and judged alike.

``Pipeline.fit(train) -> Fitted``; a ``Fitted`` simulates (free run) and predicts
one step ahead on any ``Dataset`` with the same channels, reports equilibria for
constant inputs and describes itself. The experiment treats all pipelines alike.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

from workbench.data import Dataset
from workbench.narx.equilibria import Equilibrium
from workbench.narx.model import SimulationResult


@dataclass(frozen=True)
class ModelDescription:
    """What a fitted model is: size, and its equation or architecture.

    ``text`` is plain text, ``markdown`` a document for the recording/summary.
    """

    kind: str
    n_parameters: int
    n_terms: int | None
    text: str
    markdown: str
    details: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Fitted(Protocol):
    input_names: tuple[str, ...]
    max_lag: int

    def simulate(self, ds: Dataset, *, bound: float | None = None) -> SimulationResult: ...

    def predict_one_step(self, ds: Dataset) -> np.ndarray: ...

    def equilibria(self, u_bar: Mapping[str, float] | Sequence[float]) -> list[Equilibrium]: ...

    def describe(self) -> ModelDescription: ...

    def to_dict(self) -> dict[str, Any]: ...


@runtime_checkable
class Pipeline(Protocol):
    name: str

    def fit(self, train: Dataset) -> Fitted: ...
