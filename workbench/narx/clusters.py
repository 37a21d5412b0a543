"""Term clusters and cluster-coefficient evolution (Aguirre & Billings 1995;
Martins & Aguirre 2016, sec. 4.2).

A cluster Ω collects the terms with the same signals and powers; its
coefficient Σ_Ω is the sum of their parameters. Inserting terms in ERR order
and re-estimating every nested model gives each cluster's coefficient
history; a cluster whose coefficient tends to zero or changes sign as terms
are added is *spurious*.
"""
from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import numpy as np

from workbench.narx.frols import SelectionResult
from workbench.narx.terms import Cluster, Factor, Term


def cluster_coefficients(terms: Sequence[Term], theta: Sequence[float]) -> dict[Cluster, float]:
    """Σ_Ω for every cluster present in ``terms`` (parameters ``theta``)."""
    out: dict[Cluster, float] = defaultdict(float)
    for t, v in zip(terms, theta):
        out[t.cluster] += float(v)
    return dict(out)


def clusters_of(terms: Sequence[Term]) -> list[Cluster]:
    """Distinct clusters of ``terms``, sorted by degree then name."""
    return sorted({t.cluster for t in terms}, key=lambda c: (c.degree, str(c)))


@dataclass(frozen=True)
class ClusterEvolution:
    """Cluster coefficients over the nested models of an ERR ordering.

    ``sizes`` (n,) = 1..n; ``clusters`` (c,); ``history`` (n, c): Σ_Ω of the
    model with the first ``sizes[i]`` terms (NaN before Ω's first term enters);
    ``verdicts`` cluster -> "genuine" | "spurious: <reason>" | "absent";
    thresholds as used.
    """

    sizes: np.ndarray
    clusters: tuple[Cluster, ...]
    history: np.ndarray
    verdicts: dict[Cluster, str]
    zero_rtol: float
    sign_rtol: float
    zero_atol: float = 0.0
    all_clusters: tuple[Cluster, ...] = field(default=())

    @property
    def genuine(self) -> tuple[Cluster, ...]:
        return tuple(c for c in self.clusters if self.verdicts[c] == "genuine")

    @property
    def spurious(self) -> tuple[Cluster, ...]:
        return tuple(c for c in self.clusters if self.verdicts[c].startswith("spurious"))


def classify(series: np.ndarray, zero_rtol: float, sign_rtol: float,
             scale: float = 1.0, zero_atol: float = 0.0) -> str:
    """Verdict for one coefficient history (NaN before the cluster enters).

    Spurious if it tends to zero: the final |Σ| < ``zero_rtol``·max|Σ|, or
    the final contribution |Σ|·``scale`` < ``zero_atol`` (``scale`` = RMS of
    the cluster's unit-delayed regressor / RMS of the output, so the
    contribution is the cluster's share of the output); or if, at some size
    where |Σ| > ``sign_rtol``·max|Σ|, its sign differs from the final sign
    (changes sign as terms are added).
    """
    s = series[np.isfinite(series)]
    if s.size == 0:
        return "absent"
    peak = float(np.max(np.abs(s)))
    final = float(s[-1])
    if peak == 0.0 or abs(final) < zero_rtol * peak:
        return f"spurious: tends to zero (final {final:.3g}, peak {peak:.3g})"
    if abs(final) * scale < zero_atol:
        return f"spurious: tends to zero (contribution {abs(final) * scale:.3g} < {zero_atol:g} of the output RMS)"
    big = np.abs(s) > sign_rtol * peak
    if np.any(np.sign(s[big]) != np.sign(final)):
        return "spurious: changes sign"
    return "genuine"


def cluster_evolution(selection: SelectionResult, *, n_max: int | None = None,
                      zero_rtol: float = 0.1, sign_rtol: float = 0.05, zero_atol: float = 0.0,
                      scales: Mapping[Cluster, float] | None = None,
                      pool: Sequence[Term] = ()) -> ClusterEvolution:
    """Re-estimate the nested models 1..n_max of ``selection`` and classify clusters.

    Parameters of each nested model come from the FROLS triangular factor
    (exact least squares, O(n²) each). Clusters of ``pool`` that never enter
    the ordering are reported as "absent". ``scales`` (cluster -> RMS ratio,
    see :func:`classify`) enable the absolute ``zero_atol`` test.
    """
    n = len(selection.indices) if n_max is None else min(n_max, len(selection.indices))
    if n < 1:
        raise ValueError("the selection holds no terms")
    terms = selection.terms[:n]
    cl = clusters_of(terms)
    col = {c: i for i, c in enumerate(cl)}
    hist = np.full((n, len(cl)), np.nan)
    for size in range(1, n + 1):
        th = selection.nested_parameters(size)
        for c, v in cluster_coefficients(terms[:size], th).items():
            hist[size - 1, col[c]] = v
    sc = dict(scales or {})
    verdicts = {c: classify(hist[:, col[c]], zero_rtol, sign_rtol, sc.get(c, 1.0), zero_atol if scales else 0.0)
                for c in cl}
    everything = clusters_of(list(pool)) if pool else cl
    for c in everything:
        verdicts.setdefault(c, "absent")
    return ClusterEvolution(np.arange(1, n + 1), tuple(cl), hist, verdicts, zero_rtol, sign_rtol,
                            zero_atol, tuple(everything))


def unit_delayed_terms(clusters: Sequence[Cluster]) -> list[Term]:
    """One unit-delayed term per cluster: Ω_{y x2 x3} -> y(k-1)*x2(k-1)*x3(k-1); Ω_0 -> 1."""
    return [Term(tuple(Factor(s, 1, p) for s, p in c.powers)) for c in clusters]
