"""Error metrics between a measured output y (N,) and a model output ŷ (N,).

Every metric skips the first ``skip`` samples (the initial-condition window).
A non-finite ŷ (a diverged free run) gives ``inf``.
"""

from __future__ import annotations

import numpy as np


def _pair(y: np.ndarray, yhat: np.ndarray, skip: int) -> tuple[np.ndarray, np.ndarray] | None:
    y = np.asarray(y, dtype=float)
    yhat = np.asarray(yhat, dtype=float)
    if y.shape != yhat.shape or y.ndim != 1:
        raise ValueError(f"y and yhat must be 1-D of equal length, got {y.shape} and {yhat.shape}")
    if skip < 0 or skip >= y.shape[0]:
        raise ValueError(f"skip must be in 0..{y.shape[0] - 1}, got {skip}")
    y, yhat = y[skip:], yhat[skip:]
    if not np.all(np.isfinite(y)):
        raise ValueError("measured output has non-finite values")
    return None if not np.all(np.isfinite(yhat)) else (y, yhat)


def rmse(y: np.ndarray, yhat: np.ndarray, skip: int = 0) -> float:
    """Root mean squared error."""
    p = _pair(y, yhat, skip)
    return float("inf") if p is None else float(np.sqrt(np.mean((p[0] - p[1]) ** 2)))


def nrmse(y: np.ndarray, yhat: np.ndarray, skip: int = 0) -> float:
    """RMSE divided by the standard deviation of y."""
    p = _pair(y, yhat, skip)
    if p is None:
        return float("inf")
    sd = float(np.std(p[0]))
    return float(np.sqrt(np.mean((p[0] - p[1]) ** 2)) / sd) if sd > 0 else float("inf")


def rrse(y: np.ndarray, yhat: np.ndarray, skip: int = 0) -> float:
    """Root relative squared error sqrt(Σ(y-ŷ)²/Σ(y-ȳ)²) (SysIdentPy's RRSE)."""
    p = _pair(y, yhat, skip)
    if p is None:
        return float("inf")
    den = float(np.sum((p[0] - p[0].mean()) ** 2))
    return float(np.sqrt(np.sum((p[0] - p[1]) ** 2) / den)) if den > 0 else float("inf")


def mae(y: np.ndarray, yhat: np.ndarray, skip: int = 0) -> float:
    """Mean absolute error."""
    p = _pair(y, yhat, skip)
    return float("inf") if p is None else float(np.mean(np.abs(p[0] - p[1])))


def fit_percent(y: np.ndarray, yhat: np.ndarray, skip: int = 0) -> float:
    """100·(1 - ||y-ŷ|| / ||y-ȳ||) (the 'fit' of MATLAB's compare); -inf when diverged."""
    r = rrse(y, yhat, skip)
    return float("-inf") if not np.isfinite(r) else 100.0 * (1.0 - r)


METRICS = {"rmse": rmse, "nrmse": nrmse, "rrse": rrse, "fit_percent": fit_percent}


def all_metrics(y: np.ndarray, yhat: np.ndarray, skip: int = 0) -> dict[str, float]:
    """Every metric of :data:`METRICS` (scale-free but RMSE, which is in y's units)."""
    return {name: fn(y, yhat, skip) for name, fn in METRICS.items()}


def physical_metrics(y: np.ndarray, yhat: np.ndarray, skip: int = 0, scale: float = 1.0) -> dict[str, float]:
    """``rmse_physical``, ``mae_physical``: RMSE and MAE of scaled y, ŷ (N,) times the output's ``scale``
    (``physical = scale × scaled``), i.e. in the output's own unit; ``inf`` when diverged."""
    s = float(scale)
    if not (s > 0 and np.isfinite(s)):
        raise ValueError(f"scale must be positive and finite, got {scale!r}")
    return {"rmse_physical": s * rmse(y, yhat, skip), "mae_physical": s * mae(y, yhat, skip)}
