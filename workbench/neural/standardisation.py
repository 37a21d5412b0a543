"""The neural state-space model's standardisation of its inputs and output (fitted on the training part)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Standardisation:
    """ũ = (u − ``u_mean``)/``u_std`` (n_u,), ỹ = (y − ``y_mean``)/``y_std``, fitted on the training part."""

    u_mean: np.ndarray
    u_std: np.ndarray
    y_mean: float
    y_std: float

    @classmethod
    def fit(cls, y: np.ndarray, U: np.ndarray) -> Standardisation:
        """Means and standard deviations of y (N,) and U (N, n_u) (a constant channel keeps the scale 1)."""
        su, sy = U.std(axis=0), float(np.std(y))
        return cls(U.mean(axis=0), np.where(su > 0, su, 1.0), float(np.mean(y)), sy if sy > 0 else 1.0)

    def inputs(self, U: np.ndarray) -> np.ndarray:
        """Model-unit inputs U (..., n_u) -> standardised ũ (same shape)."""
        return (np.asarray(U, dtype=float) - self.u_mean) / self.u_std

    def outputs(self, y: np.ndarray) -> np.ndarray:
        """Model-unit outputs y (...,) -> standardised ỹ (same shape)."""
        return (np.asarray(y, dtype=float) - self.y_mean) / self.y_std

    def output_values(self, yt: np.ndarray) -> np.ndarray:
        """Standardised outputs -> model units."""
        return self.y_mean + self.y_std * np.asarray(yt, dtype=float)

    def to_dict(self) -> dict[str, Any]:
        """The four fields as JSON values (the model file's ``standardisation``)."""
        return {
            "u_mean": self.u_mean.tolist(),
            "u_std": self.u_std.tolist(),
            "y_mean": self.y_mean,
            "y_std": self.y_std,
        }
