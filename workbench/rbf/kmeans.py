"""Deterministic k-means (k-means++ seeding, Lloyd iterations) for the RBF centres."""

from __future__ import annotations

import numpy as np

#: default cap on the rows k-means runs on (a seeded random subsample beyond it)
MAX_POINTS = 10_000


def sq_distances(X: np.ndarray, C: np.ndarray) -> np.ndarray:
    """Squared Euclidean distances ``X`` (n, D) to ``C`` (k, D) -> (n, k), by the GEMM form
    ‖x‖² − 2 x·c + ‖c‖² (clipped at 0), O(n k) memory instead of the (n, k, D) broadcast."""
    d2 = np.einsum("ij,ij->i", X, X)[:, None] - 2.0 * (X @ C.T) + np.einsum("ij,ij->i", C, C)[None, :]
    return np.maximum(d2, 0.0, out=d2)


def kmeans(
    X: np.ndarray, k: int, *, seed: int = 0, n_iter: int = 100, max_points: int | None = MAX_POINTS
) -> np.ndarray:
    """Deterministic k-means++ seeding then Lloyd iterations; ``X`` (n, D) -> centres (k, D).

    With more than ``max_points`` rows (None: no cap) the centres are fitted on a seeded random subsample
    of that size (k-means cost is O(n k D) per iteration; the centres only initialise the network).
    An empty cluster is re-seeded at the point farthest from its centre. Stops when no label changes.
    Same ``seed`` and data give bit-identical centres.
    """
    X = np.asarray(X, dtype=float)
    n = X.shape[0]
    if not 1 <= k <= n:
        raise ValueError(f"n_centers={k} must be between 1 and the number of training regressors ({n})")
    if max_points is not None and max_points < k:
        raise ValueError(f"max_points={max_points} must be at least n_centers={k}")
    rng = np.random.default_rng(seed)
    if max_points is not None and n > max_points:
        X = X[np.sort(rng.choice(n, size=max_points, replace=False))]
        n = max_points
    C = np.empty((k, X.shape[1]))
    C[0] = X[rng.integers(n)]
    d2 = np.sum((X - C[0]) ** 2, axis=1)
    for i in range(1, k):
        tot = d2.sum()
        j = int(rng.choice(n, p=d2 / tot)) if tot > 0 else int(rng.integers(n))
        C[i] = X[j]
        d2 = np.minimum(d2, np.sum((X - C[i]) ** 2, axis=1))
    lab = np.full(n, -1)
    for _ in range(n_iter):
        # argmin_c ‖x − c‖² = argmin_c (‖c‖² − 2 x·c): ‖x‖² does not change the label
        score = X @ (-2.0 * C.T)
        score += np.einsum("ij,ij->i", C, C)[None, :]
        new_lab = np.argmin(score, axis=1)
        if np.array_equal(new_lab, lab):
            break
        lab = new_lab
        counts = np.bincount(lab, minlength=k)
        sums = np.column_stack([np.bincount(lab, weights=X[:, d], minlength=k) for d in range(X.shape[1])])
        full = counts > 0
        C = C.copy()
        C[full] = sums[full] / counts[full, None]
        if not full.all():
            far = int(np.argmax(sq_distances(X, C)[np.arange(n), lab]))
            C[~full] = X[far]
    return C
