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

from collections.abc import Callable, Sequence

import numpy as np

#: step(j, lagged) -> ŷ (N − L − j,) at t = L + j .. N − 1, ``lagged[i − 1]`` the outputs at t − i (i = 1..ny)
StepMap = Callable[[int, list[np.ndarray]], np.ndarray]


def check_steps(steps: int | float | None, n: int, max_lag: int) -> int | None:
    """``steps`` as an int in 1..N − L, or None for the free run (None, inf or anything ≥ N − L)."""
    if steps is None:
        return None
    if isinstance(steps, bool) or not isinstance(steps, (int, float, np.integer, np.floating)):
        raise ValueError(f"steps must be a positive integer, inf or None (free run), got {steps!r}")
    if isinstance(steps, (float, np.floating)) and np.isposinf(steps):
        return None
    if not float(steps).is_integer() or steps < 1:
        raise ValueError(f"steps must be a positive integer, inf or None (free run), got {steps!r}")
    return None if int(steps) >= n - max_lag else int(steps)


def k_step_ahead(step: StepMap, y: np.ndarray, max_lag: int, ny: int, k: int, bound: float) -> np.ndarray:
    """ŷ_k (N,) of the module docstring; ``step`` evaluates the one-step map for all active start points
    (times t = L + j .. N − 1 at step j), ``ny`` its number of output lags (≤ L). The first L samples are
    the measured outputs; a prediction beyond ``bound`` or non-finite is NaN (that start diverged)."""
    return k_step_ahead_horizons(step, y, max_lag, ny, (k,), bound)[k]


def k_step_ahead_horizons(
    step: StepMap, y: np.ndarray, max_lag: int, ny: int, horizons: Sequence[int], bound: float
) -> dict[int, np.ndarray]:
    """{k: ŷ_k (N,)} for every k in ``horizons`` (positive ints) from **one** recursion of max(k) steps:
    ŷ_k(t) for t ≥ L + k − 1 is Z_{k−1} (the runs read k − 1 steps after their start), and the samples
    L .. L + k − 2 are the run from s = L, i.e. Z_0[0], Z_1[0], ... -- the same head for every k. The
    horizons 1, 2, 3, 5, ..., 100 cost 100 evaluations of the one-step map instead of 191 run one by one.
    Arguments and NaN convention as :func:`k_step_ahead`."""
    given = list(horizons)
    integral = all(
        not isinstance(k, (bool, np.bool_))
        and isinstance(k, (int, float, np.integer, np.floating))
        and float(k).is_integer()
        for k in given
    )
    ks = sorted({int(k) for k in given}) if integral else []
    if not ks or ks[0] < 1:  # 1.5 would be read as horizon 1, "3" as 3: refused, not guessed
        raise ValueError(f"horizons must be positive integers, got {given!r}")
    y = np.asarray(y, dtype=float)
    N, L = y.shape[0], int(max_lag)
    if ks[-1] > N - L:
        raise ValueError(f"horizon {ks[-1]} exceeds the {N - L} predictable samples (N = {N}, max_lag = {L})")
    head = np.empty(ks[-1])  # head[j] = Z_j[0]: the run from s = L
    history: list[np.ndarray] = []  # Z_{j-1}, Z_{j-2}, ... (most recent first), each aligned with starts s = L..
    out: dict[int, np.ndarray] = {}
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(ks[-1]):
            M = N - L - j
            lagged = [history[i - 1][:M] if i <= j else y[L + j - i : N - i] for i in range(1, ny + 1)]
            z = np.asarray(step(j, lagged), dtype=float)
            z = np.where(np.abs(z) <= bound, z, np.nan)
            head[j] = z[0]
            if j + 1 in ks:
                yk = y.copy()
                yk[L : L + j] = head[:j]
                yk[L + j :] = z
                out[j + 1] = yk
            history.insert(0, z)
            del history[max(ny, 1) :]
    return out
