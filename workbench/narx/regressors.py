"""Regressor matrices: evaluate terms on data, vectorised over samples.

Rows run over k = max_lag .. N-1 (the first ``max_lag`` samples only serve as
initial conditions); every matrix built for one model uses the same ``start``
so rows line up.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.core.lazy import lazy
from workbench.narx.output_functions import with_derived
from workbench.narx.terms import Term

scipy_blas = lazy("scipy.linalg.blas")


def check_signals(signals: Mapping[str, np.ndarray]) -> int:
    """Validate equal-length, finite 1-D signals; returns N or raises ValueError."""
    n = None
    for name, values in signals.items():
        arr = np.asarray(values)
        if arr.ndim != 1:
            raise ValueError(f"signal {name!r} must be 1-D, got shape {arr.shape}")
        if not np.issubdtype(arr.dtype, np.number):
            raise ValueError(f"signal {name!r} is not numeric (dtype {arr.dtype})")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"signal {name!r} has a non-finite value ({arr[bad[0]]}) at row {bad[0]}")
        if n is None:
            n = arr.shape[0]
        elif arr.shape[0] != n:
            raise ValueError(f"signal {name!r} has {arr.shape[0]} samples, expected {n} (mismatched lengths)")
    if n is None:
        raise ValueError("no signals given")
    return n


def regressor_matrix(
    terms: Sequence[Term], signals: Mapping[str, np.ndarray], start: int | None = None, validate: bool = True
) -> np.ndarray:
    """Evaluate ``terms`` on ``signals``: returns P, shape (N - start, len(terms)).

    ``start`` defaults to the largest lag of the terms. Lagged columns and
    powers are computed once and shared between terms. A factor of the increments of a given
    signal (``sign_dy``, ``abs_dy``; :mod:`workbench.narx.output_functions`) is computed from it when
    ``signals`` lacks it (for one-step prediction: from the measured output).
    """
    n, start = _rows(terms, signals, start, validate)
    signals = with_derived(signals, {f.signal for t in terms for f in t.factors})
    arrays = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
    cache: dict[tuple[str, int, int], np.ndarray] = {}

    def factor_column(signal: str, lag: int, power: int) -> np.ndarray:
        key = (signal, lag, power)
        col = cache.get(key)
        if col is None:
            if power == 1:
                col = arrays[signal][start - lag : n - lag]
            else:
                col = factor_column(signal, lag, 1) ** power
            cache[key] = col
        return col

    P = np.empty((n - start, len(terms)), order="F")
    prefix: dict[tuple, np.ndarray] = {}
    for j, t in enumerate(terms):
        if t.is_constant:
            P[:, j] = 1.0
            continue
        fs = t.factors
        key = tuple((f.signal, f.lag, f.power) for f in fs[:-1])
        head = prefix.get(key) if key else None
        if key and head is None:
            head = factor_column(*key[0])
            for k2 in range(1, len(key)):
                sub = key[: k2 + 1]
                nxt = prefix.get(sub)
                if nxt is None:
                    nxt = head * factor_column(*key[k2])
                    prefix[sub] = nxt
                head = nxt
            prefix[key] = head
        last = factor_column(fs[-1].signal, fs[-1].lag, fs[-1].power)
        if head is None:
            P[:, j] = last
        else:
            np.multiply(head, last, out=P[:, j])
    return P


def _rows(
    terms: Sequence[Term], signals: Mapping[str, np.ndarray], start: int | None, validate: bool
) -> tuple[int, int]:
    """(samples N, first row ``start``) of :func:`regressor_matrix`, with its checks: ``start`` at least the
    largest lag, at least one row, every signal a term uses present."""
    if validate:
        n = check_signals(signals)
    else:
        n = len(next(iter(signals.values())))
    max_lag = max((t.max_lag for t in terms), default=0)
    start = max_lag if start is None else start
    if start < max_lag:
        raise ValueError(f"start={start} is smaller than the largest lag {max_lag}")
    if n - start <= 0:
        raise ValueError(f"too few samples: {n} samples for lags up to {start}")
    derivable = with_derived({k: np.zeros(0) for k in signals}, {f.signal for t in terms for f in t.factors})
    for t in terms:
        for f in t.factors:
            if f.signal not in derivable:  # sign_dy/abs_dy are derived from y when absent
                raise ValueError(f"term {str(t)!r} uses unknown signal {f.signal!r}; known: {sorted(signals)}")
    return n, start


@dataclass(frozen=True)
class DedupeReport:
    """Terms removed because their columns equal an earlier term's on the data."""

    kept: tuple[int, ...]
    removed: tuple[tuple[Term, Term], ...]  # (removed term, identical kept term)


def dedupe(terms: Sequence[Term], P: np.ndarray, columns: Sequence[int] | np.ndarray | None = None) -> DedupeReport:
    """Find terms whose columns are identical to an earlier one (e.g. sign(v)^2 = 1).

    ``P`` is (rows, n) and ``columns`` (len(terms),) the indices of the terms' columns
    (default all n). The first occurrence is kept; ``kept`` indexes ``terms``. Comparison
    is exact (elementwise equality), which is what a multi-valued signal produces.

    Candidate groups come from one random projection h = Pᵀz (identical columns give h
    equal to rounding, within a bound of the dot product's rounding error); only columns
    inside one group are compared exactly, so no column is copied or hashed.
    """
    cols = np.arange(P.shape[1]) if columns is None else np.asarray(columns, dtype=int).reshape(-1)
    if cols.shape[0] != len(terms):
        raise ValueError(f"P has {cols.shape[0]} columns for {len(terms)} terms")
    M, N = cols.shape[0], P.shape[0]
    if M == 0:
        return DedupeReport((), ())
    z = np.random.default_rng(0x5EED).standard_normal(N)
    if P.flags.f_contiguous:  # SciPy's BLAS, like FROLS (see the note there)
        h = scipy_blas.dgemv(1.0, P, z, trans=1)[cols]
    elif P.flags.c_contiguous:
        h = scipy_blas.dgemv(1.0, P.T, z, trans=0)[cols]
    else:
        h = (P.T @ z)[cols]
    # |fl(Pⱼᵀz) - Pⱼᵀz| <= N·eps·Σ|P_ij z_i| <= N·eps·‖Pⱼ‖·‖z‖ (Higham 2002, eq. 3.5)
    norms = np.sqrt(np.einsum("ij,ij->j", P, P))[cols]
    tol = 4.0 * max(N, 1) * np.finfo(float).eps * norms * float(np.linalg.norm(z))
    order = np.argsort(h, kind="stable")
    hs, ts = h[order], tol[order]
    # break the sorted projections into chains of values within each other's tolerance
    split = np.flatnonzero(~(np.diff(hs) <= ts[1:] + ts[:-1])) + 1
    duplicate_of = np.full(M, -1)
    for group in np.split(order, split):
        if group.size < 2:
            continue
        reps: list[int] = []
        for j in np.sort(group):
            col = P[:, cols[j]]
            for first in reps:
                if np.array_equal(P[:, cols[first]], col):
                    duplicate_of[j] = first
                    break
            else:
                reps.append(int(j))
    kept = tuple(int(j) for j in np.flatnonzero(duplicate_of < 0))
    removed = tuple((terms[j], terms[duplicate_of[j]]) for j in np.flatnonzero(duplicate_of >= 0))
    return DedupeReport(kept, removed)
