"""Information criteria for model-size selection (Akaike 1974; Hurvich & Tsai 1989;
Schwarz 1978; Akaike's FPE; Hannan & Quinn's LILC), as functions of the residual
variance of each nested model.

All take ``sigma2`` (n,) = residual variance of the models with 1..n terms and
the number of samples ``N``; sizes are ``1..n``.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np


def _base(sigma2: np.ndarray, n_samples: int) -> tuple[np.ndarray, np.ndarray]:
    sigma2 = np.asarray(sigma2, dtype=float)
    sizes = np.arange(1, sigma2.shape[0] + 1, dtype=float)
    tiny = np.finfo(float).tiny
    return n_samples * np.log(np.maximum(sigma2, tiny)), sizes


def aic(sigma2: np.ndarray, n_samples: int) -> np.ndarray:
    """AIC(n) = N ln σ²(n) + 2n."""
    base, n = _base(sigma2, n_samples)
    return base + 2.0 * n


def aicc(sigma2: np.ndarray, n_samples: int) -> np.ndarray:
    """AICc(n) = AIC(n) + 2n(n+1)/(N-n-1) (inf where N-n-1 <= 0)."""
    base, n = _base(sigma2, n_samples)
    denom = n_samples - n - 1.0
    with np.errstate(divide="ignore"):
        corr = np.where(denom > 0, 2.0 * n * (n + 1.0) / np.where(denom > 0, denom, 1.0), np.inf)
    return base + 2.0 * n + corr


def bic(sigma2: np.ndarray, n_samples: int) -> np.ndarray:
    """BIC(n) = N ln σ²(n) + n ln N."""
    base, n = _base(sigma2, n_samples)
    return base + n * np.log(n_samples)


def fpe(sigma2: np.ndarray, n_samples: int) -> np.ndarray:
    """FPE(n) = N ln σ²(n) + N ln((N+n)/(N-n)) (inf where n >= N)."""
    base, n = _base(sigma2, n_samples)
    with np.errstate(divide="ignore", invalid="ignore"):
        pen = np.where(n < n_samples, n_samples * np.log((n_samples + n) / (n_samples - n)), np.inf)
    return base + pen


def lilc(sigma2: np.ndarray, n_samples: int) -> np.ndarray:
    """LILC(n) = N ln σ²(n) + 2n ln ln N."""
    base, n = _base(sigma2, n_samples)
    return base + 2.0 * n * np.log(np.log(n_samples))


CRITERIA: dict[str, Callable[[np.ndarray, int], np.ndarray]] = {
    "aic": aic,
    "aicc": aicc,
    "bic": bic,
    "fpe": fpe,
    "lilc": lilc,
}
RULES = ("min", "first_rise")


def choose_size(values: np.ndarray, rule: str = "min") -> int:
    """Model size (1-based) chosen from criterion ``values`` (n,).

    ``"min"``: global minimum; ``"first_rise"``: the last size before the
    criterion first increases.
    """
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        raise ValueError("no criterion values to choose from")
    if rule == "min":
        return int(np.argmin(values)) + 1
    if rule == "first_rise":
        rises = np.flatnonzero(np.diff(values) > 0)
        return int(rises[0]) + 1 if rises.size else int(values.size)
    raise ValueError(f"unknown selection rule {rule!r}; allowed: {list(RULES)}")


def criterion(name: str) -> Callable[[np.ndarray, int], np.ndarray]:
    """The information-criterion function ``name`` (case-insensitive; ValueError listing the allowed ones)."""
    try:
        return CRITERIA[name.lower()]
    except (KeyError, AttributeError):
        raise ValueError(f"unknown information criterion {name!r}; allowed: {sorted(CRITERIA)}") from None
