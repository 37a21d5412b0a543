"""The numba-compiled free run of a polynomial NARX recursion (docs/design.md, "The compiled free run").

Imported on first use only (:mod:`workbench.narx.freerun` loads it lazily: numba's import costs ~0.5 s and
``import workbench.narx`` must not pay it). Each kernel has one explicit signature, so it is compiled once
(and cached on disk: ``cache=True``) for every model structure: the structure is data, the arrays of
:class:`workbench.narx.freerun.RecursionTables`.

The recursion, for k = lo..hi-1::

    y(k) = Σ_m c_m(k) · Π_{e in m} H_k[code_e],   c_m(k) = Σ_{j in m} θ_j X_j(k)

over the monomials m of the lagged output (monomial ``m``: terms ``group_start[m]..group_start[m+1]-1``
and factors ``entry_start[m]..entry_start[m+1]-1``, a power p written as p factors); ``X_j(k)`` is the input
part of term j, row ``k - x_row0`` of ``X``, column ``term_col[j]``. H_k holds the output history at sample
k, computed once per sample from the output array being written: H_k[l] = y(k-l), and when ``derived``
H_k[(R+1) + l] = sign(y(k-l) - y(k-l-1)) (sign(0) = 0) and H_k[2(R+1) + l] = |y(k-l) - y(k-l-1)|,
l = 1..R, R = ``reach`` (a derived factor at lag l reads y(k-l-1): l <= R - 1).
"""

from __future__ import annotations

import numpy as np
from numba import boolean, float64, int64, njit, types

#: read-only arguments are typed as such (a writeable array converts to them; a read-only one, e.g. a
#: model's θ or a record's output, would not convert to a writeable type)
_MATRIX = types.Array(float64, 2, "C", readonly=True)
_VECTOR = types.Array(float64, 1, "C", readonly=True)
_TABLES = (types.Array(int64, 1, "C", readonly=True),) * 4  # term_col, group_start, entry_start, entry_code
_RECURSION = int64(_MATRIX, int64, _VECTOR, *_TABLES, int64, boolean, float64[::1], int64, int64, float64)
_RECURSION_ERROR = types.Tuple((int64, float64))(
    _MATRIX,
    int64,
    _VECTOR,
    *_TABLES,
    int64,
    boolean,
    float64[::1],
    _VECTOR,
    int64,
    int64,
    int64,
    float64,
    float64,
)


@njit(_RECURSION, cache=True, nogil=True)
def recursion(X, x_row0, coef, term_col, group_start, entry_start, entry_code, reach, derived, y, lo, hi, bound):
    """Write y[lo:hi] by the recursion; returns the first k whose value is non-finite or has |y(k)| > ``bound``
    (y[k] is then left as it was), else -1. ``coef`` (n,): θ in the tables' term order."""
    n_groups = group_start.shape[0] - 1
    width = reach + 1
    H = np.zeros(3 * width)
    for k in range(lo, hi):
        for lag in range(1, width):
            H[lag] = y[k - lag]
        if derived:
            for lag in range(1, reach):
                d = H[lag] - H[lag + 1]
                H[width + lag] = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
                H[2 * width + lag] = abs(d)
        row = k - x_row0
        v = 0.0
        for m in range(n_groups):
            c = 0.0
            for j in range(group_start[m], group_start[m + 1]):
                c += coef[j] * X[row, term_col[j]]
            for e in range(entry_start[m], entry_start[m + 1]):
                c *= H[entry_code[e]]
            v += c
        if not abs(v) <= bound:
            return k
        y[k] = v
    return -1


@njit(_RECURSION_ERROR, cache=True, nogil=True)
def recursion_error(
    X,
    x_row0,
    coef,
    term_col,
    group_start,
    entry_start,
    entry_code,
    reach,
    derived,
    y,
    target,
    lo,
    start,
    chunk,
    bound,
    limit,
):
    """The recursion over y[lo:] in chunks of ``chunk`` samples (from ``lo``), with the sum of squared errors
    Σ_{k >= start} (y(k) - target(k))² checked against ``limit`` after each chunk that holds residuals.

    Returns (status, sse): status -1 and the exact sse when the run reached the end; -2 and the partial
    sse (> ``limit``) when stopped after a chunk; k >= 0 and inf when the run diverged at sample k."""
    n = y.shape[0]
    sse = 0.0
    for c_lo in range(lo, n, chunk):
        c_hi = min(n, c_lo + chunk)
        at = recursion(
            X, x_row0, coef, term_col, group_start, entry_start, entry_code, reach, derived, y, c_lo, c_hi, bound
        )
        if at >= 0:
            return at, np.inf
        a = max(c_lo, start)
        if a < c_hi:
            for k in range(a, c_hi):
                d = y[k] - target[k]
                sse += d * d
            if sse > limit:
                return -2, sse
    return -1, sse


#: Φ in any layout (built by columns, Fortran order; an (R, 1) one is C-contiguous too, and typed so)
_BANDED = types.void(_MATRIX, types.Array(float64, 2, "A", readonly=True), float64[:, ::1])


@njit(_BANDED, cache=True, nogil=True)
def sensitivity_solve(a, Phi, S):
    """Solve (I - A) S = Φ: the sensitivity recursion s_j(k) = Φ_j(k) + Σ_{l=1..n_y} a_l(k) s_j(k-l),
    s_j = 0 before row 0, with ``a`` (n_y + 1, R) (row 0 unused), ``Phi`` (R, n) and the result written to
    ``S`` (R, n). The terms are added from l = n_y down to 1 (the order of a column-oriented banded solve),
    every parameter j at once (independent: vectorised)."""
    ny = a.shape[0] - 1
    R, n = Phi.shape
    for k in range(R):
        for j in range(n):
            S[k, j] = Phi[k, j]
        for lag in range(min(ny, k), 0, -1):
            c = a[lag, k]
            for j in range(n):
                S[k, j] += c * S[k - lag, j]
