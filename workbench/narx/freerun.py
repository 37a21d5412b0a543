"""The compiled free run of a polynomial NARX recursion: the model structure as arrays, one compiled kernel.

docs/design.md, "The compiled free run". A structure is its terms' output keys (:mod:`workbench.narx.
output_functions`: y(k-l)^p, sign(Δy(k-l))^p, |Δy(k-l)|^p) and the columns of their input parts in a matrix
X; :class:`RecursionTables` encodes it as integer arrays and the kernels of :mod:`workbench.narx._compiled`
(numba, compiled once for every structure, imported on first use) run y(k) = Σ_j θ_j X_j(k) · m_j(y(k-1), …)
over it, sign(Δy) and |Δy| computed from the run's own past outputs. Divergence: the first sample that is
non-finite or beyond the bound, as every free run of the package reports it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import numpy as np

from workbench.core.lazy import lazy

compiled = lazy("workbench.narx._compiled")

#: entry kind -> its block of the kernel's per-sample history H (0: y(k-l), 1: sign(Δy(k-l)), 2: |Δy(k-l)|)
KIND_BLOCK = {"sign": 1, "abs": 2}


@dataclass(frozen=True)
class RecursionTables:
    """A polynomial recursion's structure as the compiled kernel reads it (n terms, at most E output factors).

    ``order`` (n,): the terms in table order, most output factors first (indices into the caller's terms;
    θ is passed as ``theta[order]``); ``term_col`` (n,): each table term's column of X, its input part (a column of ones for a term without input
    factors); ``codes`` (E, n): each term's output factors as slots of the kernel's per-sample history,
    block·(reach + 1) + lag (a power p as p factors; slot 0, the constant 1, pads a term with fewer);
    ``pass_len`` (E,): how many terms have a factor e (the kernel's pass e covers only them); ``reach``: how far back the recursion reads the output (a factor of sign(Δy) or |Δy| at lag l reads
    y(k-l-1)); ``derived``: some factor is one of those; ``n_columns``: 1 + the largest column read.
    """

    order: np.ndarray
    term_col: np.ndarray
    codes: np.ndarray
    pass_len: np.ndarray
    reach: int
    derived: bool
    n_columns: int

    @property
    def arguments(self) -> tuple:
        """The structure in the kernels' argument order."""
        return (self.term_col, self.codes, self.pass_len, self.reach, self.derived)


def recursion_tables(keys: Sequence[tuple], columns: Sequence[int]) -> RecursionTables:
    """The tables of n terms with output keys ``keys`` (n,) (entries (lag, power) or (lag, power, kind)) and
    input parts in columns ``columns`` (n,) of X."""
    columns = [int(c) for c in columns]
    if len(keys) != len(columns):
        raise ValueError(f"{len(keys)} output keys but {len(columns)} columns")
    if any(c < 0 for c in columns):
        raise ValueError("every term needs a column of X (ones for a term without input factors)")
    reach = max([0] + [e[0] + (len(e) == 3) for key in keys for e in key])
    slots = [
        [(0 if len(e) == 2 else KIND_BLOCK[e[2]]) * (reach + 1) + int(e[0]) for e in key for _ in range(int(e[1]))]
        for key in keys
    ]
    order = sorted(range(len(keys)), key=lambda j: -len(slots[j]))  # stable: ties keep the caller's order
    E = max([1] + [len(c) for c in slots])
    codes = np.zeros((E, len(keys)), dtype=np.int64)
    for j, i in enumerate(order):
        codes[: len(slots[i]), j] = slots[i]
    pass_len = np.array([sum(len(c) > e for c in slots) for e in range(E)], dtype=np.int64)
    derived = any(len(e) == 3 for key in keys for e in key)
    cols = np.array([columns[i] for i in order], dtype=np.int64)
    return RecursionTables(
        np.array(order, dtype=np.int64), cols, codes, pass_len, int(reach), derived, 1 + max([-1] + columns)
    )


def run_recursion(
    tables: RecursionTables,
    X: np.ndarray,
    x_row0: int,
    theta: np.ndarray,
    y: np.ndarray,
    lo: int,
    hi: int,
    bound: float,
) -> int:
    """Write ``y[lo:hi]`` (float64 (N,), y[:lo] the history) by the recursion with parameters ``theta`` (n,)
    and input parts ``X`` (C-contiguous float64, row ``k - x_row0`` at sample k); returns the first sample
    that is non-finite or has |y| > ``bound`` (not written), else -1. ``lo`` >= ``tables.reach``."""
    _check(tables, X, x_row0, y, lo, hi)
    coef = _coefficients(tables, theta)
    return int(compiled.recursion(X, int(x_row0), coef, *tables.arguments, y, int(lo), int(hi), float(bound)))


def run_segment_recursions(
    tables: RecursionTables,
    X: np.ndarray,
    theta: np.ndarray,
    y: np.ndarray,
    x_row0: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    bound: float,
) -> int:
    """:func:`run_recursion` of several segments of one output array in one compiled call (multiple shooting:
    the segments' free runs end to end, without a Python call per segment).

    Parameters
    ----------
    tables : RecursionTables
        The structure (:func:`recursion_tables`).
    X : numpy.ndarray
        Input parts (rows, columns), C-contiguous float64; segment s reads row ``k - x_row0[s]`` at sample k.
    theta : numpy.ndarray
        Parameters (n,).
    y : numpy.ndarray
        Output (N,), contiguous float64, written in place: segment s writes ``y[lo[s]:hi[s]]`` from the samples
        before ``lo[s]`` (its initial conditions, set by the caller).
    x_row0, lo, hi : numpy.ndarray
        Per segment (S,) int64: the sample of X's row 0, the first and one past the last sample written.
    bound : float
        A sample non-finite or beyond it in magnitude stops the runs (output units).

    Returns
    -------
    int
        The first segment whose run diverged (the later ones are not run), else -1; the values written are
        those of one :func:`run_recursion` per segment, bit for bit.
    """
    x_row0, lo, hi = (np.ascontiguousarray(v, dtype=np.int64) for v in (x_row0, lo, hi))
    if not x_row0.shape == lo.shape == hi.shape or lo.ndim != 1:
        raise ValueError(f"x_row0, lo and hi must be vectors of one length, got {x_row0.shape}, {lo.shape}, {hi.shape}")
    if lo.size:
        _check(tables, X, int(x_row0[0]), y, int(lo[0]), int(hi[0]))  # layouts, and the first segment
        rows_ok = (lo - x_row0 >= 0) & (hi - x_row0 <= X.shape[0]) if tables.n_columns else True
        if not np.all((tables.reach <= lo) & (lo <= hi) & (hi <= y.shape[0]) & rows_ok):
            raise ValueError("a segment reads outputs before the record or rows outside the input parts")
    coef = _coefficients(tables, theta)
    args = (*tables.arguments, y, x_row0, lo, hi, float(bound))
    return int(compiled.segment_recursions(X, coef, *args))


class RecursionEnd(IntEnum):
    """How the recursion of :func:`run_recursion_error` ended, as the compiled kernel reports it (a status
    >= 0 is not one of these: the sample where the run diverged)."""

    COMPLETE = -1  #: reached the end of the record: the SSE is exact
    STOPPED = -2  #: stopped after the chunk that took the SSE beyond the limit: the SSE is a lower bound


class ErrorRun(NamedTuple):
    """The outcome of :func:`run_recursion_error`: ``status`` (a :class:`RecursionEnd`, or the sample >= 0 where
    the run diverged) and ``sse``, the sum of squared errors (exact, partial, or inf when diverged)."""

    status: int
    sse: float

    @property
    def diverged(self) -> bool:
        """Whether the run diverged (non-finite or beyond the bound)."""
        return self.status >= 0

    @property
    def stopped(self) -> bool:
        """Whether the run stopped early past the limit (``sse`` a lower bound, the free run incomplete)."""
        return self.status == RecursionEnd.STOPPED


def run_recursion_error(
    tables: RecursionTables,
    X: np.ndarray,
    x_row0: int,
    theta: np.ndarray,
    y: np.ndarray,
    target: np.ndarray,
    lo: int,
    start: int,
    chunk: int,
    bound: float,
    limit: float,
) -> ErrorRun:
    """The recursion over ``y[lo:]`` in chunks of ``chunk`` samples with the sum of squared errors against
    ``target`` (N,) from sample ``start``, stopped after the first chunk that takes it beyond ``limit``.

    Returns the :class:`ErrorRun` (status, sse): (``RecursionEnd.COMPLETE``, exact sse) at the end of the record,
    (``RecursionEnd.STOPPED``, partial sse > ``limit``) when stopped, (k, inf) when the run diverged at sample k
    (non-finite or |y| > ``bound``)."""
    _check(tables, X, x_row0, y, lo, y.shape[0])
    if target.shape != y.shape or target.dtype != np.float64 or not target.flags.c_contiguous:
        raise ValueError(f"target must be a contiguous float64 array of shape {y.shape}")
    if chunk < 1:
        raise ValueError(f"chunk must be a positive number of samples, got {chunk}")
    coef = _coefficients(tables, theta)
    status, sse = compiled.recursion_error(
        X, int(x_row0), coef, *tables.arguments, y, target, int(lo), int(start), int(chunk), float(bound), float(limit)
    )
    return ErrorRun(int(status), float(sse))


def _coefficients(tables: RecursionTables, theta: np.ndarray) -> np.ndarray:
    """θ as the kernels read it: a contiguous float64 vector in the tables' term order."""
    coef = np.asarray(theta, dtype=float).reshape(-1)
    if coef.shape[0] != tables.term_col.shape[0]:
        raise ValueError(f"{tables.term_col.shape[0]} terms but {coef.shape[0]} parameters")
    return coef[tables.order]


def _check(tables: RecursionTables, X: np.ndarray, x_row0: int, y: np.ndarray, lo: int, hi: int) -> None:
    """The kernels index without bounds checks: the arrays' layout and the rows they read are checked here."""
    if X.ndim != 2 or X.dtype != np.float64 or not X.flags.c_contiguous:
        raise ValueError(f"input parts must be a C-contiguous float64 matrix, got {X.dtype} {X.shape}")
    if y.ndim != 1 or y.dtype != np.float64 or not y.flags.c_contiguous or not y.flags.writeable:
        raise ValueError("the output must be a writeable contiguous float64 vector")
    if not (tables.reach <= lo and hi <= y.shape[0]):
        raise ValueError(f"samples {lo}..{hi - 1} of {y.shape[0]}: the recursion reads {tables.reach} past outputs")
    if tables.n_columns and lo < hi:
        if tables.n_columns > X.shape[1]:
            raise ValueError(f"the tables read column {tables.n_columns - 1} of {X.shape[1]}")
        if not 0 <= lo - x_row0 <= hi - x_row0 <= X.shape[0]:
            raise ValueError(f"input parts hold samples {x_row0}..{x_row0 + X.shape[0] - 1}, not {lo}..{hi - 1}")


def solve_sensitivities(a: np.ndarray, Phi: np.ndarray, S: np.ndarray) -> None:
    """Solve the sensitivity recursion s_j(k) = Φ_j(k) + Σ_{l=1..n_y} a_l(k) s_j(k-l) into ``S`` (R, n)
    (C-contiguous float64, written); ``Phi`` (R, n) float64 (any layout; Fortran order is what the kernel
    reads fastest); ``a`` (n_y + 1, R)
    C-contiguous, a_l(k) in row l (row 0 unused); s_j = 0 before row 0 (the initial-condition window)."""
    R = Phi.shape[0]
    if a.ndim != 2 or a.dtype != np.float64 or not a.flags.c_contiguous or a.shape[1] != R:
        raise ValueError(f"a must be a C-contiguous float64 (n_y + 1, {R}) matrix, got {a.dtype} {a.shape}")
    if Phi.ndim != 2 or Phi.dtype != np.float64:
        raise ValueError(f"Phi must be a float64 matrix, got {Phi.dtype} {Phi.shape}")
    if S.shape != Phi.shape or S.dtype != np.float64 or not S.flags.c_contiguous or not S.flags.writeable:
        raise ValueError(f"S must be a writeable C-contiguous float64 matrix of shape {Phi.shape}")
    compiled.sensitivity_solve(a, Phi, S)
