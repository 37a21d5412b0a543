"""Result objects shared by every model kind (polynomial NARX, RBF-NARX)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass(frozen=True)
class SimulationResult:
    """Free-run output ``y`` (N,); after a divergence the remaining samples are NaN.

    ``diverged_at`` is the first sample whose value was non-finite or beyond
    ``bound`` (None when the run stayed bounded).
    """

    y: np.ndarray
    diverged: bool
    diverged_at: int | None
    bound: float
    message: str = ""

    @property
    def success(self) -> bool:
        """Whether the free run stayed finite and within its bound over the whole record (not ``diverged``)."""
        return not self.diverged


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


@dataclass(frozen=True)
class TrainingReport:
    """Outcome of an iterative (gradient) fit: ``success`` false when the loss diverged (best parameters kept);
    ``fit_time_s`` wall-clock and ``cpu_time_s`` CPU seconds of the fit (None: not measured)."""

    success: bool
    message: str
    epochs_one_step: int
    epochs_free_run: int
    best_epoch: int
    best_heldout: float
    stopped_early: bool
    fit_time_s: float
    threads: int
    device: str
    cpu_time_s: float | None = None
