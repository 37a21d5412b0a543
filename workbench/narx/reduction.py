"""The reduced form of a tall linearised least-squares problem: (J, r) -> (J̃, r̃) with n + 1 rows.

A Levenberg–Marquardt step (MINPACK's ``lmder``, ``scipy.optimize.least_squares(method="lm")``) reads the
Jacobian J (m, n) and the residuals r (m,) only through JᵀJ, Jᵀr and ‖r‖: its pivoted QR factor of J, Qᵀr
and the norms (docs/design.md, "Simulation-error methods"). With the triangular factor of the augmented
matrix [J r] = Q·[[R, z], [0, ρ]], the (n + 1)-row problem

    J̃ = [[R], [0]],   r̃ = [z, ρ]

has J̃ᵀJ̃ = JᵀJ, J̃ᵀr̃ = Jᵀr and ‖r̃‖ = ‖r‖: the same LM iterates, up to rounding, for a fraction of MINPACK's
work (its unblocked QR of a 151,696 × 90 shooting Jacobian takes ~0.7 s, this reduction ~0.2 s).

The factor is CholeskyQR2 (Fukaya et al., "CholeskyQR2", 2014): two Cholesky passes over the Gram matrix,
the second on the rows orthogonalised by the first, as accurate as Householder QR while the columns' scaled
condition number stays below ``MAX_CONDITION``; beyond it (or for a singular Gram matrix) Householder QR
(LAPACK ``dgeqrf``) of row blocks, stacked.
"""

from __future__ import annotations

import numpy as np

from workbench.core.lazy import lazy

scipy_linalg = lazy("scipy.linalg")
scipy_blas = lazy("scipy.linalg.blas")
scipy_lapack = lazy("scipy.linalg.lapack")

#: CholeskyQR2 is used while the first factor's scaled condition number (1-norm estimate) is below this
MAX_CONDITION = 1e6
#: rows of the tall matrix handled at a time (a block of 91 columns stays in the core's cache)
BLOCK_ROWS = 4096


def reduced_problem(J: np.ndarray, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The reduced problem (J̃ (n + 1, n), r̃ (n + 1,)) of the Jacobian ``J`` (m, n) and residuals ``r`` (m,).

    Parameters
    ----------
    J : numpy.ndarray
        Jacobian (m, n), m > n, finite; rows of zeros (with zero residuals) are allowed and add nothing.
    r : numpy.ndarray
        Residuals (m,), finite.

    Returns
    -------
    J_red : numpy.ndarray
        (n + 1, n): the upper triangular factor R of J over a row of zeros.
    r_red : numpy.ndarray
        (n + 1,): Qᵀr and the norm of r's component orthogonal to J's columns (>= 0).

    Notes
    -----
    J_redᵀ J_red = JᵀJ, J_redᵀ r_red = Jᵀr and ‖r_red‖ = ‖r‖ up to rounding (module docstring).
    """
    J = np.asarray(J, dtype=float)
    r = np.asarray(r, dtype=float).reshape(-1)
    m, n = J.shape
    if r.shape[0] != m:
        raise ValueError(f"{r.shape[0]} residuals for a Jacobian of {m} rows")
    R = augmented_factor(J, r)
    return np.vstack([R[:n, :n], np.zeros((1, n))]), R[:, n].copy()


def augmented_factor(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Upper triangular R (n + 1, n + 1) with [J r]ᵀ[J r] = RᵀR, non-negative diagonal (QR of [J r] without Q).

    ``J`` (m, n) and ``r`` (m,) as in :func:`reduced_problem`. CholeskyQR2 while well conditioned, else
    blocked Householder QR (module docstring)."""
    G = _gram(J, r)
    d = np.sqrt(np.diag(G))
    if np.all(d > 0.0) and np.all(np.isfinite(d)):
        e = np.exp2(-np.round(np.log2(d)))  # exact power-of-two column scaling: the Cholesky of a unit diagonal
        R1, info = scipy_lapack.dpotrf(G * e[:, None] * e[None, :], lower=0, clean=1)
        if info == 0 and _condition(R1) < MAX_CONDITION:
            R1 = R1 / e[None, :]  # back to the columns' units (exact: powers of two)
            G2 = _gram_orthogonalised(J, r, R1)
            R2, info = scipy_lapack.dpotrf(G2, lower=0, clean=1)
            if info == 0:
                return _positive_diagonal(R2 @ R1)
    return _householder(J, r)


def _gram(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """[J r]ᵀ[J r] (n + 1, n + 1), symmetric, by BLAS dsyrk and dgemv (no copy of J)."""
    n = J.shape[1]
    G = np.empty((n + 1, n + 1))
    # dsyrk/dgemv read a Fortran-order matrix: Jᵀ of a C-order J (trans 0: JᵀJ = Jt·Jtᵀ), else J (trans 1)
    Jt, trans = (J.T, 0) if J.flags.c_contiguous else (np.asfortranarray(J), 1)
    upper = scipy_blas.dsyrk(1.0, Jt, trans=trans, lower=0)
    G[:n, :n] = np.triu(upper) + np.triu(upper, 1).T
    G[:n, n] = G[n, :n] = scipy_blas.dgemv(1.0, Jt, r, trans=trans)
    G[n, n] = float(r @ r)
    return G


def _gram_orthogonalised(J: np.ndarray, r: np.ndarray, R1: np.ndarray) -> np.ndarray:
    """Q1ᵀQ1 (n + 1, n + 1) of Q1 = [J r]·R1⁻¹, formed a block of ``BLOCK_ROWS`` rows at a time (dtrsm, dsyrk)."""
    m, n = J.shape
    G2 = np.zeros((n + 1, n + 1), order="F")
    buf = np.empty((min(BLOCK_ROWS, m), n + 1), order="F")
    for a in range(0, m, BLOCK_ROWS):
        b = min(m, a + BLOCK_ROWS)
        blk = buf[: b - a]
        blk[:, :n] = J[a:b]
        blk[:, n] = r[a:b]
        Q = scipy_blas.dtrsm(1.0, R1, blk, side=1, lower=0, overwrite_b=1)  # Q R1 = blk
        G2 = scipy_blas.dsyrk(1.0, Q, trans=1, beta=1.0, c=G2, lower=0, overwrite_c=1)
    return np.triu(G2) + np.triu(G2, 1).T


def _condition(R: np.ndarray) -> float:
    """1-norm condition number estimate of the upper triangular ``R`` (LAPACK dtrcon); inf when singular."""
    rcond, info = scipy_lapack.dtrcon(R, norm="1", uplo="U", diag="N")
    return float("inf") if info != 0 or not rcond > 0.0 else 1.0 / float(rcond)


def _householder(J: np.ndarray, r: np.ndarray) -> np.ndarray:
    """R of [J r] by Householder QR (dgeqrf) of row blocks, then of their stacked factors (TSQR)."""
    m, n = J.shape
    stacked = []
    for a in range(0, m, BLOCK_ROWS):
        b = min(m, a + BLOCK_ROWS)
        blk = np.empty((b - a, n + 1), order="F")
        blk[:, :n] = J[a:b]
        blk[:, n] = r[a:b]
        stacked.append(np.triu(scipy_linalg.qr(blk, mode="r", check_finite=False)[0][: n + 1]))
    R = np.vstack(stacked)
    if R.shape[0] < n + 1:
        R = np.vstack([R, np.zeros((n + 1 - R.shape[0], n + 1))])
    return _positive_diagonal(np.triu(scipy_linalg.qr(R, mode="r", check_finite=False)[0][: n + 1]))


def _positive_diagonal(R: np.ndarray) -> np.ndarray:
    """``R`` with its rows' signs flipped where the diagonal is negative (the factor with a non-negative diagonal)."""
    sign = np.where(np.diag(R) < 0.0, -1.0, 1.0)
    return R * sign[:, None]
