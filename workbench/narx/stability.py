"""Stability of a model near its data (docs/design.md, "Stability as a verdict").

Three measures beside the free run:

- **k-step excursion.** The k-step-ahead predictions ŷ_k(t) for every k = 1..H start from the *measured*
  outputs at every sample (:mod:`workbench.narx.prediction`): states near the data, not the model's own
  trajectory. A model that is stable in free run can still blow up from such states and return later. The
  excursion is the span of all those predictions over the span of the measured output,
  (max_{k,t} ŷ_k(t) − min_{k,t} ŷ_k(t)) / (max y − min y): 1 for predictions inside the measured range,
  inf where one diverged (NaN past the divergence bound). The predictions are *bounded* when the
  excursion is at most a stated limit.
- **The lag part.** The output polynomial's purely linear output terms a_i·y(k−i) alone form the
  recursion y(k) = Σ a_i y(k−i); its companion matrix has eigenvalues the roots of
  z^n − a_1 z^(n−1) − … − a_n. A lag part with spectral radius ≥ 1 is unstable by itself: the model is
  held bounded only by its nonlinear terms (e.g. sign(v)²·y products), which is reported.
- **Amplification near the data's edge.** The k-step excursion needs measured outputs; inputs a little beyond
  the identification range (the stress record of the refinement's safeguard: every continuous input × 1.5) have
  none. There the model's own free run carries the tangent-linear recursion δŷ(k) = Σ_l ∂F/∂ŷ(k−l)·δŷ(k−l):
  the *amplification* is the largest |δŷ(t₀ + h)| over starts t₀, steps h = 0..H−1 and unit perturbations of
  one lagged output at t₀ — how much an error in the outputs a prediction starts from can grow within the
  horizon. A term like F(k−1)·|v(k−1)| makes ∂F/∂F(k−1) = a − b|v| leave the unit circle at large |v|: the
  free run stays bounded, the predictions from measured (noisy) starts blow up. A lightly damped model
  amplifies within its own data already (the oscillator's: ~15×), so the measure is relative: the
  amplification on the stress record over that on the identification record (:func:`edge_amplification`),
  bounded at most ``AMPLIFICATION_LIMIT``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from workbench.core.metrics import rrse
from workbench.narx.equilibria import companion_eigenvalues
from workbench.narx.model import PolynomialNARX
from workbench.narx.sensitivity import SensitivityKernel
from workbench.narx.terms import Term

#: the stability verdict's horizon: k-step predictions for every k = 1..KSTEP_HORIZON (samples)
KSTEP_HORIZON = 100
#: the largest excursion (span of the k-step predictions / span of the measured output) counted as bounded
EXCURSION_LIMIT = 2.0
#: the largest edge amplification (stress record over identification record) counted as bounded
AMPLIFICATION_LIMIT = 10.0


@dataclass(frozen=True)
class KStepProfile:
    """The k-step predictions ŷ_k, k = 1..``horizon``, of one model on one record.

    ``rrse`` (horizon,): RRSE of ŷ_k for k = 1..horizon (inf where some start diverged); ``excursion``: the
    predictions' span over the measured output's span (module docstring); ``limit``: the largest excursion
    that counts as bounded; ``worst_k``: the k of the largest RRSE.
    """

    horizon: int
    rrse: np.ndarray
    excursion: float
    limit: float

    @property
    def bounded(self) -> bool:
        """Every prediction finite and the excursion at most ``limit``."""
        return bool(np.isfinite(self.excursion) and self.excursion <= self.limit)

    @property
    def max_rrse(self) -> float:
        """The largest k-step RRSE over k = 1..horizon."""
        return float(np.max(self.rrse))

    @property
    def worst_k(self) -> int:
        """The horizon k (1-based) of the largest RRSE."""
        return int(np.argmax(self.rrse)) + 1

    def to_dict(self) -> dict[str, float | int | bool]:
        """JSON-safe figures (summary.json)."""
        return {
            "horizon": self.horizon,
            "excursion": self.excursion,
            "excursion_limit": self.limit,
            "bounded": self.bounded,
            "max_rrse": self.max_rrse,
            "worst_k": self.worst_k,
        }


def excursion(predictions: Mapping[int, np.ndarray], y: np.ndarray, skip: int) -> float:
    """(max − min of every ``predictions[k]`` (N,) from sample ``skip``) / (max − min of ``y`` (N,) from
    ``skip``); inf when a prediction is non-finite (diverged) or the measured output is constant."""
    y = np.asarray(y, dtype=float)[skip:]
    span = float(np.max(y) - np.min(y)) if y.size else 0.0
    hi, lo = -np.inf, np.inf
    for p in predictions.values():
        p = np.asarray(p, dtype=float)[skip:]
        if not np.all(np.isfinite(p)):
            return float("inf")
        if p.size:
            hi, lo = max(hi, float(np.max(p))), min(lo, float(np.min(p)))
    if span <= 0 or not np.isfinite(hi - lo):
        return float("inf")
    return (hi - lo) / span


def k_step_profile(predictions: Mapping[int, np.ndarray], y: np.ndarray, skip: int, limit: float) -> KStepProfile:
    """The :class:`KStepProfile` of ``predictions`` {k: ŷ_k (N,)} for k = 1..H (every k present) against the
    measured ``y`` (N,), metrics from sample ``skip`` (the model's max_lag)."""
    ks = sorted(predictions)
    if not ks or ks != list(range(1, ks[-1] + 1)):
        raise ValueError(f"the profile needs every horizon 1..H, got {ks[:5]}...")
    if not (np.isfinite(limit) and limit >= 1.0):
        raise ValueError(f"excursion limit must be a finite number >= 1 (the measured span), got {limit!r}")
    errors = np.array([rrse(y, predictions[k], skip) for k in ks])
    return KStepProfile(ks[-1], errors, excursion(predictions, y, skip), float(limit))


@dataclass(frozen=True)
class LagPart:
    """The linear output-lag part y(k) = Σ_i a_i y(k−i) of a polynomial model (module docstring).

    ``coefficients`` (n_y,): a_1..a_{n_y} (0 for a lag without a pure term; empty without any);
    ``eigenvalues`` (n_y,): of its companion matrix.
    """

    coefficients: np.ndarray
    eigenvalues: np.ndarray

    @property
    def spectral_radius(self) -> float:
        """max |eigenvalue| (0 without a lag part)."""
        return float(np.max(np.abs(self.eigenvalues), initial=0.0))

    @property
    def stable(self) -> bool:
        """Spectral radius below 1."""
        return self.spectral_radius < 1.0

    def to_dict(self) -> dict[str, object]:
        """JSON-safe figures (summary.json)."""
        return {
            "coefficients": [float(a) for a in self.coefficients],
            "sum": float(np.sum(self.coefficients)),
            "spectral_radius": self.spectral_radius,
            "stable": self.stable,
        }


def lag_part(output: str, terms: tuple[Term, ...], theta: np.ndarray) -> LagPart:
    """The :class:`LagPart` of the model with ``terms`` (n,), ``theta`` (n,) of ``output``: the terms that are
    exactly y(k−i) (one output factor of power 1, nothing else; sign(Δy), |Δy| factors excluded)."""
    coef: dict[int, float] = {}
    for t, v in zip(terms, np.asarray(theta, dtype=float)):
        if len(t.factors) == 1 and t.factors[0].signal == output and t.factors[0].power == 1:
            coef[t.factors[0].lag] = coef.get(t.factors[0].lag, 0.0) + float(v)
    n = max(coef, default=0)
    a = np.array([coef.get(i, 0.0) for i in range(1, n + 1)])
    return LagPart(a, companion_eigenvalues(a))


def amplification(
    model: PolynomialNARX, U: np.ndarray, y0: np.ndarray, horizon: int = KSTEP_HORIZON, bound: float | None = None
) -> float:
    """The amplification (module docstring) along ``model``'s free run on the inputs ``U`` (N, n_inputs) from the
    outputs ``y0`` (its first max_lag samples are read): max over starts t₀, steps h = 0..``horizon``−1 and unit
    perturbations of one lagged output of |δŷ(t₀ + h)|, at least 1 (a perturbation is its own size at h = 0);
    1 without output lags; inf when the free run passes ``bound`` (None: the simulator's default) or the growth
    passes 10¹² (counted as diverged). Cost: O(horizon · n_y² · N)."""
    run = model.simulate(U, np.asarray(y0, dtype=float)[: model.max_lag], bound=bound)
    if run.diverged:
        return float("inf")
    kernel = SensitivityKernel.from_model(model)
    n_y = kernel.ylag
    if n_y == 0 or not model.terms:
        return 1.0
    a = kernel.lag_partials(np.asarray(model.theta, dtype=float), kernel.input_parts(U), run.y)
    R = a.shape[1]
    lanes = np.arange(R)
    best = 1.0
    for d in range(n_y):  # lane r: the perturbation of ŷ(k − 1 − d) at the start k = max_lag + r
        Z = np.zeros((n_y, R))  # Z[l − 1, r] = δŷ(t − l) of lane r at its current sample t
        Z[d] = 1.0
        for h in range(int(horizon)):
            rows = lanes + h
            live = rows < R
            at = np.minimum(rows, R - 1)
            new = np.einsum("lr,lr->r", a[1:, at], Z) * live
            best = max(best, float(np.max(np.abs(new))))
            if not best <= 1e12:  # also NaN
                return float("inf")
            Z[1:] = Z[:-1].copy()  # the lanes' lagged perturbations move one lag back
            Z[0] = new
    return best


def edge_amplification(
    model: PolynomialNARX,
    U: np.ndarray,
    y: np.ndarray,
    U_stress: np.ndarray,
    horizon: int = KSTEP_HORIZON,
    bound: float | None = None,
) -> float:
    """:func:`amplification` on the stress inputs ``U_stress`` (M, n_inputs) over that on the identification
    inputs ``U`` (N, n_inputs), both free runs from the first outputs of ``y`` (N,) (module docstring); inf when
    either free run passes ``bound``."""
    inside = amplification(model, U, y, horizon, bound)
    return float("inf") if not np.isfinite(inside) else amplification(model, U_stress, y, horizon, bound) / inside
