"""Parameter estimation: least squares and extended least squares (NARMAX).

Extended least squares (Billings 2013, sec. 3.6; Chen, Billings & Luo 1989):
the residuals of a process-only fit stand in for the unknown noise; noise
terms (products with at least one lagged residual) are selected by ERR given
the process terms, and process + noise parameters are re-estimated jointly,
with the residuals recomputed, until the parameters settle.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.core.lazy import lazy
from workbench.core.progress import Progress
from workbench.narx.candidates import noise_candidate_terms
from workbench.narx.frols import frols
from workbench.narx.model import PolynomialNARX
from workbench.narx.regressors import check_signals, dedupe, regressor_matrix
from workbench.narx.terms import Term

scipy_linalg = lazy("scipy.linalg")

log = logging.getLogger(__name__)


def column_scales(P: np.ndarray) -> np.ndarray:
    """Power-of-two equilibration exponents (n,): ``ldexp(P, -e)`` has column 2-norms in [0.5, 1).

    Powers of two scale exactly (no rounding), so equilibrating and unscaling
    change nothing but the conditioning. Zero columns get exponent 0.
    """
    P = np.asarray(P, dtype=float)
    # norms of pre-scaled columns (by their max) so that 1e-200 or 1e200 columns do not under/overflow
    cmax = np.max(np.abs(P), axis=0) if P.shape[0] else np.zeros(P.shape[1])
    e0 = np.where(cmax > 0.0, np.frexp(cmax)[1], 0)
    norms = np.linalg.norm(np.ldexp(P, -e0), axis=0)
    e1 = np.where(norms > 0.0, np.frexp(norms)[1], 0)
    return (e0 + e1).astype(int)


def least_squares(
    P: np.ndarray, y: np.ndarray, terms: Sequence[Term] | None = None, rcond: float = 1e-12
) -> np.ndarray:
    """θ = argmin ||y - Pθ|| for P (N, n), y (N,), by equilibrated pivoted QR.

    Every column is scaled by a power of two to unit 2-norm (:func:`column_scales`),
    the scaled matrix is factorised by column-pivoted (rank-revealing) QR, and the
    parameters are unscaled. The numerical rank counts |R_ii| > ``rcond``·|R_00| of
    the *equilibrated* factor, so columns of very different size (y(k-1)^3 ≈ 1e-9
    beside u(k-1)^3 ≈ 1e6 on unscaled data) are not mistaken for dependent ones.
    A rank-deficient P raises ValueError naming the dependent column(s).
    """
    P = np.asarray(P, dtype=float)
    y = np.asarray(y, dtype=float)
    if P.ndim != 2 or y.shape != (P.shape[0],):
        raise ValueError(f"shapes do not match: P {P.shape}, y {y.shape} (mismatched lengths)")
    if P.shape[0] < P.shape[1]:
        raise ValueError(f"too few samples: {P.shape[0]} rows for {P.shape[1]} parameters")
    for name, arr in (("regressor matrix", P), ("output", y)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{name} has a non-finite value at {tuple(int(v) for v in bad[0])}")
    if P.shape[1] == 0:
        return np.zeros(0)
    ec = column_scales(P)
    ey = int(np.frexp(np.max(np.abs(y)))[1]) if y.size else 0
    Q, R, piv = scipy_linalg.qr(np.ldexp(P, -ec), mode="economic", pivoting=True, check_finite=False)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > rcond * d[0])) if d[0] > 0 else 0
    if rank < P.shape[1]:
        dep = [int(j) for j in piv[rank:]]
        names = [str(terms[j]) for j in dep] if terms is not None else [f"column {j}" for j in dep]
        raise ValueError(f"rank-deficient regressor matrix (rank {rank} of {P.shape[1]}): dependent {', '.join(names)}")
    z = Q.T @ np.ldexp(y, -ey)
    theta = np.empty(P.shape[1])
    theta[piv] = scipy_linalg.solve_triangular(R, z, check_finite=False)
    return np.ldexp(theta, ey - ec)


@dataclass(frozen=True)
class ELSResult:
    """Outcome of extended least squares.

    ``theta`` (n,), ``noise_terms`` / ``noise_theta`` (m,), ``residuals`` (N,)
    (zero over the initial window), ``history`` (iterations+1, n) process
    parameters per iteration (row 0: plain LS), ``converged`` (False when
    ``max_iter`` was reached first), ``iterations``, ``n_noise_terms_requested``
    and ``n_noise_terms_used`` (fewer when the noise candidates are exhausted or
    collinear), and ``message`` saying why it stopped (also logged as a warning
    when it did not converge or used fewer noise terms than requested).
    """

    theta: np.ndarray
    noise_terms: tuple[Term, ...]
    noise_theta: np.ndarray
    residuals: np.ndarray
    history: np.ndarray
    converged: bool
    iterations: int
    n_noise_terms_requested: int = 0
    n_noise_terms_used: int = 0
    message: str = ""


def _relative_change(new: np.ndarray, old: np.ndarray, ec: np.ndarray) -> float:
    """||D(θ_new - θ_old)|| / ||D θ_new|| with D the column equilibration (scale-free)."""
    a, b = np.ldexp(new, ec), np.ldexp(old, ec)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-300))


def extended_least_squares(
    terms: Sequence[Term],
    signals: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    *,
    n_noise_terms: int = 5,
    noise_degree: int = 1,
    noise_lag: int = 3,
    noise_cross_lag: int | None = None,
    residual: str = "e",
    max_iter: int = 20,
    tol: float = 1e-6,
    start: int | None = None,
) -> ELSResult:
    """ELS for process ``terms`` on full-length ``signals`` (name -> (N,)).

    Noise candidates: monomials up to ``noise_degree`` of e(k-1..noise_lag)
    and (for degree > 1) the process signals up to ``noise_cross_lag``, each
    containing e; ``n_noise_terms`` of them are chosen by ERR after the
    process terms (``0`` gives plain LS). Iterates until the relative change of
    the equilibrated process parameters (θ_j·||p_j||, so the test does not
    depend on the signals' units) is below ``tol``, at most ``max_iter`` times.
    """
    if isinstance(n_noise_terms, bool) or not isinstance(n_noise_terms, (int, np.integer)) or n_noise_terms < 0:
        raise ValueError(f"n_noise_terms must be an integer >= 0, got {n_noise_terms!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not tol > 0:
        raise ValueError(f"tol must be positive, got {tol!r}")
    N = check_signals(signals)
    if residual in signals:
        raise ValueError(f"signal name {residual!r} is reserved for the residual")
    y = np.asarray(signals[output], dtype=float)
    cross = noise_lag if noise_cross_lag is None else noise_cross_lag
    cand = (
        noise_candidate_terms(output, list(inputs), residual, cross, cross, noise_lag, noise_degree)
        if n_noise_terms > 0
        else []
    )
    L = max([t.max_lag for t in terms] + [t.max_lag for t in cand] + [0])
    L = L if start is None else max(L, start)
    if N - L <= len(terms) + n_noise_terms:
        raise ValueError(f"too few samples: {N} for lags up to {L} and {len(terms) + n_noise_terms} parameters")
    P = regressor_matrix(terms, signals, start=L, validate=False)
    target = y[L:]
    theta = least_squares(P, target, terms)
    history = [theta]
    e = np.zeros(N)
    e[L:] = target - P @ theta
    if not cand:
        return ELSResult(theta, (), np.zeros(0), e, np.array(history), True, 0, 0, 0, "least squares (no noise terms)")
    sig = dict(signals)
    sig[residual] = e
    Pe = regressor_matrix(cand, sig, start=L, validate=False)
    rep = dedupe(cand, Pe)
    cand = [cand[i] for i in rep.kept]
    Pe = Pe[:, list(rep.kept)]
    nonzero = np.any(Pe != 0.0, axis=0)
    cand = [t for t, keep in zip(cand, nonzero) if keep]
    Pe = Pe[:, nonzero]
    n_proc = len(terms)
    notes: list[str] = []
    if cand:
        sel = frols(
            np.hstack([P, Pe]),
            target,
            list(terms) + cand,
            n_terms=n_proc + n_noise_terms,
            preselect=range(n_proc),
            check_duplicates=False,
        )
        noise = list(sel.terms[n_proc:])
        stop = sel.stop_reason
    else:
        noise, stop = [], "no usable noise candidate (zero residuals)"
    if len(noise) < n_noise_terms:
        notes.append(
            f"{len(noise)} of {n_noise_terms} requested noise terms used "
            f"({len(cand)} distinct candidates; selection stopped: {stop})"
        )
    ec = column_scales(P)
    converged = False
    it = 0
    change = float("nan")
    theta_e = np.zeros(len(noise))
    progress = Progress("extended least squares", max_iter, log, unit="iterations")
    for it in range(1, max_iter + 1):
        sig[residual] = e
        Pn = regressor_matrix(noise, sig, start=L, validate=False) if noise else np.empty((N - L, 0))
        full = least_squares(np.hstack([P, Pn]), target, list(terms) + noise)
        new_theta, theta_e = full[:n_proc], full[n_proc:]
        e = np.zeros(N)
        e[L:] = target - np.hstack([P, Pn]) @ full
        change = _relative_change(new_theta, theta, ec)
        theta = new_theta
        history.append(theta)
        progress.advance(1, detail=f"relative parameter change {change:.3g} (tol {tol:g})")
        if change < tol:
            converged = True
            break
    if not converged:
        notes.append(
            f"not converged after max_iter={max_iter} iterations "
            f"(last relative parameter change {change:.3g} >= tol={tol:g})"
        )
    message = "; ".join(notes) if notes else f"converged after {it} iteration(s)"
    progress.finish(message)
    if notes:
        log.warning("extended least squares: %s", message)
    return ELSResult(
        theta, tuple(noise), theta_e, e, np.array(history), converged, it, n_noise_terms, len(noise), message
    )


def fit_narx(
    terms: Sequence[Term],
    signals: Mapping[str, np.ndarray],
    output: str,
    inputs: Sequence[str],
    *,
    estimator: str = "els",
    **els_options,
) -> tuple[PolynomialNARX, ELSResult]:
    """Estimate a PolynomialNARX with ``estimator`` "ls" or "els" (options of :func:`extended_least_squares`)."""
    if estimator not in ("ls", "els"):
        raise ValueError(f"unknown estimator {estimator!r}; allowed: ['ls', 'els']")
    if estimator == "ls":
        els_options = {**els_options, "n_noise_terms": 0}
    res = extended_least_squares(terms, signals, output, inputs, **els_options)
    model = PolynomialNARX(
        output, inputs, terms, res.theta, res.noise_terms, res.noise_theta, els_options.get("residual", "e")
    )
    return model, res
