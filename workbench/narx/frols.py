"""Forward orthogonal least squares (FROLS) with the error reduction ratio (ERR).

Billings, Chen & Korenberg (1989); Billings (2013), ch. 3. One modified
Gram–Schmidt pass over the candidate matrix selects the terms, gives every
term's ERR, the residual variance of *every* nested model (so all information
criteria cost nothing extra) and the triangular factor from which the
parameters of every nested model follow by back-substitution.

Cost: O(N·M) per selected term (one matrix–vector product and one rank-1
update of the N×M orthogonalised candidates), i.e. linear in the number of
terms tried; the search is never re-run per model size.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import scipy.linalg
from scipy.linalg import blas, solve_triangular

from workbench.narx.criteria import CRITERIA, choose_size, criterion as _criterion
from workbench.narx.regressors import dedupe
from workbench.narx.terms import Term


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
        return self.terms[: self.chosen_size]

    @property
    def criterion_values(self) -> np.ndarray:
        return self.criteria[self.criterion]

    def nested_parameters(self, n: int) -> np.ndarray:
        """Least-squares parameters (n,) of the model made of the first ``n`` terms."""
        if not 1 <= n <= len(self.indices):
            raise ValueError(f"nested model size must be in 1..{len(self.indices)}, got {n}")
        return solve_triangular(self.triangular[:n, :n], self.g[:n], lower=False, unit_diagonal=True)

    def with_choice(self, criterion: str | None = None, rule: str | None = None,
                    P: np.ndarray | None = None, y: np.ndarray | None = None) -> "SelectionResult":
        """Same search, another criterion/rule (parameters by back-substitution, or lstsq if P, y given)."""
        crit = (criterion or self.criterion).lower()
        _criterion(crit)
        rule = rule or self.rule
        size = choose_size(self.criteria[crit], rule)
        theta = (_lstsq(P[:, list(self.indices[:size])], y) if P is not None and y is not None
                 else self.nested_parameters(size))
        return SelectionResult(self.indices, self.terms, self.err, self.cumulative_err, self.sigma2,
                               self.criteria, crit, rule, size, theta, self.n_samples,
                               self.triangular, self.g, self.n_candidates, self.stop_reason)


def _lstsq(A: np.ndarray, y: np.ndarray) -> np.ndarray:
    theta, *_ = scipy.linalg.lstsq(A, y, lapack_driver="gelsy", check_finite=False)
    return theta


def _validate(P: np.ndarray, y: np.ndarray, terms: Sequence[Term] | None) -> None:
    if P.ndim != 2:
        raise ValueError(f"candidate matrix must be 2-D, got shape {P.shape}")
    if y.ndim != 1 or y.shape[0] != P.shape[0]:
        raise ValueError(f"output has shape {y.shape}, candidate matrix has {P.shape[0]} rows (mismatched lengths)")
    if terms is not None and len(terms) != P.shape[1]:
        raise ValueError(f"{len(terms)} terms for {P.shape[1]} candidate columns")
    bad = np.argwhere(~np.isfinite(P))
    if bad.size:
        r, c = bad[0]
        name = str(terms[c]) if terms is not None else f"column {c}"
        raise ValueError(f"candidate {name!r} has a non-finite value at row {r}")
    bad_y = np.flatnonzero(~np.isfinite(y))
    if bad_y.size:
        raise ValueError(f"output has a non-finite value at row {bad_y[0]}")


def frols(P: np.ndarray, y: np.ndarray, terms: Sequence[Term] | None = None, *,
          n_terms: int = 40, criterion: str = "aic", rule: str = "min",
          err_tol: float | None = None, preselect: Sequence[int] = (),
          collinear_tol: float = 1e-10, check_duplicates: bool = True) -> SelectionResult:
    """Select terms from candidate matrix ``P`` (N, M) for output ``y`` (N,).

    ``n_terms``: most terms tried; ``err_tol``: stop once 1 - ΣERR < err_tol;
    ``preselect``: column indices forced first, in order (e.g. process terms
    when selecting noise terms); ``collinear_tol``: a candidate whose
    orthogonalised norm² falls below this fraction of its original norm² is
    treated as collinear with the selected ones and never chosen.
    Identical columns (e.g. sign² ≡ 1) raise a ValueError unless
    ``check_duplicates=False``: run :func:`~workbench.narx.regressors.dedupe` first.
    """
    P = np.asarray(P, dtype=float)
    y = np.asarray(y, dtype=float)
    _validate(P, y, terms)
    crit = criterion.lower()
    _criterion(crit)
    choose_size(np.zeros(1), rule)  # validates the rule name
    N, M = P.shape
    if terms is None:
        terms = [Term.parse(f"c{j}(k)") for j in range(M)]
    if check_duplicates:
        rep = dedupe(terms, P)
        if rep.removed:
            shown = ", ".join(f"{str(a)!r} == {str(b)!r}" for a, b in rep.removed[:3])
            raise ValueError(
                f"rank-deficient candidate matrix: {len(rep.removed)} identical columns ({shown}"
                f"{', ...' if len(rep.removed) > 3 else ''}); remove them with dedupe() first"
            )
    if not np.any(y):
        raise ValueError("output is identically zero: ERR is undefined")
    # Exact power-of-two rescaling of every column and of y to unit size: floating-point
    # results are unchanged for ordinary data, and tiny (1e-150) or huge signals no longer
    # underflow/overflow in the norms and projections (ERR is invariant to column scaling).
    col_max = np.max(np.abs(P), axis=0) if N else np.zeros(M)
    ec = np.where(col_max > 0.0, np.frexp(col_max)[1], 0)
    ey = int(np.frexp(np.max(np.abs(y)))[1])
    Ps = np.ldexp(P, -ec)
    ys = np.ldexp(y, -ey)
    yy = float(ys @ ys)
    preselect = [int(i) for i in preselect]
    if len(set(preselect)) != len(preselect) or any(not 0 <= i < M for i in preselect):
        raise ValueError(f"preselect must hold distinct column indices in 0..{M - 1}, got {preselect}")
    n_max = min(int(n_terms), M, N)
    if n_max < 1:
        raise ValueError(f"n_terms must be >= 1, got {n_terms}")
    n_max = max(n_max, len(preselect))

    W = np.array(Ps, dtype=float, order="F", copy=True)
    r = ys.copy()
    norm0 = np.einsum("ij,ij->j", W, W)
    nrm = norm0.copy()
    ref = norm0.copy()  # norm at the last exact recomputation (downdate safeguard)
    # All BLAS calls in the loop go to SciPy's BLAS: interleaving NumPy's and SciPy's
    # OpenBLAS runtimes makes their spinning thread pools fight for the cores (20x slower).
    c = blas.dgemv(1.0, W, r, trans=1)
    available = norm0 > 0.0
    proj = np.zeros((n_max, M))
    sel: list[int] = []
    err: list[float] = []
    rss: list[float] = []
    g: list[float] = []
    stop = "n_terms reached"
    for s in range(n_max):
        if s < len(preselect):
            j = preselect[s]
            if not available[j] or nrm[j] <= collinear_tol * norm0[j]:
                raise ValueError(f"preselected column {j} is collinear with earlier ones")
        else:
            ok = available & (nrm > collinear_tol * norm0)
            if not ok.any():
                stop = "no independent candidate left"
                break
            score = np.where(ok, c * c / np.where(ok, nrm, 1.0), -1.0)
            j = int(np.argmax(score))
            if score[j] <= 0.0:
                stop = "remaining candidates orthogonal to the residual"
                break
        q = W[:, j].copy()
        qq = blas.ddot(q, q)
        gj = blas.ddot(q, r) / qq
        a = blas.dgemv(1.0 / qq, W, q, trans=1)  # projection of every column on q
        proj[s] = a
        W = blas.dger(-1.0, q, a, a=W, overwrite_a=True)
        r -= gj * q
        c -= a * (gj * qq)
        nrm -= a * a * qq
        available[j] = False
        # Downdated norms lose accuracy after heavy cancellation: recompute those (LAPACK xGEQP3 style).
        stale = available & (nrm < 1e-3 * ref)
        if stale.any():
            idx = np.flatnonzero(stale)
            sub = W[:, idx]
            nrm[idx] = np.einsum("ij,ij->j", sub, sub)
            c[idx] = blas.dgemv(1.0, sub, r, trans=1)
            ref[idx] = nrm[idx]
        sel.append(j)
        g.append(gj)
        err.append(gj * gj * qq / yy)
        rss.append(blas.ddot(r, r))
        if err_tol is not None and s >= len(preselect) and 1.0 - sum(err) < err_tol:
            stop = f"1 - sum(ERR) < err_tol={err_tol}"
            break
    n = len(sel)
    if n == 0:
        raise ValueError("no term could be selected (all candidate columns are zero)")
    tri = np.eye(n)
    for t in range(n):
        tri[t, t + 1:] = proj[t, sel[t + 1:]]
    # back to the original columns and output: P_sel = (W_s D) (D^-1 T_s D), y = 2^ey W_s g_s
    e_sel = ec[sel]
    tri = np.ldexp(tri, e_sel[None, :] - e_sel[:, None])
    g = np.ldexp(np.array(g), ey - e_sel)
    err_arr = np.array(err)
    sigma2_s = np.array(rss) / N
    sigma2 = np.ldexp(sigma2_s, 2 * ey)
    if np.all((sigma2 > np.finfo(float).tiny) & np.isfinite(sigma2)) or not np.any(sigma2_s > 0):
        crits = {name: fn(sigma2, N) for name, fn in CRITERIA.items()}
    else:  # σ² under/overflows in physical units: N ln(σ²) = N ln(σ²_s) + 2·ey·N·ln 2
        crits = {name: fn(sigma2_s, N) + 2.0 * ey * N * np.log(2.0) for name, fn in CRITERIA.items()}
    lo = max(len(preselect), 1)
    size = lo - 1 + choose_size(crits[crit][lo - 1:], rule)
    theta = _lstsq(P[:, sel[:size]], y)
    return SelectionResult(
        indices=tuple(sel), terms=tuple(terms[i] for i in sel), err=err_arr,
        cumulative_err=np.cumsum(err_arr), sigma2=sigma2, criteria=crits, criterion=crit,
        rule=rule, chosen_size=size, theta=theta, n_samples=N, triangular=tri,
        g=g, n_candidates=M, stop_reason=stop,
    )
