"""Parameter covariance of least-squares and Gauss–Newton fits, and the delta method
(docs/design.md, "Model validation: uncertainty").

For a fit minimising ||r(θ)||² with Jacobian J = ∂ŷ/∂θ (N, n) at the estimate and residual variance
σ̂² = RSS / (N − n), the covariance of θ̂ is σ̂² (JᵀJ)⁻¹ (Ljung 1999, sec. 9.3; Billings 2013, sec. 3.3).
For linear least squares J is the regressor matrix P, and this is exact under white equation error;
for a simulation-error (output-error) fit J is the free-run sensitivity matrix and it is the
Gauss–Newton (asymptotic) covariance. Both are computed on the same factorisation as the estimate:
every column scaled by a power of two to unit norm, then column-pivoted QR, so

    (JᵀJ)⁻¹ = D⁻¹ Π R⁻¹ R⁻ᵀ Πᵀ D⁻¹          (J D⁻¹ Π = Q R, D = diag(2^e))

never forms JᵀJ (whose condition number is the square of J's). The delta method carries a covariance
Σ to a smooth function g(θ): Var g ≈ ∇gᵀ Σ ∇g.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from workbench.core.lazy import lazy
from workbench.narx.regressors import regressor_matrix

scipy_linalg = lazy("scipy.linalg")

#: two-sided 95 % normal quantile used for every interval the workbench reports
Z95 = 1.959963984540054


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


@dataclass(frozen=True)
class EquilibratedQR:
    """Column-pivoted QR of the equilibrated matrix: ``ldexp(A, -ec)[:, piv] = Q R``; ``rank`` counts
    |R_ii| > rcond·|R_00|."""

    Q: np.ndarray
    R: np.ndarray
    piv: np.ndarray
    ec: np.ndarray
    rank: int


def equilibrated_qr(A: np.ndarray, rcond: float = 1e-12) -> EquilibratedQR:
    """Factorise ``A`` (N, n) as described in the module docstring."""
    ec = column_scales(A)
    Q, R, piv = scipy_linalg.qr(np.ldexp(A, -ec), mode="economic", pivoting=True, check_finite=False)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > rcond * d[0])) if d.size and d[0] > 0 else 0
    return EquilibratedQR(Q, R, piv, ec, rank)


def covariance_from_qr(f: EquilibratedQR, sigma2: float) -> np.ndarray:
    """σ² (AᵀA)⁻¹ (n, n) from the factorisation of a full-rank ``A`` (module docstring)."""
    n = f.R.shape[1]
    if f.rank < n:
        raise ValueError(f"rank-deficient matrix (rank {f.rank} of {n}): the covariance is not defined")
    Rinv = scipy_linalg.solve_triangular(f.R, np.eye(n), check_finite=False)
    inner = Rinv @ Rinv.T
    cov = np.empty((n, n))
    cov[np.ix_(f.piv, f.piv)] = inner
    cov = np.ldexp(np.ldexp(cov, -f.ec[:, None]), -f.ec[None, :])
    return float(sigma2) * 0.5 * (cov + cov.T)


def residual_variance(residuals: np.ndarray, n_parameters: int) -> float:
    """σ̂² = RSS / (N − n), the unbiased residual variance of a fit of ``n_parameters``."""
    r = np.asarray(residuals, dtype=float).reshape(-1)
    dof = r.shape[0] - int(n_parameters)
    if dof <= 0:
        raise ValueError(f"{r.shape[0]} residuals for {n_parameters} parameters: no degrees of freedom left")
    return float(r @ r) / dof


def jacobian_covariance(J: np.ndarray, residuals: np.ndarray, names: Sequence[str] | None = None) -> np.ndarray:
    """Gauss–Newton covariance σ̂² (JᵀJ)⁻¹ (n, n) from the Jacobian ``J`` (N, n) = ∂ŷ/∂θ and the residuals
    (N,) at the estimate. A rank-deficient J raises ValueError naming the dependent columns."""
    J = np.asarray(J, dtype=float)
    r = np.asarray(residuals, dtype=float).reshape(-1)
    if J.ndim != 2 or J.shape[0] != r.shape[0]:
        raise ValueError(f"Jacobian {J.shape} and residuals {r.shape} do not match")
    for what, arr in (("Jacobian", J), ("residuals", r)):
        bad = np.argwhere(~np.isfinite(arr))
        if bad.size:
            raise ValueError(f"{what} has a non-finite value at {tuple(int(v) for v in bad[0])}")
    if J.shape[1] == 0:
        return np.zeros((0, 0))
    f = equilibrated_qr(J)
    if f.rank < J.shape[1]:
        dep = [int(j) for j in f.piv[f.rank :]]
        label = [names[j] for j in dep] if names is not None else [f"column {j}" for j in dep]
        raise ValueError(f"rank-deficient Jacobian (rank {f.rank} of {J.shape[1]}): dependent {', '.join(label)}")
    return covariance_from_qr(f, residual_variance(r, J.shape[1]))


def standard_errors(cov: np.ndarray) -> np.ndarray:
    """√diag(Σ) (n,)."""
    return np.sqrt(np.clip(np.diag(np.asarray(cov, dtype=float)), 0.0, None))


def intervals(value: np.ndarray, se: np.ndarray, z: float = Z95) -> np.ndarray:
    """Normal intervals (..., 2): value ∓ z·se (95 % by default)."""
    value, se = np.asarray(value, dtype=float), np.asarray(se, dtype=float)
    return np.stack([value - z * se, value + z * se], axis=-1)


def delta_method(gradient: np.ndarray, cov: np.ndarray) -> np.ndarray:
    """Covariance G Σ Gᵀ (m, m) of g(θ) from its Jacobian ``gradient`` G (m, n) (or (n,): a scalar g,
    returned as (1, 1)) and the covariance Σ (n, n) of θ."""
    G = np.atleast_2d(np.asarray(gradient, dtype=float))
    cov = np.asarray(cov, dtype=float)
    if G.shape[1] != cov.shape[0] or cov.shape[0] != cov.shape[1]:
        raise ValueError(f"gradient {G.shape} and covariance {cov.shape} do not match")
    out = G @ cov @ G.T
    return 0.5 * (out + out.T)


def check_covariance(cov: np.ndarray | None, n: int, what: str = "covariance") -> np.ndarray | None:
    """``cov`` as a finite symmetric (n, n) array with a non-negative diagonal (None passes through);
    ValueError naming ``what`` otherwise."""
    if cov is None:
        return None
    try:
        C = np.array(cov, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be an ({n}, {n}) array of numbers") from None
    if C.shape != (n, n):
        raise ValueError(f"{what} has shape {C.shape}, expected ({n}, {n}) for {n} parameters")
    if not np.all(np.isfinite(C)):
        raise ValueError(f"{what} has a non-finite entry")
    if np.any(np.diag(C) < 0) or not np.allclose(C, C.T, rtol=1e-9, atol=1e-300):
        raise ValueError(f"{what} is not symmetric with a non-negative diagonal")
    return C


def one_step_covariance(
    terms: Sequence, theta: np.ndarray, signals: Mapping[str, np.ndarray], output: str, start: int
) -> np.ndarray | None:
    """Least-squares covariance σ̂²(PᵀP)⁻¹ at ``theta`` of process ``terms`` on ``signals`` (rows from
    ``start``), σ̂² from the one-step residuals y − Pθ: the covariance of a model whose parameters are
    a least-squares estimate on these signals (None where P is rank-deficient or has no spare rows)."""
    P = regressor_matrix(list(terms), signals, start=start, validate=False)
    r = np.asarray(signals[output], dtype=float)[start:] - P @ np.asarray(theta, dtype=float)
    if P.shape[0] <= P.shape[1] or not (np.all(np.isfinite(P)) and np.all(np.isfinite(r))):
        return None
    f = equilibrated_qr(P)
    if f.rank < P.shape[1]:
        return None
    return covariance_from_qr(f, residual_variance(r, P.shape[1]))
