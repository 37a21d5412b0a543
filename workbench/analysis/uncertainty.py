"""Uncertainty of the paper's analysis (docs/design.md, "Model validation: uncertainty"): the parameter
covariance Σ_θ of a polynomial model carried by the delta method to

- the cluster coefficients Σ_Ω = A θ (A the term-to-cluster incidence): covariance A Σ_θ Aᵀ;
- the equilibria ȳ(x̄) of the bounding structure: G(ȳ, θ) = F(ȳ, x̄; θ) − ȳ = 0 gives, by the implicit
  function theorem, ∂ȳ/∂θ_i = p_i(ȳ, x̄) / (1 − ∂F/∂ȳ), p_i the i-th term at the steady state;
- the ends of the stability domain of a model of the paper's form (eq. (22)): with a = Σ_y and
  b = Σ_(y·m), stability needs |a + b m| < 1, so the ends are m = (±1 − a)/b with gradients
  (−1/b, −(±1 − a)/b²) in (a, b).

Intervals are ±1.96 standard errors (first-order; a parametric bootstrap checks them in the tests).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.analysis.hysteresis import BoundingStructure
from workbench.narx.model import PolynomialNARX
from workbench.narx.output_functions import names_of
from workbench.narx.terms import Cluster
from workbench.narx.uncertainty import Z95, delta_method, standard_errors


def _covariance(model: PolynomialNARX) -> np.ndarray:
    if model.covariance is None:
        raise ValueError("the model carries no parameter covariance")
    return model.covariance


def cluster_incidence(model: PolynomialNARX) -> tuple[list[Cluster], np.ndarray]:
    """The clusters (in :meth:`PolynomialNARX.clusters` order) and A (n_clusters, n_terms), A_ci = 1 when
    term i belongs to cluster c, so Σ = A θ."""
    clusters = list(model.clusters())
    index = {c: j for j, c in enumerate(clusters)}
    A = np.zeros((len(clusters), len(model.terms)))
    for i, t in enumerate(model.terms):
        A[index[t.cluster], i] = 1.0
    return clusters, A


@dataclass(frozen=True)
class ClusterUncertainty:
    """Cluster coefficients ``values`` (c,) with their covariance (c, c) and standard errors."""

    clusters: tuple[Cluster, ...]
    values: np.ndarray
    covariance: np.ndarray

    @property
    def standard_errors(self) -> np.ndarray:
        """The standard errors (c,) of the cluster coefficients: the square roots of the covariance's diagonal."""
        return standard_errors(self.covariance)

    def to_dict(self) -> dict:
        """Per cluster (its name): value, standard error and 95 % interval value ± 1.96 s.e."""
        se = self.standard_errors
        return {
            str(c): {"value": float(v), "se": float(s), "ci95": [float(v - Z95 * s), float(v + Z95 * s)]}
            for c, v, s in zip(self.clusters, self.values, se)
        }


def cluster_uncertainty(model: PolynomialNARX) -> ClusterUncertainty:
    """Σ_Ω with covariance A Σ_θ Aᵀ (module docstring)."""
    clusters, A = cluster_incidence(model)
    return ClusterUncertainty(tuple(clusters), A @ model.theta, delta_method(A, _covariance(model)))


def _static_value(cluster: Cluster, values: dict[str, float]) -> float:
    """A cluster's monomial at steady state (every lag of a signal takes its constant value)."""
    v = 1.0
    for s, p in cluster.powers:
        v *= values[s] ** p
    return v


def equilibrium_gradient(model: PolynomialNARX, y_bar: float, u: np.ndarray, direction: float = 0.0) -> np.ndarray:
    """∂ȳ/∂θ (n,) of the equilibrium ȳ at constant inputs ``u`` (n_inputs,) (implicit function theorem);
    NaN where 1 − ∂F/∂ȳ = 0 (a fold: the equilibrium is not a smooth function of θ there). ``direction``: the
    quasi-static branch of an output-driven model (sign(Δy) = direction, |Δy| = 0; docs/design.md)."""
    values = {**dict(zip(model.inputs, np.asarray(u, dtype=float))), model.output: float(y_bar)}
    sign_name, abs_name = names_of(model.output)
    values.update({sign_name: float(direction), abs_name: 0.0})
    p = np.array([_static_value(t.cluster, values) for t in model.terms])
    dF = 0.0
    for t, th in zip(model.terms, model.theta):
        py = t.cluster.power_of(model.output)
        if py:
            rest = _static_value(t.without([model.output]).cluster, values)
            dF += float(th) * py * float(y_bar) ** (py - 1) * rest
    den = 1.0 - dF
    return p / den if den != 0.0 else np.full(len(model.terms), np.nan)


def equilibrium_standard_errors(model: PolynomialNARX, H: BoundingStructure) -> dict[str, np.ndarray]:
    """Per branch, standard errors (G, R) of the equilibria ``branch.y`` (NaN where there is none).

    ``H`` must come from ``model`` (or a fitted model wrapping it): the columns of the branch points are
    the model's inputs in order.
    """
    C = _covariance(model)
    out = {}
    driven = H.phi_input not in H.input_names  # φ = sign(Δy) of the output: the branch's direction
    for name, br in H.branches.items():
        se = np.full(br.y.shape, np.nan)
        for g, row in enumerate(br.points):
            for r in np.flatnonzero(np.isfinite(br.y[g])):
                grad = equilibrium_gradient(model, br.y[g, r], row, br.phi if driven else 0.0)
                se[g, r] = float(np.sqrt(max(delta_method(grad, C)[0, 0], 0.0)))
        out[name] = se
    return out


def stability_coefficients(model: PolynomialNARX, monomial: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Rows of (a, b) = (Σ_y, Σ_(y·m)) as linear maps of θ: (2, n), for the form of
    :func:`workbench.analysis.hysteresis.stability_interval` (ValueError outside it)."""
    y, mono = model.output, tuple(sorted(monomial))
    if model.ylag > 1:
        raise ValueError("the stability bounds need the output at lag 1 only")
    rows = np.zeros((2, len(model.terms)))
    for i, t in enumerate(model.terms):
        py = t.cluster.power_of(y)
        if py == 0:
            continue
        rest = tuple(sorted(s for s, p in t.cluster.powers if s != y for _ in range(p)))
        if py == 1 and rest == ():
            rows[0, i] = 1.0
        elif py == 1 and rest == mono:
            rows[1, i] = 1.0
        else:
            raise ValueError(f"cluster {t.cluster} is outside the form Σ_y + Σ_(y·{'·'.join(mono)})·m")
    return rows, rows @ model.theta


@dataclass(frozen=True)
class StabilityBounds:
    """The stability domain ``lower`` < m < ``upper`` (m = Π ``monomial``) with standard errors and the
    covariance (2, 2) of the two ends (delta method)."""

    monomial: tuple[str, ...]
    lower: float
    upper: float
    covariance: np.ndarray

    @property
    def se(self) -> tuple[float, float]:
        """The standard errors of the lower and upper end (delta method)."""
        s = standard_errors(self.covariance)
        return float(s[0]), float(s[1])

    def interval(self, end: str) -> tuple[float, float]:
        """The 95 % interval of the ``"lower"`` or ``"upper"`` end."""
        v, s = (self.lower, self.se[0]) if end == "lower" else (self.upper, self.se[1])
        return v - Z95 * s, v + Z95 * s

    def statement(self, names: Sequence[str] | None = None, digits: int = 2) -> str:
        """E.g. "stable for −0.33 ± 0.02 < x̄2x̄3 < 4.21 ± 0.15" (± 1.96 s.e.)."""
        m = "".join(f"{n}̄" if len(n) == 1 else f"{n[0]}̄{n[1:]}" for n in (names or self.monomial))
        s0, s1 = (Z95 * s for s in self.se)
        return (
            f"stable for {self.lower:.{digits}f} ± {s0:.{digits}f} < {m} < {self.upper:.{digits}f} ± {s1:.{digits}f}"
            " (95 %)"
        )

    def to_dict(self) -> dict:
        """The bounds as JSON-ready values: monomial, ends, their standard errors, 95 % intervals and covariance."""
        return {
            "monomial": list(self.monomial),
            "lower": self.lower,
            "upper": self.upper,
            "lower_se": self.se[0],
            "upper_se": self.se[1],
            "lower_ci95": list(self.interval("lower")),
            "upper_ci95": list(self.interval("upper")),
            "covariance": self.covariance.tolist(),
        }


def stability_bounds(model: PolynomialNARX, monomial: Sequence[str]) -> StabilityBounds:
    """Ends of the stability domain |Σ_y + Σ_(y·m) m| < 1 with their delta-method covariance."""
    rows, (a, b) = stability_coefficients(model, monomial)
    if b == 0.0:
        raise ValueError(f"Σ_(y·{'·'.join(monomial)}) is zero: the stability domain has no finite ends")
    ends = np.array([(-1.0 - a) / b, (1.0 - a) / b])
    grads = np.array([[-1.0 / b, -(-1.0 - a) / b**2], [-1.0 / b, -(1.0 - a) / b**2]])  # d end / d(a, b)
    order = np.argsort(ends)
    G = grads[order] @ rows  # (2, n): d end / dθ
    return StabilityBounds(
        tuple(monomial), float(ends[order[0]]), float(ends[order[1]]), delta_method(G, _covariance(model))
    )
