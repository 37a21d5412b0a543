"""Forward orthogonal least squares (FROLS) with the error reduction ratio (ERR).

Billings, Chen & Korenberg (1989); Billings (2013), ch. 3. One modified
Gram–Schmidt pass over the candidate matrix selects the terms, gives every
term's ERR, the residual variance of *every* nested model (so all information
criteria cost nothing extra) and the triangular factor from which the
parameters of every nested model follow by back-substitution.

Cost: O(N·M) per selected term (one matrix–vector product with the
unmodified N×M candidate matrix; only the chosen columns are orthogonalised),
i.e. linear in the number of terms tried; the search is never re-run per model
size. Extra memory O(N·n_terms): the candidate matrix is never copied (except
for columns of extreme magnitude, see ``SAFE_EXPONENT``).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from workbench.core.lazy import lazy
from workbench.core.progress import Progress
from workbench.narx.criteria import CRITERIA, choose_size
from workbench.narx.criteria import criterion as _criterion
from workbench.narx.model import PolynomialNARX
from workbench.narx.pool import CandidatePool
from workbench.narx.regressors import dedupe
from workbench.narx.terms import Term

log = logging.getLogger(__name__)
scipy_linalg = lazy("scipy.linalg")
scipy_blas = lazy("scipy.linalg.blas")

#: relative ERR-score difference below which two candidates count as tied (rounding, not data)
TIE_RTOL = 1e-12


@dataclass(frozen=True)
class SelectionResult:
    """Outcome of one FROLS pass.

    ``indices`` (n,) candidate columns in selection order; ``terms`` the same as
    Terms; ``err`` (n,) each term's ERR; ``cumulative_err`` (n,);
    ``sigma2`` (n,) residual variance (RSS/N) of the model with the first
    1..n terms; ``criteria`` name -> (n,) values; ``chosen_size`` by
    ``criterion`` and ``rule``; ``theta`` (chosen_size,) least-squares
    parameters on the original regressors; ``triangular`` (n, n) unit upper
    triangular factor and ``g`` (n,) orthogonal parameters (P_sel = W·triangular).
    """

    indices: tuple[int, ...]
    terms: tuple[Term, ...]
    err: np.ndarray
    cumulative_err: np.ndarray
    sigma2: np.ndarray
    criteria: dict[str, np.ndarray]
    criterion: str
    rule: str
    chosen_size: int
    theta: np.ndarray
    n_samples: int
    triangular: np.ndarray = field(repr=False)
    g: np.ndarray = field(repr=False)
    n_candidates: int = 0
    stop_reason: str = ""

    @property
    def chosen_terms(self) -> tuple[Term, ...]:
        """The first ``chosen_size`` terms of the ERR ordering (the selected model)."""
        return self.terms[: self.chosen_size]

    @property
    def criterion_values(self) -> np.ndarray:
        """The chosen criterion's values for model sizes 1..n (n,)."""
        return self.criteria[self.criterion]

    def nested_parameters(self, n: int) -> np.ndarray:
        """Least-squares parameters (n,) of the model made of the first ``n`` terms."""
        if not 1 <= n <= len(self.indices):
            raise ValueError(f"nested model size must be in 1..{len(self.indices)}, got {n}")
        return scipy_linalg.solve_triangular(self.triangular[:n, :n], self.g[:n], lower=False, unit_diagonal=True)

    def with_choice(
        self,
        criterion: str | None = None,
        rule: str | None = None,
        P: np.ndarray | None = None,
        y: np.ndarray | None = None,
    ) -> SelectionResult:
        """Same search, another criterion/rule (parameters by back-substitution, or lstsq if P, y given)."""
        crit = (criterion or self.criterion).lower()
        _criterion(crit)
        rule = rule or self.rule
        size = choose_size(self.criteria[crit], rule)
        theta = (
            _lstsq(P[:, list(self.indices[:size])], y)
            if P is not None and y is not None
            else self.nested_parameters(size)
        )
        return dataclasses.replace(self, criterion=crit, rule=rule, chosen_size=size, theta=theta)

    def with_size(self, size: int) -> SelectionResult:
        """Same search, the first ``size`` terms chosen (e.g. by validation), parameters by back-substitution."""
        if not 1 <= size <= len(self.indices):
            raise ValueError(f"nested model size must be in 1..{len(self.indices)}, got {size}")
        return dataclasses.replace(self, chosen_size=int(size), theta=self.nested_parameters(size))

    def nested_models(self, output: str, inputs: Sequence[str]) -> list[PolynomialNARX]:
        """The nested models 1..n as :class:`~workbench.narx.model.PolynomialNARX` (least squares on the
        selection's record), for a choice by free run."""
        return [
            PolynomialNARX(output, inputs, self.terms[:n], self.nested_parameters(n))
            for n in range(1, len(self.indices) + 1)
        ]


def _lstsq(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    theta, *_ = scipy_linalg.lstsq(A, y, lapack_driver="gelsy", check_finite=False)
    return theta


#: Columns whose largest magnitude lies within 2^±SAFE_EXPONENT are used as given: their
#: norms, projections and their products stay far inside the double range. Beyond it
#: (e.g. 1e-150 or 1e100-cubed columns) FROLS works on an exactly power-of-two
#: equilibrated copy of the candidate columns (the only case that copies the matrix).
SAFE_EXPONENT = 256


def _locate_non_finite(P: np.ndarray, columns: np.ndarray, terms: Sequence[Term] | None) -> None:
    """Raise the ValueError naming the first non-finite entry (only called when one exists)."""
    for pos, c in enumerate(columns):
        bad = np.flatnonzero(~np.isfinite(P[:, c]))
        if bad.size:
            name = str(terms[pos]) if terms is not None else f"column {pos}"
            raise ValueError(f"candidate {name!r} has a non-finite value at row {bad[0]}")


def _validate(
    P: np.ndarray, y: np.ndarray, terms: Sequence[Term] | None, columns: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Check shapes and finiteness in one pass over P.

    Returns the candidates' norms² (M,) and binary exponents (M,) of their largest
    magnitudes: exact (frexp) for the columns whose norm² is outside [2^-400, 2^400]
    (zero, tiny, huge or non-finite: only those are scanned again), 0 for the others
    (whose exponents lie within ±(200 + log2(N)/2) < SAFE_EXPONENT). Columns whose largest magnitude is
    subnormal get norm² 0: they are not candidates.
    """
    if y.ndim != 1 or y.shape[0] != P.shape[0]:
        raise ValueError(f"output has shape {y.shape}, candidate matrix has {P.shape[0]} rows (mismatched lengths)")
    if terms is not None and len(terms) != columns.shape[0]:
        raise ValueError(f"{len(terms)} terms for {columns.shape[0]} candidate columns")
    with np.errstate(over="ignore", invalid="ignore", under="ignore"):
        norm0 = np.einsum("ij,ij->j", P, P)[columns]  # no N x M temporary; inf/NaN propagate
    ec = np.zeros(columns.shape[0], dtype=int)
    odd = np.flatnonzero(~((norm0 >= 2.0**-400) & (norm0 <= 2.0**400)))
    if odd.size and P.shape[0]:
        sub = P[:, columns[odd]]
        hi, lo = sub.max(axis=0), sub.min(axis=0)
        if not (np.isfinite(hi).all() and np.isfinite(lo).all()):
            _locate_non_finite(P, columns, terms)
        peak = np.maximum(hi, -lo)
        # a column whose largest magnitude is subnormal carries (almost) no significant bits, and its
        # least-squares parameter would overflow: it counts as a zero column
        subnormal = peak < np.finfo(float).tiny
        norm0[odd[subnormal]] = 0.0
        ec[odd] = np.where(subnormal, 0, np.frexp(peak)[1])
    if not np.isfinite(y).all():
        raise ValueError(f"output has a non-finite value at row {np.flatnonzero(~np.isfinite(y))[0]}")
    return norm0, ec


def _columns(columns: Sequence[int] | np.ndarray | None, n_cols: int) -> np.ndarray:
    """Candidate columns of P: None = all, a boolean mask (n_cols,) or distinct indices."""
    if columns is None:
        return np.arange(n_cols)
    cols = np.asarray(columns)
    if cols.dtype == bool:
        if cols.shape != (n_cols,):
            raise ValueError(f"columns mask has shape {cols.shape}, the matrix has {n_cols} columns")
        return np.flatnonzero(cols)
    cols = cols.astype(int).reshape(-1)
    if cols.size and (cols.min() < 0 or cols.max() >= n_cols or np.unique(cols).size != cols.size):
        raise ValueError(f"columns must be distinct indices in 0..{n_cols - 1}")
    return cols


class _Columns:
    """Products with the candidate columns ``P[:, columns]`` without copying them."""

    def __init__(self, P: np.ndarray, columns: np.ndarray) -> None:
        self.all = columns.shape[0] == P.shape[1] and bool(np.all(columns == np.arange(P.shape[1])))
        if P.flags.f_contiguous:
            self.mat, self.trans = P, 1
        elif P.flags.c_contiguous:
            self.mat, self.trans = P.T, 0
        else:
            self.mat, self.trans = np.asfortranarray(P), 1
        self.P, self.columns = P, columns

    def rmatvec(self, v: np.ndarray) -> np.ndarray:
        """P[:, columns]ᵀ v, shape (M,): one BLAS dgemv on the unmodified matrix."""
        out = scipy_blas.dgemv(1.0, self.mat, v, trans=self.trans)
        return out if self.all else out[self.columns]

    def column(self, j: int) -> np.ndarray:
        return np.array(self.P[:, self.columns[j]], dtype=float)

    def block(self, idx: np.ndarray) -> np.ndarray:
        return np.asfortranarray(self.P[:, self.columns[idx]])


def _orthogonalise(x: np.ndarray, Q: np.ndarray, qq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remove from ``x`` (N,) or (N, K) its components on the orthogonal columns of ``Q`` (N, s).

    Classical Gram–Schmidt applied twice ("twice is enough": Giraud et al., Numer. Math.
    101 (2005) 87–100), as stable as re-orthogonalised modified Gram–Schmidt. Returns the
    orthogonalised ``x`` (overwritten) and the coefficients (s,) or (s, K), x = Q·coef + result.
    """
    s = Q.shape[1]
    if s == 0:
        return x, np.zeros((0,) + x.shape[1:])
    if x.ndim == 1:
        coef = scipy_blas.dgemv(1.0, Q, x, trans=1) / qq
        x = scipy_blas.dgemv(-1.0, Q, coef, beta=1.0, y=x, overwrite_y=True)
        c2 = scipy_blas.dgemv(1.0, Q, x, trans=1) / qq
        x = scipy_blas.dgemv(-1.0, Q, c2, beta=1.0, y=x, overwrite_y=True)
    else:
        coef = scipy_blas.dgemm(1.0, Q, x, trans_a=1) / qq[:, None]
        x = scipy_blas.dgemm(-1.0, Q, coef, beta=1.0, c=x, overwrite_c=True)
        c2 = scipy_blas.dgemm(1.0, Q, x, trans_a=1) / qq[:, None]
        x = scipy_blas.dgemm(-1.0, Q, c2, beta=1.0, c=x, overwrite_c=True)
    return x, coef + c2


def frols(
    P: np.ndarray,
    y: np.ndarray,
    terms: Sequence[Term] | None = None,
    *,
    n_terms: int = 40,
    criterion: str = "aic",
    rule: str = "min",
    err_tol: float | None = None,
    preselect: Sequence[int] = (),
    collinear_tol: float = 1e-10,
    check_duplicates: bool = True,
    columns: Sequence[int] | np.ndarray | None = None,
) -> SelectionResult:
    """Select terms from the candidate matrix ``P[:, columns]`` (N, M) for output ``y`` (N,).

    ``columns``: indices (M,) or a boolean mask of P's columns forming the candidates
    (default all; P itself is never copied, e.g. pass dedupe's ``kept``); ``terms``,
    ``preselect`` and the result's ``indices`` refer to the M candidates.
    ``n_terms``: most terms tried; ``err_tol``: stop once 1 - ΣERR < err_tol;
    ``preselect``: candidate indices forced first, in order (e.g. process terms
    when selecting noise terms); ``collinear_tol``: a candidate whose
    orthogonalised norm² falls below this fraction of its original norm² is
    treated as collinear with the selected ones and never chosen.
    Identical columns (e.g. sign² ≡ 1) raise a ValueError unless
    ``check_duplicates=False``: run :func:`~workbench.narx.regressors.dedupe` first.

    Per step: the chosen column is orthogonalised against the stored orthogonal ones
    (:func:`_orthogonalise`) and every candidate is scored with one matrix–vector product
    ``P[:, columns]ᵀ w`` on the unmodified matrix: since w ⊥ earlier w's, it gives each
    candidate's projection on w, from which its orthogonalised norm² and its inner
    product with the residual are downdated (recomputed exactly after heavy cancellation,
    as in LAPACK xGEQP3). Work O(N·M) per term, extra memory O(N·n_terms).
    """
    P = np.asarray(P, dtype=float)
    y = np.asarray(y, dtype=float)
    cols, norm0, ec, terms, pre, n_max = _checked_inputs(
        P, y, terms, criterion, rule, preselect, n_terms, columns, check_duplicates
    )
    A, ec, norm0 = _equilibrated(P, cols, norm0, ec)
    run = _Orthogonalisation(A, y, norm0, n_max)
    stop = run.select(pre, collinear_tol, err_tol)
    return _result(run, terms, ec, criterion.lower(), rule, len(pre), stop)


def err_ordering(pool: CandidatePool, n_terms: int, criterion: str, rule: str) -> SelectionResult:
    """:func:`frols` of the candidate ``pool`` (its kept columns, no copy; duplicates removed already) up to
    ``n_terms`` terms, the size by ``criterion`` read with ``rule`` (``workbench.narx.criteria``)."""
    return frols(
        pool.matrix,
        pool.target,
        pool.terms,
        n_terms=n_terms,
        criterion=criterion,
        rule=rule,
        check_duplicates=False,
        columns=pool.columns,
    )


def _checked_inputs(
    P: np.ndarray,
    y: np.ndarray,
    terms: Sequence[Term] | None,
    criterion: str,
    rule: str,
    preselect: Sequence[int],
    n_terms: int,
    columns: Sequence[int] | np.ndarray | None,
    check_duplicates: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, Sequence[Term], list[int], int]:
    """:func:`frols`'s argument checks: (candidate columns, their norms², exponents, terms, preselect, n_max)."""
    if P.ndim != 2:
        raise ValueError(f"candidate matrix must be 2-D, got shape {P.shape}")
    cols = _columns(columns, P.shape[1])
    norm0, ec = _validate(P, y, terms, cols)
    _criterion(criterion.lower())
    choose_size(np.zeros(1), rule)  # validates the rule name
    N, M = P.shape[0], cols.shape[0]
    if terms is None:
        terms = [Term.parse(f"c{j}(k)") for j in range(M)]
    if check_duplicates:
        _refuse_duplicates(terms, P, cols)
    if not np.any(y):
        raise ValueError("output is identically zero: ERR is undefined")
    pre = [int(i) for i in preselect]
    if len(set(pre)) != len(pre) or any(not 0 <= i < M for i in pre):
        raise ValueError(f"preselect must hold distinct column indices in 0..{M - 1}, got {pre}")
    n_max = min(int(n_terms), M, N)
    if n_max < 1:
        raise ValueError(f"n_terms must be >= 1, got {n_terms}")
    return cols, norm0, ec, terms, pre, max(n_max, len(pre))


def _refuse_duplicates(terms: Sequence[Term], P: np.ndarray, cols: np.ndarray) -> None:
    """ValueError listing identical candidate columns (run :func:`dedupe` first)."""
    rep = dedupe(terms, P, columns=cols)
    if rep.removed:
        shown = ", ".join(f"{str(a)!r} == {str(b)!r}" for a, b in rep.removed[:3])
        raise ValueError(
            f"rank-deficient candidate matrix: {len(rep.removed)} identical columns ({shown}"
            f"{', ...' if len(rep.removed) > 3 else ''}); remove them with dedupe() first"
        )


def _equilibrated(
    P: np.ndarray, cols: np.ndarray, norm0: np.ndarray, ec: np.ndarray
) -> tuple[_Columns, np.ndarray, np.ndarray]:
    """The candidates as used: as given unless their size is extreme; then an exactly power-of-two
    equilibrated copy, so tiny (1e-150) or huge signals do not underflow/overflow (ERR is invariant to
    column scaling). Returns (columns, exponents applied, norms²)."""
    M = cols.shape[0]
    if np.any(np.abs(ec) > SAFE_EXPONENT):
        W = np.asfortranarray(P[:, cols])
        A = _Columns(np.ldexp(W, -ec, out=W), np.arange(M))
        return A, ec, np.einsum("ij,ij->j", W, W)
    return _Columns(P, cols), np.zeros(M, dtype=int), norm0


class _Orthogonalisation:
    """The forward selection's running state (modified Gram–Schmidt with downdated scores; :func:`frols`).

    ``y`` is rescaled by an exact power of two (``ey``) to unit size. All BLAS calls in the loop go to SciPy's
    BLAS: interleaving NumPy's and SciPy's OpenBLAS runtimes makes their spinning thread pools fight for the
    cores (20x slower).
    """

    def __init__(self, A: _Columns, y: np.ndarray, norm0: np.ndarray, n_max: int) -> None:
        N = y.shape[0]
        self.A, self.norm0, self.N = A, norm0, N
        self.ey = int(np.frexp(np.max(np.abs(y)))[1])
        self.r = np.ldexp(y, -self.ey)
        self.yy = float(self.r @ self.r)
        self.nrm = norm0.copy()
        self.ref = norm0.copy()  # norm at the last exact recomputation (downdate safeguard)
        self.c = A.rmatvec(self.r)
        self.available = norm0 > 0.0
        self.Q = np.zeros((N, n_max), order="F")  # orthogonal basis w_1..w_n
        self.qqs = np.zeros(n_max)
        self.tri = np.eye(n_max)
        self.n_max = n_max
        self.sel: list[int] = []
        self.err: list[float] = []
        self.rss: list[float] = []
        self.g: list[float] = []

    def select(self, preselect: Sequence[int], collinear_tol: float, err_tol: float | None) -> str:
        """Add terms until ``n_max``, no usable candidate or ``err_tol``; returns the stop reason (progress on
        ``workbench.narx.frols`` when it takes more than ~2 s: a large pool or record)."""
        progress = Progress("frols", self.n_max, log, unit="terms")
        stop = "n_terms reached"
        for s in range(self.n_max):
            j, why = self._next(s, preselect, collinear_tol)
            if j is None:
                stop = why
                break
            self._take(j, s)
            progress.advance(1, detail=f"{self.norm0.shape[0]} candidates, {self.N} samples")
            if err_tol is not None and s >= len(preselect) and 1.0 - sum(self.err) < err_tol:
                stop = f"1 - sum(ERR) < err_tol={err_tol}"
                break
        progress.finish(stop)
        return stop

    def _next(self, s: int, preselect: Sequence[int], collinear_tol: float) -> tuple[int | None, str]:
        """The candidate of step ``s`` (the preselected one, else the largest ERR), or None and why."""
        nrm, norm0 = self.nrm, self.norm0
        if s < len(preselect):
            j = preselect[s]
            if not self.available[j] or nrm[j] <= collinear_tol * norm0[j]:
                raise ValueError(f"preselected column {j} is collinear with earlier ones")
            return j, ""
        ok = self.available & (nrm > collinear_tol * norm0)
        if not ok.any():
            return None, "no independent candidate left"
        score = np.where(ok, self.c * self.c / np.where(ok, nrm, 1.0), -1.0)
        # a tie within rounding (e.g. a column and a tiny multiple of it) goes to the first candidate,
        # the pool's simpler term, never to whichever rounding favoured
        j = int(np.flatnonzero(score >= score.max() * (1.0 - TIE_RTOL))[0])
        if score[j] <= 0.0:
            return None, "remaining candidates orthogonal to the residual"
        return j, ""

    def _take(self, j: int, s: int) -> None:
        """Orthogonalise candidate ``j`` as basis vector ``s``; downdate every candidate's norm² and score."""
        A, Q, qqs = self.A, self.Q, self.qqs
        q, coef = _orthogonalise(A.column(j), Q[:, :s], qqs[:s])
        self.tri[:s, s] = coef
        qq = scipy_blas.ddot(q, q)
        Q[:, s] = q
        qqs[s] = qq
        gj = scipy_blas.ddot(q, self.r) / qq
        a = A.rmatvec(q) / qq  # projection of every candidate on q
        self.r -= gj * q
        self.c -= a * (gj * qq)
        self.nrm -= a * a * qq
        self.available[j] = False
        # Downdated norms lose accuracy after heavy cancellation: recompute those exactly.
        stale = self.available & (self.nrm < 1e-3 * self.ref)
        if stale.any():
            idx = np.flatnonzero(stale)
            sub, _ = _orthogonalise(A.block(idx), Q[:, : s + 1], qqs[: s + 1])
            self.nrm[idx] = np.einsum("ij,ij->j", sub, sub)
            self.c[idx] = scipy_blas.dgemv(1.0, sub, self.r, trans=1)
            self.ref[idx] = self.nrm[idx]
        self.sel.append(j)
        self.g.append(gj)
        self.err.append(gj * gj * qq / self.yy)
        self.rss.append(scipy_blas.ddot(self.r, self.r))


def _criteria(sigma2_s: np.ndarray, ey: int, N: int) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """σ² in the output's units and every criterion of it; when σ² under/overflows in physical units,
    N ln(σ²) = N ln(σ²_s) + 2·ey·N·ln 2 from the unit-size σ²_s."""
    with np.errstate(over="ignore", under="ignore"):  # handled below
        sigma2 = np.ldexp(sigma2_s, 2 * ey)
    if np.all((sigma2 > np.finfo(float).tiny) & np.isfinite(sigma2)) or not np.any(sigma2_s > 0):
        return sigma2, {name: fn(sigma2, N) for name, fn in CRITERIA.items()}
    return sigma2, {name: fn(sigma2_s, N) + 2.0 * ey * N * np.log(2.0) for name, fn in CRITERIA.items()}


def _result(
    run: _Orthogonalisation, terms: Sequence[Term], ec: np.ndarray, crit: str, rule: str, n_pre: int, stop: str
) -> SelectionResult:
    """The :class:`SelectionResult` of a finished selection, back in the original columns' and output's units."""
    sel, N, ey = run.sel, run.N, run.ey
    n = len(sel)
    if n == 0:
        raise ValueError("no term could be selected (all candidate columns are zero)")
    tri_s, g_s = run.tri[:n, :n], np.array(run.g)
    # back to the original columns and output: P_sel = (W_s D) (D^-1 T_s D), y = 2^ey W_s g_s
    e_sel = ec[sel]
    err_arr = np.array(run.err)
    sigma2, crits = _criteria(np.array(run.rss) / N, ey, N)
    lo_size = max(n_pre, 1)
    size = lo_size - 1 + choose_size(crits[crit][lo_size - 1 :], rule)
    # parameters by back-substitution in the equilibrated units (no overflow there), then rescaled
    theta = np.ldexp(
        scipy_linalg.solve_triangular(tri_s[:size, :size], g_s[:size], lower=False, unit_diagonal=True),
        ey - e_sel[:size],
    )
    return SelectionResult(
        indices=tuple(sel),
        terms=tuple(terms[i] for i in sel),
        err=err_arr,
        cumulative_err=np.cumsum(err_arr),
        sigma2=sigma2,
        criteria=crits,
        criterion=crit,
        rule=rule,
        chosen_size=size,
        theta=theta,
        n_samples=N,
        triangular=np.ldexp(tri_s, e_sel[None, :] - e_sel[:, None]),
        g=np.ldexp(g_s, ey - e_sel),
        n_candidates=len(ec),
        stop_reason=stop,
    )
