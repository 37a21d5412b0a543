"""Deterministic k-means (k-means++ seeding, Lloyd iterations) for the RBF centres."""
from __future__ import annotations

import numpy as np


def kmeans(X: np.ndarray, k: int, *, seed: int = 0, n_iter: int = 100) -> np.ndarray:
    """Deterministic k-means++ seeding then Lloyd iterations; ``X`` (n, D) -> centres (k, D).

    An empty cluster is re-seeded at the point farthest from its centre.
    Same ``seed`` and data give bit-identical centres.
    """
    X = np.asarray(X, dtype=float)
    n = X.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"n_centers={k} must be between 1 and the number of training regressors ({n})")
    rng = np.random.default_rng(seed)
    C = np.empty((k, X.shape[1]))
    C[0] = X[rng.integers(n)]
    d2 = np.sum((X - C[0]) ** 2, axis=1)
    for i in range(1, k):
        tot = d2.sum()
        j = int(rng.choice(n, p=d2 / tot)) if tot > 0 else int(rng.integers(n))
        C[i] = X[j]
        d2 = np.minimum(d2, np.sum((X - C[i]) ** 2, axis=1))
    for _ in range(n_iter):
        D2 = np.sum((X[:, None, :] - C[None, :, :]) ** 2, axis=2)
        lab = np.argmin(D2, axis=1)
        newC = C.copy()
        for i in range(k):
            m = lab == i
            if m.any():
                newC[i] = X[m].mean(axis=0)
            else:
                newC[i] = X[int(np.argmax(D2[np.arange(n), lab]))]
        if np.array_equal(newC, C):
            break
        C = newC
    return C


