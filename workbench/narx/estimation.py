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
from workbench.narx.uncertainty import column_scales, covariance_from_qr, equilibrated_qr, residual_variance

__all__ = [
    "ELSResult",
    "LSFit",
    "column_scales",
    "extended_least_squares",
    "fit_narx",
    "least_squares",
    "least_squares_fit",
]

scipy_linalg = lazy("scipy.linalg")

log = logging.getLogger(__name__)


def _check_problem(P: np.ndarray, y: np.ndarray) -> None:
    if P.ndim != 2 or y.shape != (P.shape[0],):
        raise ValueError(f"shapes do not match: P {P.shape}, y {y.shape} (mismatched lengths)")
    if P.shape[0] < P.shape[1]:
        raise ValueError(f"too few samples: {P.shape[0]} rows for {P.shape[1]} parameters")
    for name, arr in (("regressor matrix", P), ("output", y)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{name} has a non-finite value at {tuple(int(v) for v in bad[0])}")


@dataclass(frozen=True)
class LSFit:
    """A least-squares estimate ``theta`` (n,) with its covariance σ̂²(PᵀP)⁻¹ (n, n) (None when N = n: no
    degrees of freedom), σ̂² = RSS/(N − n) (``sigma2``, NaN when N = n) and ``residuals`` (N,)."""

    theta: np.ndarray
    covariance: np.ndarray | None
    sigma2: float
    residuals: np.ndarray


def least_squares_fit(P: np.ndarray, y: np.ndarray, terms: Sequence[Term] | None = None, rcond: float = 1e-12) -> LSFit:
    """θ = argmin ||y - Pθ|| for P (N, n), y (N,), by equilibrated pivoted QR, with its covariance.

    Every column is scaled by a power of two to unit 2-norm (:func:`column_scales`),
    the scaled matrix is factorised by column-pivoted (rank-revealing) QR, and the
    parameters are unscaled. The numerical rank counts |R_ii| > ``rcond``·|R_00| of
    the *equilibrated* factor, so columns of very different size (y(k-1)^3 ≈ 1e-9
    beside u(k-1)^3 ≈ 1e6 on unscaled data) are not mistaken for dependent ones.
    A rank-deficient P raises ValueError naming the dependent column(s). The covariance
    σ̂²(PᵀP)⁻¹ comes from the same factor (:func:`workbench.narx.uncertainty.covariance_from_qr`).
    """
    P = np.asarray(P, dtype=float)
    y = np.asarray(y, dtype=float)
    _check_problem(P, y)
    if P.shape[1] == 0:
        return LSFit(np.zeros(0), np.zeros((0, 0)), float(y @ y) / max(y.shape[0], 1), y.copy())
    f = equilibrated_qr(P, rcond)
    if f.rank < P.shape[1]:
        dep = [int(j) for j in f.piv[f.rank :]]
        names = [str(terms[j]) for j in dep] if terms is not None else [f"column {j}" for j in dep]
        raise ValueError(
            f"rank-deficient regressor matrix (rank {f.rank} of {P.shape[1]}): dependent {', '.join(names)}"
        )
    ey = int(np.frexp(np.max(np.abs(y)))[1]) if y.size else 0
    z = f.Q.T @ np.ldexp(y, -ey)
    theta = np.empty(P.shape[1])
    theta[f.piv] = scipy_linalg.solve_triangular(f.R, z, check_finite=False)
    theta = np.ldexp(theta, ey - f.ec)
    r = y - P @ theta
    if P.shape[0] == P.shape[1]:
        return LSFit(theta, None, float("nan"), r)
    s2 = residual_variance(r, P.shape[1])
    return LSFit(theta, covariance_from_qr(f, s2), s2, r)


def least_squares(
    P: np.ndarray, y: np.ndarray, terms: Sequence[Term] | None = None, rcond: float = 1e-12
) -> np.ndarray:
    """θ = argmin ||y - Pθ|| for P (N, n), y (N,): the estimate of :func:`least_squares_fit`."""
    return least_squares_fit(P, y, terms, rcond).theta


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
    ``covariance`` (n+m, n+m): σ̂²(PᵀP)⁻¹ of the final iteration's joint regression
    [process | noise] (process parameters first), ``sigma2`` its residual variance
    (docs/design.md, "Model validation: uncertainty").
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
    covariance: np.ndarray | None = None
    sigma2: float = float("nan")

    @property
    def process_covariance(self) -> np.ndarray | None:
        """The (n, n) block of ``covariance`` for the process parameters."""
        n = self.theta.shape[0]
        return None if self.covariance is None else self.covariance[:n, :n]


def _relative_change(new: np.ndarray, old: np.ndarray, ec: np.ndarray) -> float:
    """||D(θ_new - θ_old)|| / ||D θ_new|| with D the column equilibration (scale-free)."""
    a, b = np.ldexp(new, ec), np.ldexp(old, ec)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(a), 1e-300))


def _check_els_options(n_noise_terms: int, max_iter: int, tol: float) -> None:
    if isinstance(n_noise_terms, bool) or not isinstance(n_noise_terms, (int, np.integer)) or n_noise_terms < 0:
        raise ValueError(f"n_noise_terms must be an integer >= 0, got {n_noise_terms!r}")
    if isinstance(max_iter, bool) or not isinstance(max_iter, (int, np.integer)) or max_iter < 1:
        raise ValueError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    if not tol > 0:
        raise ValueError(f"tol must be positive, got {tol!r}")


def _usable_noise_candidates(cand: list[Term], sig: Mapping[str, np.ndarray], L: int) -> tuple[list[Term], np.ndarray]:
    """Noise candidates with distinct, not identically zero columns on ``sig`` (rows from ``L``)."""
    Pe = regressor_matrix(cand, sig, start=L, validate=False)
    rep = dedupe(cand, Pe)
    cand = [cand[i] for i in rep.kept]
    Pe = Pe[:, list(rep.kept)]
    nonzero = np.any(Pe != 0.0, axis=0)
    return [t for t, keep in zip(cand, nonzero) if keep], Pe[:, nonzero]


def _select_noise_terms(
    P: np.ndarray,
    target: np.ndarray,
    terms: Sequence[Term],
    sig: Mapping[str, np.ndarray],
    cand: list[Term],
    L: int,
    n_noise_terms: int,
) -> tuple[list[Term], list[str]]:
    """ERR selection of ``n_noise_terms`` noise terms after the process ``terms``; notes when fewer."""
    cand, Pe = _usable_noise_candidates(cand, sig, L)
    n_proc = len(terms)
    if cand:
        sel = frols(
            np.hstack([P, Pe]),
            target,
            list(terms) + cand,
            n_terms=n_proc + n_noise_terms,
            preselect=range(n_proc),
            check_duplicates=False,
        )
        noise, stop = list(sel.terms[n_proc:]), sel.stop_reason
    else:
        noise, stop = [], "no usable noise candidate (zero residuals)"
    notes = []
    if len(noise) < n_noise_terms:
        notes.append(
            f"{len(noise)} of {n_noise_terms} requested noise terms used "
            f"({len(cand)} distinct candidates; selection stopped: {stop})"
        )
    return noise, notes


@dataclass
class _Iterate:
    """The state of the ELS iteration: process estimate, last joint fit, residuals, history."""

    theta: np.ndarray
    fit: LSFit
    e: np.ndarray
    history: list[np.ndarray]
    converged: bool = False
    iterations: int = 0
    change: float = float("nan")


def _els_iterations(
    P: np.ndarray,
    target: np.ndarray,
    terms: Sequence[Term],
    noise: list[Term],
    sig: dict[str, np.ndarray],
    residual: str,
    L: int,
    state: _Iterate,
    max_iter: int,
    tol: float,
) -> _Iterate:
    """Joint LS of process + noise terms with the residuals recomputed, until the equilibrated process
    parameters change by less than ``tol`` (at most ``max_iter`` times)."""
    N, n_proc = state.e.shape[0], len(terms)
    ec = column_scales(P)
    progress = Progress("extended least squares", max_iter, log, unit="iterations")
    for it in range(1, max_iter + 1):
        sig[residual] = state.e
        Pn = regressor_matrix(noise, sig, start=L, validate=False) if noise else np.empty((N - L, 0))
        state.fit = least_squares_fit(np.hstack([P, Pn]), target, list(terms) + noise)
        new_theta = state.fit.theta[:n_proc]
        state.e = np.zeros(N)
        state.e[L:] = state.fit.residuals
        state.change = _relative_change(new_theta, state.theta, ec)
        state.theta, state.iterations = new_theta, it
        state.history.append(new_theta)
        progress.advance(1, detail=f"relative parameter change {state.change:.3g} (tol {tol:g})")
        if state.change < tol:
            state.converged = True
            break
    progress.finish("converged" if state.converged else "max_iter reached")
    return state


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
    _check_els_options(n_noise_terms, max_iter, tol)
    N = check_signals(signals)
    if residual in signals:
        raise ValueError(f"signal name {residual!r} is reserved for the residual")
    cross = noise_lag if noise_cross_lag is None else noise_cross_lag
    cand = (
        noise_candidate_terms(output, list(inputs), residual, cross, cross, noise_lag, noise_degree)
        if n_noise_terms > 0
        else []
    )
    L = max([t.max_lag for t in terms] + [t.max_lag for t in cand] + [0, start or 0])
    if N - L <= len(terms) + n_noise_terms:
        raise ValueError(f"too few samples: {N} for lags up to {L} and {len(terms) + n_noise_terms} parameters")
    P = regressor_matrix(terms, signals, start=L, validate=False)
    target = np.asarray(signals[output], dtype=float)[L:]
    fit = least_squares_fit(P, target, terms)
    e = np.zeros(N)
    e[L:] = fit.residuals
    state = _Iterate(fit.theta, fit, e, [fit.theta], converged=True)
    if not cand:
        return _els_result(state, (), 0, [], "least squares (no noise terms)")
    sig = {**signals, residual: e}
    noise, notes = _select_noise_terms(P, target, terms, sig, cand, L, n_noise_terms)
    state.converged = False
    state = _els_iterations(P, target, terms, noise, sig, residual, L, state, max_iter, tol)
    if not state.converged:
        notes.append(
            f"not converged after max_iter={max_iter} iterations "
            f"(last relative parameter change {state.change:.3g} >= tol={tol:g})"
        )
    return _els_result(state, tuple(noise), n_noise_terms, notes, f"converged after {state.iterations} iteration(s)")


def _els_result(state: _Iterate, noise: tuple[Term, ...], requested: int, notes: list[str], done: str) -> ELSResult:
    """The :class:`ELSResult` of the final iterate; ``notes`` (logged as a warning) or ``done`` as its message."""
    message = "; ".join(notes) if notes else done
    if notes:
        log.warning("extended least squares: %s", message)
    n = state.theta.shape[0]
    return ELSResult(
        state.theta,
        noise,
        state.fit.theta[n:],
        state.e,
        np.array(state.history),
        state.converged,
        state.iterations,
        requested,
        len(noise),
        message,
        state.fit.covariance,
        state.fit.sigma2,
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
        output,
        inputs,
        terms,
        res.theta,
        res.noise_terms,
        res.noise_theta,
        els_options.get("residual", "e"),
        covariance=res.process_covariance,
    )
    return model, res
