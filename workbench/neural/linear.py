"""The linear initialisation of the neural state-space model: an output-error (OE) model of each candidate order,
started from least-squares ARX, converted to a state-space realisation; the order chosen on held-out data.

OE model of order n (MISO, common denominator; Ljung 1999, sec. 4.2)::

    A(q) y(k) = Σ_j B_j(q) u_j(k) + c,   A(q) = 1 + a_1 q⁻¹ + … + a_n q⁻ⁿ,   B_j(q) = b_j0 + b_j1 q⁻¹ + … + b_jn q⁻ⁿ

Its observer canonical realisation: A = [[−a, I], [−a_n, 0]] (first column −a_1..−a_n, ones above the
diagonal), B_j = b_j(1..n) − a·b_j0, C = [1, 0, …, 0], D = b_·0, the constant as the state offset b_x = c e_1
(a constant input with b_c1 = c). numpy/scipy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import lfilter

#: most samples a free run from rest is given to forget its initial state before its error counts
MAX_BURN_IN = 1000
#: the order chosen is the lowest whose held-out RMSE is within this share of the best order's: an order that gains
#: less is a near pole-zero cancellation, a barely excited mode that makes the realisation ill-conditioned (the
#: damper: orders 1..4 within 0.7 %, order 4's poles moved by 0.35 in one Adam step of 3e-3), and the trained
#: network with fewer states generalises better. 5 %, chosen on damper realizations 5-19 by the trained model's
#: held-out free-run MSE (docs/design.md, "Neural state-space baseline"): with 2 % four of them started from 2
#: states, whose order 1 was 2.5-3.9 % worse; with one state three of the four did 21-47 % better, one 21 % worse.
#: The oscillator's order 2 is 11-13 % worse than its 3 and stays refused.
ORDER_TOLERANCE = 0.05
#: most cancellation (:func:`cancellation`) a candidate may have to be chosen: an output that is the small
#: difference of a direct feedthrough and a state part each this many times larger is a near pole-zero
#: cancellation fitted to noise (the damper, 5 % noise: orders 3 and 4 have feedthroughs −160 and 404 in
#: standardised units, cancellations ~300, for 3 % less held-out error than order 1 with 0.5)
MAX_CANCELLATION = 10.0
#: spectral radius above which a fitted denominator counts as unstable (the OE refinement is then refused)
MAX_RADIUS = 0.9999


@dataclass(frozen=True)
class LinearModel:
    """An OE model: denominator ``a`` (n,) = a_1..a_n, numerators ``b`` (n_u, n + 1) = b_j0..b_jn, constant ``c``; in the units
    of the data it was fitted on. ``rmse``: its free-run RMSE on the held-out part (NaN when none)."""

    a: np.ndarray
    b: np.ndarray
    c: float = 0.0
    rmse: float = float("nan")

    @property
    def order(self) -> int:
        """The order n: the number of denominator coefficients (and of states of the realisation)."""
        return int(self.a.shape[0])

    def simulate(self, u: np.ndarray) -> np.ndarray:
        """Free run from rest over u (N, n_u) -> y (N,)."""
        den = np.concatenate([[1.0], self.a])
        y = lfilter([0.0, self.c], den, np.ones(u.shape[0]))
        return sum((lfilter(self.b[j], den, u[:, j]) for j in range(u.shape[1])), y)

    def state_space(self) -> tuple[np.ndarray, ...]:
        """(A (n, n), B (n, n_u), C (1, n), D (1, n_u), b_x (n,)) of the observer canonical realisation."""
        n = self.order
        A = np.zeros((n, n))
        A[:, 0] = -self.a
        A[: n - 1, 1:] = np.eye(n - 1)
        B = (self.b[:, 1:] - np.outer(self.b[:, 0], self.a)).T
        C = np.zeros((1, n))
        C[0, 0] = 1.0
        bx = np.zeros(n)
        bx[0] = self.c
        return A, B, C, self.b[:, :1].T.copy(), bx

    def stable(self) -> bool:
        """Whether every pole lies inside the unit circle (spectral radius below :data:`MAX_RADIUS`)."""
        return spectral_radius(self.a) < MAX_RADIUS


def burn_in(n: int) -> int:
    """Leading samples of a record of n whose free-run error from rest is not counted (a tenth, at most
    :data:`MAX_BURN_IN`): the unknown initial state's transient."""
    return min(n // 10, MAX_BURN_IN)


def spectral_radius(a: np.ndarray) -> float:
    """Largest |pole| of 1 + a_1 q⁻¹ + … + a_n q⁻ⁿ."""
    return float(np.max(np.abs(np.roots(np.concatenate([[1.0], a]))), initial=0.0))


def arx(y: np.ndarray, u: np.ndarray, n: int) -> LinearModel:
    """Least-squares ARX of order n (direct feedthrough b_j0 and the constant included): y (N,), u (N, n_u)."""
    N, m = u.shape
    cols = [-y[n - i : N - i] for i in range(1, n + 1)]
    cols += [u[n - i : N - i, j] for j in range(m) for i in range(n + 1)]
    theta = np.linalg.lstsq(np.column_stack([*cols, np.ones(N - n)]), y[n:], rcond=None)[0]
    return LinearModel(theta[:n].copy(), theta[n:-1].reshape(m, n + 1).copy(), float(theta[-1]))


def output_error(y: np.ndarray, u: np.ndarray, start: LinearModel, max_nfev: int) -> LinearModel:
    """The OE model minimising the free-run error Σ (y − ŷ)² from ``start`` (Levenberg–Marquardt); ``start``
    itself when the result is unstable or no better. The first :func:`burn_in` samples are not counted."""
    n, m, k0 = start.order, u.shape[1], burn_in(len(y))

    def model(p: np.ndarray) -> LinearModel:
        return LinearModel(p[:n], p[n:-1].reshape(m, n + 1), float(p[-1]))

    def residual(p: np.ndarray) -> np.ndarray:
        if spectral_radius(p[:n]) >= MAX_RADIUS:
            return np.full(y.shape[0] - k0, 1e3 * (1.0 + np.std(y)))
        return (model(p).simulate(u) - y)[k0:]

    p0 = np.concatenate([start.a, start.b.ravel(), [start.c]])
    if not start.stable():  # an unstable ARX start: damp the poles into the unit disc
        p0[:n] *= (0.95 / spectral_radius(start.a)) ** np.arange(1, n + 1)
    res = least_squares(residual, p0, method="trf", max_nfev=max_nfev)
    best = model(res.x)
    if not best.stable() or np.sum(residual(res.x) ** 2) > np.sum(residual(p0) ** 2):
        return model(p0)
    return best


def cancellation(model: LinearModel, u: np.ndarray) -> float:
    """How much larger than the free run ŷ (N,) over u (N, n_u) its two parts are, the direct feedthrough D u and
    the states' part ŷ − D u: max(RMS(D u), RMS(ŷ − D u)) / RMS(ŷ) (about their means; ∞ for a constant
    output), after the :func:`burn_in` of the free run from rest. About 1 for a well-conditioned model; large
    where the output is the small difference of large terms."""
    k0 = burn_in(u.shape[0])
    y = model.simulate(u)[k0:]
    du = u[k0:] @ model.b[:, 0]
    rms = float(np.sqrt(np.mean((y - np.mean(y)) ** 2)))
    parts = max(float(np.std(du)), float(np.std(y - du)))
    return parts / rms if rms > 0 else float("inf")


def choose_order(
    y: np.ndarray, u: np.ndarray, n_fit: int, orders: Sequence[int], max_nfev: int
) -> tuple[LinearModel, list[LinearModel]]:
    """The OE model of each order fitted on samples 0..n_fit−1 of (y (N,), u (N, n_u)), its free run over the whole
    record scored on samples n_fit.. (all of them when n_fit = N); returns (the chosen one: among the candidates
    whose :func:`cancellation` is at most :data:`MAX_CANCELLATION` (all, when none is), the lowest order within
    :data:`ORDER_TOLERANCE` of their best RMSE; every candidate)."""
    cands = []
    for n in orders:
        m = output_error(y[:n_fit], u[:n_fit], arx(y[:n_fit], u[:n_fit], n), max_nfev)
        part = slice(n_fit, None) if n_fit < len(y) else slice(None)
        e = m.simulate(u)[part] - y[part]
        cands.append(LinearModel(m.a, m.b, m.c, float(np.sqrt(np.mean(e**2)))))
    finite = [c for c in cands if np.isfinite(c.rmse)] or cands
    finite = [c for c in finite if cancellation(c, u[:n_fit]) <= MAX_CANCELLATION] or finite
    low = min(c.rmse for c in finite)
    best = min((c for c in finite if not c.rmse > (1.0 + ORDER_TOLERANCE) * low), key=lambda c: c.order)
    return best, cands


def simulated_states(A: np.ndarray, B: np.ndarray, bx: np.ndarray, u: np.ndarray) -> np.ndarray:
    """x(k) (N, n) of x(k+1) = A x(k) + B u(k) + b_x from x(0) = 0 over u (N, n_u)."""
    x = np.zeros((u.shape[0], A.shape[0]))
    bu = u @ B.T + bx
    for k in range(u.shape[0] - 1):
        x[k + 1] = A @ x[k] + bu[k]
    return x


def whitened(ss: tuple[np.ndarray, ...], x: np.ndarray, k0: int) -> tuple[tuple[np.ndarray, ...], np.ndarray]:
    """The realisation ``ss`` = (A, B, C, D, b_x) in the basis where its states x (N, n) have unit covariance over
    samples k0..: x' = T x with T = L⁻¹, P = L Lᵀ the states' covariance (A' = T A T⁻¹, B' = T B, C' = C T⁻¹,
    b_x' = T b_x). The companion form's coefficients are ill-conditioned for lightly damped poles (a step of
    1e-3 on a_i can move a pole out of the unit disc); in this basis every entry is O(1) and so are the states
    the residual networks read. Returns (the realisation, the transformed states (N, n))."""
    A, B, C, D, bx = ss
    P = np.cov(x[k0:].T).reshape(A.shape)
    scale = float(np.trace(P)) / A.shape[0]
    P = P + 1e-12 * max(scale, 1e-300) * np.eye(A.shape[0])
    Lc = np.linalg.cholesky(P)
    T = np.linalg.inv(Lc)
    return (T @ A @ Lc, T @ B, C @ Lc, D, T @ bx), x @ T.T
