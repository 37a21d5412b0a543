"""Free-run error inside and outside the identification record's input coverage (docs/design.md, "Model
validation", *Coverage split*).

A validation record can drive a model where the identification record was sparse or absent (the damper's sine
records: E above its identification range, |v| in the tail of the random record's distribution). The coverage of
input channel j is [q_j(α), q_j(1 − α)], its α- and (1 − α)-quantiles over the identification record; a validation
sample lies *outside* when any input channel leaves its coverage. The split::

    RRSE_inside  = RMS(e over inside samples)  / std(y over the record)
    RRSE_outside = RMS(e over outside samples) / std(y over the record)

shares the record's RRSE denominator, so RRSE² = f_in RRSE_inside² + f_out RRSE_outside² (f the fractions): equal
errors everywhere give both the record's RRSE, and a model that interpolates well but extrapolates poorly shows
RRSE_outside ≫ RRSE_inside.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: quantile α of the coverage's default bounds: the central 95 % of each identification input
COVERAGE_QUANTILE = 0.025


@dataclass(frozen=True)
class InputCoverage:
    """Per-input bounds [lower_j, upper_j] of an identification record (model units).

    Attributes
    ----------
    names : tuple of str
        Input channel names, in the column order of the input matrices.
    lower, upper : numpy.ndarray
        (n_u,) the α- and (1 − α)-quantiles of each input over the identification record.
    quantile : float
        α, in [0, 0.5).
    """

    names: tuple[str, ...]
    lower: np.ndarray
    upper: np.ndarray
    quantile: float

    @classmethod
    def of_record(cls, U: np.ndarray, names: Sequence[str], quantile: float = COVERAGE_QUANTILE) -> InputCoverage:
        """The coverage of the identification inputs ``U`` (N, n_u) named ``names``; ValueError for a bad
        quantile, a shape mismatch or non-finite inputs."""
        U = np.asarray(U, dtype=float)
        if U.ndim != 2 or U.shape[1] != len(names) or U.shape[0] < 1:
            raise ValueError(f"U must be (N >= 1, {len(names)}) for inputs {list(names)}, got {U.shape}")
        q = float(quantile)
        if not (0.0 <= q < 0.5):
            raise ValueError(f"coverage quantile must lie in [0, 0.5), got {quantile!r}")
        if not np.all(np.isfinite(U)):
            raise ValueError("the identification inputs must be finite to define their coverage")
        lo, hi = np.quantile(U, [q, 1.0 - q], axis=0)
        return cls(tuple(names), lo, hi, q)

    def outside(self, U: np.ndarray) -> np.ndarray:
        """(N,) bool: the samples of ``U`` (N, n_u; the same channels) where some input leaves its bounds."""
        U = np.asarray(U, dtype=float)
        if U.ndim != 2 or U.shape[1] != len(self.names):
            raise ValueError(f"U must be (N, {len(self.names)}) for inputs {list(self.names)}, got {U.shape}")
        return np.any((U < self.lower) | (U > self.upper), axis=1)


@dataclass(frozen=True)
class CoverageSplit:
    """The free-run error split by coverage (module docstring); a part with no samples has NaN RRSE."""

    rrse_inside: float
    rrse_outside: float
    outside_fraction: float
    n_inside: int
    n_outside: int

    def to_dict(self) -> dict[str, float | None]:
        """JSON-friendly: NaN as None."""
        return {
            "rrse_inside": _none_if_nan(self.rrse_inside),
            "rrse_outside": _none_if_nan(self.rrse_outside),
            "outside_fraction": self.outside_fraction,
            "n_inside": self.n_inside,
            "n_outside": self.n_outside,
        }


def coverage_split(y: np.ndarray, yhat: np.ndarray, outside: np.ndarray, skip: int = 0) -> CoverageSplit:
    """Split the free-run error of ``yhat`` against ``y`` (both (N,)) by the mask ``outside`` (N,) from sample
    ``skip`` on (the samples the RRSE counts); ValueError for mismatched shapes, a non-finite ``yhat`` (a
    diverged run has no split) or fewer than two counted samples."""
    y, yhat, out = np.asarray(y, dtype=float), np.asarray(yhat, dtype=float), np.asarray(outside, dtype=bool)
    if not (y.shape == yhat.shape == out.shape) or y.ndim != 1:
        raise ValueError(f"y, yhat and outside must be (N,) of one length, got {y.shape}, {yhat.shape}, {out.shape}")
    y, yhat, out = y[skip:], yhat[skip:], out[skip:]
    if y.shape[0] < 2:
        raise ValueError(f"{y.shape[0]} samples after skip={skip}: too few for an RRSE")
    if not np.all(np.isfinite(yhat)):
        raise ValueError("yhat is not finite (a diverged free run): no coverage split")
    std = float(np.std(y))
    e2 = (yhat - y) ** 2
    n_out = int(np.sum(out))
    n_in = int(out.shape[0] - n_out)
    return CoverageSplit(_part_rrse(e2[~out], std), _part_rrse(e2[out], std), n_out / out.shape[0], n_in, n_out)


def _part_rrse(e2: np.ndarray, std: float) -> float:
    """RMS of the squared errors ``e2`` (n,) over the record's output ``std``; NaN for no samples or std 0."""
    return float(np.sqrt(np.mean(e2)) / std) if e2.size and std > 0 else float("nan")


def _none_if_nan(v: float) -> float | None:
    """None for NaN (JSON has no NaN), else ``v``."""
    return None if math.isnan(v) else v
