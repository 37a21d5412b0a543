"""The numba-compiled free run of a polynomial NARX recursion (docs/design.md, "The compiled free run").

Imported on first use only (:mod:`workbench.narx.freerun` loads it lazily: numba's import costs ~0.5 s and
``import workbench.narx`` must not pay it). Each kernel has one explicit signature, so it is compiled once
(and cached on disk: ``cache=True``) for every model structure: the structure is data, the arrays of
:class:`workbench.narx.freerun.RecursionTables`.

The recursion, for k = lo..hi-1::

    y(k) = Σ_j θ_j X_j(k) · Π_{e < E} H_k[codes[e, j]]

over the n terms j (ordered by their number of output factors, most first: factor e of the first
``pass_len[e]`` terms); ``X_j(k)`` is the input part of term j (row ``k - x_row0`` of ``X``, column
``term_col[j]``), and its output factors are slots of H_k, the output history at sample k computed once
per sample from the output array being written: H_k[0] = 1 (the padding of a term with fewer than E output
factors), H_k[l] = y(k-l), and when ``derived`` H_k[(R+1) + l] = sign(y(k-l) - y(k-l-1)) (sign(0) = 0) and
H_k[2(R+1) + l] = |y(k-l) - y(k-l-1)|, l = 1..R, R = ``reach``; a power p is p factors. The products are
formed a factor at a time over the terms that have it (passes without branches) and summed in four
interleaved partial sums (terms j ≡ 0, 1, 2, 3 mod 4), added pairwise.
"""

from __future__ import annotations

import numpy as np
from numba import boolean, float64, int64, types

from workbench.core.jit import cached_njit

#: read-only arguments are typed as such (a writeable array converts to them; a read-only one, e.g. a
#: model's θ or a record's output, would not convert to a writeable type)
_MATRIX = types.Array(float64, 2, "C", readonly=True)
_VECTOR = types.Array(float64, 1, "C", readonly=True)
_INTS = types.Array(int64, 1, "C", readonly=True)
_TABLES = (_INTS, types.Array(int64, 2, "C", readonly=True), _INTS)  # term_col, codes, pass_len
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


@cached_njit(_RECURSION, nogil=True)
def recursion(X, x_row0, coef, term_col, codes, pass_len, reach, derived, y, lo, hi, bound):
    """Write y[lo:hi] by the recursion; returns the first k whose value is non-finite or has |y(k)| > ``bound``
    (y[k] is then left as it was), else -1. ``coef`` (n,): θ."""
    n = coef.shape[0]
    width = reach + 1
    H = np.zeros(3 * width)
    H[0] = 1.0
    P = np.zeros(n + 3)  # the terms' products, padded to a multiple of 4 with zeros
    for k in range(lo, hi):
        for lag in range(1, width):
            H[lag] = y[k - lag]
        if derived:
            for lag in range(1, reach):
                d = H[lag] - H[lag + 1]
                H[width + lag] = 1.0 if d > 0.0 else (-1.0 if d < 0.0 else 0.0)
                H[2 * width + lag] = abs(d)
        row = k - x_row0
        for j in range(n):
            P[j] = coef[j] * X[row, term_col[j]]
        for e in range(codes.shape[0]):
            for j in range(pass_len[e]):
                P[j] *= H[codes[e, j]]
        v0 = 0.0
        v1 = 0.0
        v2 = 0.0
        v3 = 0.0
        for j in range(0, n, 4):
            v0 += P[j]
            v1 += P[j + 1]
            v2 += P[j + 2]
            v3 += P[j + 3]
        v = (v0 + v1) + (v2 + v3)
        if not abs(v) <= bound:
            return k
        y[k] = v
    return -1


_SEGMENTS = int64(_MATRIX, _VECTOR, *_TABLES, int64, boolean, float64[::1], _INTS, _INTS, _INTS, float64)


@cached_njit(_SEGMENTS, nogil=True)
def segment_recursions(X, coef, term_col, codes, pass_len, reach, derived, y, x_row0, lo, hi, bound):
    """:func:`recursion` over several segments of one output array ``y``, one after another: segment s writes
    ``y[lo[s]:hi[s]]`` (its history, the samples before ``lo[s]``, already in ``y``) reading row
    ``k - x_row0[s]`` of ``X`` at sample k. Returns the first segment whose run diverged (non-finite or beyond
    ``bound``; the later ones are not run), else -1. The same arithmetic as one :func:`recursion` per segment."""
    for s in range(lo.shape[0]):
        at = recursion(X, x_row0[s], coef, term_col, codes, pass_len, reach, derived, y, lo[s], hi[s], bound)
        if at >= 0:
            return s
    return -1


@cached_njit(_RECURSION_ERROR, nogil=True)
def recursion_error(
    X, x_row0, coef, term_col, codes, pass_len, reach, derived, y, target, lo, start, chunk, bound, limit
):
    """The recursion over y[lo:] in chunks of ``chunk`` samples (from ``lo``), with the sum of squared errors
    Σ_{k >= start} (y(k) - target(k))² checked against ``limit`` after each chunk that holds residuals.

    Returns (status, sse): status -1 and the exact sse when the run reached the end; -2 and the partial
    sse (> ``limit``) when stopped after a chunk; k >= 0 and inf when the run diverged at sample k."""
    n = y.shape[0]
    sse = 0.0
    for c_lo in range(lo, n, chunk):
        c_hi = min(n, c_lo + chunk)
        at = recursion(X, x_row0, coef, term_col, codes, pass_len, reach, derived, y, c_lo, c_hi, bound)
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


#: Φ in any layout (built column by column, Fortran order; an (R, 1) one is C-contiguous too, and typed so)
_BANDED = types.void(_MATRIX, types.Array(float64, 2, "A", readonly=True), float64[:, ::1])
#: rows of Φ copied to a row-major buffer at a time (its columns are read contiguously, the buffer stays in L1)
_BLOCK = 64


@cached_njit(_BANDED, nogil=True)
def sensitivity_solve(a, Phi, S):
    """Solve (I - A) S = Φ: the sensitivity recursion s_j(k) = Φ_j(k) + Σ_{l=1..n_y} a_l(k) s_j(k-l),
    s_j = 0 before row 0, with ``a`` (n_y + 1, R) (row 0 unused), ``Phi`` (R, n) and the result written to
    ``S`` (R, n, C-contiguous). The terms are added from l = n_y down to 1 (the order of a column-oriented
    banded solve), a row of every parameter at once (vectorised); Φ is read in blocks of rows."""
    ny = a.shape[0] - 1
    R, n = Phi.shape
    buf = np.empty((_BLOCK, n))
    for b0 in range(0, R, _BLOCK):
        b1 = min(R, b0 + _BLOCK)
        for j in range(n):
            for k in range(b0, b1):
                buf[k - b0, j] = Phi[k, j]
        for k in range(b0, b1):
            row = S[k]
            src = buf[k - b0]
            for j in range(n):
                row[j] = src[j]
            for lag in range(min(ny, k), 0, -1):
                c = a[lag, k]
                prev = S[k - lag]
                for j in range(n):
                    row[j] += c * prev[j]


_SUBSET_SOLVE = boolean(_MATRIX, _INTS, _VECTOR, float64, float64[::1])


@cached_njit(_SUBSET_SOLVE, nogil=True)
def subset_cholesky_solve(G, idx, b, min_pivot, z):
    """Solve G[idx, idx] z = b[idx] by Cholesky (G symmetric, the lower triangle read): False, z unset, when a
    pivot (the squared diagonal of the factor) is not above ``min_pivot`` (not positive definite, or nearly
    singular), else True with the solution in ``z`` (len(idx),)."""
    n = idx.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        s = G[idx[j], idx[j]]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > min_pivot:
            return False
        d = np.sqrt(s)
        L[j, j] = d
        for i in range(j + 1, n):
            t = G[idx[i], idx[j]]
            for k in range(j):
                t -= L[i, k] * L[j, k]
            L[i, j] = t / d
    for i in range(n):  # L w = b
        t = b[idx[i]]
        for k in range(i):
            t -= L[i, k] * z[k]
        z[i] = t / L[i, i]
    for i in range(n - 1, -1, -1):  # L' z = w
        t = z[i]
        for k in range(i + 1, n):
            t -= L[k, i] * z[k]
        z[i] = t / L[i, i]
    return True
