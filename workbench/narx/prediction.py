"""k-step-ahead prediction of any model with output lags, vectorised over all start points
(docs/design.md, "Model validation: k-step-ahead prediction").

ŷ_k(t) is the free run started at s = t − k + 1 from the *measured* outputs before s, read k − 1 steps
later: it uses measured outputs up to t − k and inputs up to t. Samples t < L + k − 1 (L the model's
initial window) have no start that far back; they take the free run from s = L, so k = 1 is the one-step
predictor and k ≥ N − L the free run from y(0..L−1) (Ljung's ``predict(m, data, k)``; Billings 2013,
sec. 5.2).

Instead of N free runs of k steps (a Python loop over start points), the recursion is run over all start
points at once: at step j the array Z_j[s] holds ŷ(s + j) of the run started at s, and the output at lag
i is Z_{j−i} (predicted, i ≤ j) or the measured y(s + j − i) (i > j). That is k vectorised evaluations of
the one-step map on N rows: N·k work in numpy, no loop over samples.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: step(j, lagged) -> ŷ (N − L − j,) at t = L + j .. N − 1, ``lagged[i − 1]`` the outputs at t − i (i = 1..ny)
StepMap = Callable[[int, list[np.ndarray]], np.ndarray]


def check_steps(steps: int | float | None, n: int, max_lag: int) -> int | None:
    """``steps`` as an int in 1..N − L, or None for the free run (None, inf or anything ≥ N − L)."""
    if steps is None:
        return None
    if isinstance(steps, bool) or not isinstance(steps, (int, float, np.integer, np.floating)):
        raise ValueError(f"steps must be a positive integer, inf or None (free run), got {steps!r}")
    if np.isposinf(steps):
        return None
    if not float(steps).is_integer() or steps < 1:
        raise ValueError(f"steps must be a positive integer, inf or None (free run), got {steps!r}")
    return None if int(steps) >= n - max_lag else int(steps)


def k_step_ahead(step: StepMap, y: np.ndarray, max_lag: int, ny: int, k: int, bound: float) -> np.ndarray:
    """ŷ_k (N,) of the module docstring; ``step`` evaluates the one-step map for all active start points
    (times t = L + j .. N − 1 at step j), ``ny`` its number of output lags (≤ L). The first L samples are
    the measured outputs; a prediction beyond ``bound`` or non-finite is NaN (that start diverged)."""
    y = np.asarray(y, dtype=float)
    N, L = y.shape[0], int(max_lag)
    out = y.copy()
    history: list[np.ndarray] = []  # Z_{j-1}, Z_{j-2}, ... (most recent first), each aligned with starts s = L..
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(k):
            M = N - L - j
            lagged = []
            for i in range(1, ny + 1):
                if i <= j:
                    lagged.append(history[i - 1][:M])
                else:
                    lagged.append(y[L + j - i : N - i])
            z = np.asarray(step(j, lagged), dtype=float)
            z = np.where(np.abs(z) <= bound, z, np.nan)
            out[L + j] = z[0]  # t = L + j < L + k - 1: the run from s = L (overwritten for j = k - 1 below)
            history.insert(0, z)
            del history[max(ny, 1) :]
    out[L + k - 1 :] = history[0]
    return out
