"""Term clusters and cluster-coefficient evolution (Aguirre & Billings 1995;
Martins & Aguirre 2016, sec. 4.2).

A cluster Ω collects the terms with the same signals and powers; its
coefficient Σ_Ω is the sum of their parameters. Inserting terms in ERR order
and re-estimating every nested model gives each cluster's coefficient
history; a cluster whose coefficient tends to zero or changes sign as terms
are added is *spurious*.

The term-cluster rule as a structure selection (:func:`cluster_selection`, the cluster pipeline's
``selection`` part, ``workbench.pipelines.parts.ClusterSelection``):

1. ERR ordering of the full candidate pool;
2. cluster-coefficient evolution over the nested models 1..n_order;
3. spurious clusters (coefficient tends to zero or changes sign) are removed;
4. the pool is restricted to the unit-delayed regressors of the genuine clusters (``lags: unit``, the
   paper's choice) or to every lag of them up to ylag/xlag (``lags: all``, for higher-order dynamics);
5. the model size is chosen by an information criterion on that pool.

A multi-valued input that is exactly ±1 on the record (sign(v) without zeros) obeys sign² ≡ 1, so
Ω_{x2 x3²} is the cluster Ω_{x2}: clusters are reduced canonically before they are judged and the
reduction is kept (``sign_reduction``).
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from itertools import combinations_with_replacement, product
from typing import Any

import numpy as np

from workbench.narx.frols import SelectionResult, err_ordering
from workbench.narx.model import PolynomialNARX
from workbench.narx.output_functions import names_of
from workbench.narx.pool import CandidatePool, PoolSpec, build_pool
from workbench.narx.terms import Cluster, Factor, Term


def cluster_coefficients(
    terms: Sequence[Term], theta: Sequence[float], pm1: Sequence[str] = ()
) -> dict[Cluster, float]:
    """Σ_Ω for every cluster present in ``terms`` (parameters ``theta``).

    ``pm1``: ±1 signals whose powers are reduced mod 2 first (:func:`sign_reduce_cluster`).
    """
    out: dict[Cluster, float] = defaultdict(float)
    for t, v in zip(terms, theta):
        out[sign_reduce_cluster(t.cluster, pm1) if pm1 else t.cluster] += float(v)
    return dict(out)


def clusters_of(terms: Sequence[Term], pm1: Sequence[str] = ()) -> list[Cluster]:
    """Distinct clusters of ``terms`` (reduced for the ±1 signals ``pm1``), sorted by degree then name."""
    return sorted(
        {sign_reduce_cluster(t.cluster, pm1) if pm1 else t.cluster for t in terms}, key=lambda c: (c.degree, str(c))
    )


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
        """The clusters judged genuine, in evaluation order."""
        return tuple(c for c in self.clusters if self.verdicts[c] == "genuine")

    @property
    def spurious(self) -> tuple[Cluster, ...]:
        """The clusters judged spurious, in evaluation order."""
        return tuple(c for c in self.clusters if self.verdicts[c].startswith("spurious"))


def classify(series: np.ndarray, zero_rtol: float, sign_rtol: float, scale: float = 1.0, zero_atol: float = 0.0) -> str:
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


def cluster_evolution(
    selection: SelectionResult,
    *,
    n_max: int | None = None,
    zero_rtol: float = 0.1,
    sign_rtol: float = 0.05,
    zero_atol: float = 0.0,
    scales: Mapping[Cluster, float] | None = None,
    pool: Sequence[Term] = (),
    pm1: Sequence[str] = (),
) -> ClusterEvolution:
    """Re-estimate the nested models 1..n_max of ``selection`` and classify clusters.

    Parameters of each nested model come from the FROLS triangular factor
    (exact least squares, O(n²) each). Clusters of ``pool`` that never enter
    the ordering are reported as "absent". ``scales`` (cluster -> RMS ratio,
    see :func:`classify`) enable the absolute ``zero_atol`` test. ``pm1``: ±1 signals (sign² ≡ 1):
    clusters are reduced (:func:`sign_reduce_cluster`), so Ω_{x2 x3^2} counts as Ω_{x2}.
    """
    n = len(selection.indices) if n_max is None else min(n_max, len(selection.indices))
    if n < 1:
        raise ValueError("the selection holds no terms")
    terms = selection.terms[:n]
    cl = clusters_of(terms, pm1)
    col = {c: i for i, c in enumerate(cl)}
    hist = np.full((n, len(cl)), np.nan)
    for size in range(1, n + 1):
        th = selection.nested_parameters(size)
        for c, v in cluster_coefficients(terms[:size], th, pm1).items():
            hist[size - 1, col[c]] = v
    sc = dict(scales or {})
    verdicts = {
        c: classify(hist[:, col[c]], zero_rtol, sign_rtol, sc.get(c, 1.0), zero_atol if scales else 0.0) for c in cl
    }
    everything = clusters_of(list(pool), pm1) if pool else cl
    for c in everything:
        verdicts.setdefault(c, "absent")
    return ClusterEvolution(
        np.arange(1, n + 1), tuple(cl), hist, verdicts, zero_rtol, sign_rtol, zero_atol, tuple(everything)
    )


def unit_delayed_terms(clusters: Sequence[Cluster]) -> list[Term]:
    """One unit-delayed term per cluster: Ω_{y x2 x3} -> y(k-1)*x2(k-1)*x3(k-1); Ω_0 -> 1."""
    return [Term(tuple(Factor(s, 1, p) for s, p in c.powers)) for c in clusters]


def _lag_list(spec: int | Sequence[int], what: str) -> list[int]:
    """``3`` -> [1, 2, 3]; ``[1, 3]`` -> [1, 3] (distinct lags >= 1)."""
    if isinstance(spec, bool):
        raise ValueError(f"{what}: lag must be an int or a list of ints, got {spec!r}")
    if isinstance(spec, (int, np.integer)):
        if spec < 1:
            raise ValueError(f"{what}: maximum lag must be >= 1, got {spec}")
        return list(range(1, int(spec) + 1))
    lags = sorted(int(v) for v in spec)
    if not lags or any(v < 1 for v in lags) or len(set(lags)) != len(lags):
        raise ValueError(f"{what}: lags must be distinct integers >= 1, got {list(spec)!r}")
    return lags


def lagged_terms(
    clusters: Sequence[Cluster],
    ylag: int | Sequence[int],
    xlag: int | Sequence[int] | Mapping[str, int | Sequence[int]],
    output: str = "y",
    output_lags: int | Sequence[int] = 1,
) -> list[Term]:
    """Every term of ``clusters`` with lags up to ``ylag`` (output) / ``xlag`` (inputs).

    For Ω_{y x2} and ylag = xlag = 2: y(k-1)x2(k-1), y(k-1)x2(k-2), y(k-2)x2(k-1), y(k-2)x2(k-2).
    ``xlag``: one spec for every input or a mapping input -> spec; a spec is a maximum lag or a
    list of lags; ``output_lags``: the lags of the output's increments (sign_dy, abs_dy; docs/design.md,
    "Output-driven hysteresis"). These are exactly the terms of the candidate pool
    (:func:`~workbench.narx.candidates.candidate_terms` with the same lags) whose cluster is in
    ``clusters``. Order: by cluster as given, the unit-delayed term first, then by lags.
    """
    out: list[Term] = []
    seen: set[Term] = set()
    for c in clusters:
        per_signal: list[list[tuple[Factor, ...]]] = []
        for s, p in c.powers:
            if s == output:
                lags = _lag_list(ylag, f"ylag of {s!r}")
            elif s in names_of(output):
                lags = _lag_list(output_lags, f"output_functions.lags of {s!r}")
            elif isinstance(xlag, Mapping):
                if s not in xlag:
                    raise ValueError(f"xlag has no entry for input {s!r} of cluster {c}; given {sorted(xlag)}")
                lags = _lag_list(xlag[s], f"xlag of {s!r}")
            else:
                lags = _lag_list(xlag, f"xlag of {s!r}")
            per_signal.append(
                [tuple(Factor(s, lag) for lag in combo) for combo in combinations_with_replacement(lags, p)]
            )
        combos = [Term(tuple(f for part in parts for f in part)) for parts in product(*per_signal)]
        combos.sort(key=lambda t: (not t.unit_delayed, tuple(f.lag for f in t.factors)))
        for t in combos:
            if t not in seen:
                seen.add(t)
                out.append(t)
    return out


# -- multi-valued ±1 inputs: sign² ≡ 1 ----------------------------------------------------------


def check_plus_minus_one(signals: Mapping[str, np.ndarray], names: Sequence[str]) -> None:
    """ValueError unless every signal in ``names`` takes only the values -1 and +1.

    sign(0) = 0 (a flat step of the velocity) breaks sign² ≡ 1, so such a signal must not be
    reduced (see tests/reliability/test_numerical_edges.py).
    """
    for name in names:
        if name not in signals:
            raise ValueError(f"declared ±1 signal {name!r} is not among the signals {sorted(signals)}")
        v = np.asarray(signals[name], dtype=float)
        bad = np.flatnonzero(np.abs(v) != 1.0)
        if bad.size:
            raise ValueError(
                f"signal {name!r} is declared ±1 but has the value {float(v[bad[0]])!r} at row {bad[0]} "
                f"({bad.size} such samples); sign² ≡ 1 does not hold"
            )


def plus_minus_one_signals(signals: Mapping[str, np.ndarray]) -> tuple[str, ...]:
    """Names of the signals whose every value is exactly -1 or +1."""
    return tuple(n for n, v in signals.items() if np.all(np.abs(np.asarray(v, dtype=float)) == 1.0))


def sign_reduce_term(term: Term, pm1: Sequence[str]) -> Term:
    """The term with s(k-j)^p -> 1 (p even) or s(k-j) (p odd) for every ±1 signal s in ``pm1``.

    x2(k-1)*x3(k-1)^2 -> x2(k-1); x3(k-1)^3 -> x3(k-1); x3(k-1)*x3(k-2) is kept (different lags).
    """
    keep = set(pm1)
    fs = []
    for f in term.factors:
        if f.signal in keep:
            if f.power % 2:
                fs.append(Factor(f.signal, f.lag, 1))
        else:
            fs.append(f)
    return Term(tuple(fs))


def sign_reduce_cluster(cluster: Cluster, pm1: Sequence[str]) -> Cluster:
    """Ω with every ±1 signal's power reduced mod 2 (steady state: s̄² = 1): Ω_{x2 x3^2} -> Ω_{x2}."""
    keep = set(pm1)
    return Cluster(tuple((s, p if s not in keep else 1) for s, p in cluster.powers if s not in keep or p % 2))


@dataclass(frozen=True)
class SignReduction:
    """Canonical terms/clusters under s² ≡ 1 for the ±1 signals ``pm1``.

    ``kept``: the reduced items, duplicates merged (first occurrence's position); ``mapping``:
    (original, reduced) for every item that changed; ``merged``: (original, representative) for
    every item that became equal to another kept one (the simplest form is kept).
    """

    pm1: tuple[str, ...]
    kept: tuple[Term, ...] | tuple[Cluster, ...]
    mapping: tuple[tuple[Any, Any], ...]
    merged: tuple[tuple[Any, Any], ...]

    def to_dict(self) -> dict[str, Any]:
        """``{pm1, mapping: [[cluster, representative], ...]}`` (JSON-safe)."""
        return {
            "pm1": list(self.pm1),
            "kept": [str(k) for k in self.kept],
            "mapping": [[str(a), str(b)] for a, b in self.mapping],
            "merged": [[str(a), str(b)] for a, b in self.merged],
        }


def _reduce(items: Sequence[Any], pm1: Sequence[str], fn) -> SignReduction:
    kept: list[Any] = []
    where: dict[Any, int] = {}
    mapping, merged = [], []
    for it in items:
        red = fn(it, pm1)
        if red != it:
            mapping.append((it, red))
        if red in where:
            merged.append((it, red))
        else:
            where[red] = len(kept)
            kept.append(red)
    return SignReduction(tuple(pm1), tuple(kept), tuple(mapping), tuple(merged))


def reduce_terms(terms: Sequence[Term], pm1: Sequence[str]) -> SignReduction:
    """:func:`sign_reduce_term` over ``terms``, duplicates merged (order of first occurrence)."""
    return _reduce(terms, pm1, sign_reduce_term)


def reduce_clusters(clusters: Sequence[Cluster], pm1: Sequence[str]) -> SignReduction:
    """:func:`sign_reduce_cluster` over ``clusters``: {Ω_x2, Ω_{x2 x3^2}} -> {Ω_x2}."""
    return _reduce(clusters, pm1, sign_reduce_cluster)


def reduce_model(model: PolynomialNARX, pm1: Sequence[str]) -> tuple[PolynomialNARX, SignReduction]:
    """A PolynomialNARX with its (process and noise) terms reduced, parameters of merged terms summed.

    Exact on data where every signal of ``pm1`` is ±1 (check with :func:`check_plus_minus_one`).
    """

    def merge(terms: Sequence[Term], theta: Sequence[float]) -> tuple[list[Term], list[float]]:
        acc: dict[Term, float] = {}
        for t, v in zip(terms, theta):
            r = sign_reduce_term(t, pm1)
            acc[r] = acc.get(r, 0.0) + float(v)
        return list(acc), list(acc.values())

    unknown = set(pm1) - set(model.inputs)
    if unknown:
        raise ValueError(f"±1 signals {sorted(unknown)} are not inputs of the model {list(model.inputs)}")
    t, th = merge(model.terms, model.theta)
    nt, nth = merge(model.noise_terms, model.noise_theta)
    keep = [i for i, x in enumerate(nt) if model.residual in x.signals]
    reduced = PolynomialNARX(
        model.output, model.inputs, t, th, [nt[i] for i in keep], [nth[i] for i in keep], model.residual
    )
    return reduced, reduce_terms(list(model.terms) + list(model.noise_terms), pm1)


# -- the term-cluster rule as a structure selection (module docstring, steps 1-5) -------------------------------


class NoGenuineCluster(ValueError):
    """The cluster rule judged every evaluated cluster spurious: there is no pool to size a model on."""


@dataclass(frozen=True)
class ClusterSelectionResult:
    """Outcome of :func:`cluster_selection`, every step's record.

    ``ordering``: the ERR ordering of the full pool over which the cluster coefficients evolve; ``evolution``:
    the clusters' coefficients and verdicts along it; ``reduced_pool``: the genuine clusters' regressors;
    ``selection``: the ERR ordering of that pool, sized by the criterion; ``sign_reduction``: the clusters of
    ``ordering`` merged under s² ≡ 1 for the ±1 inputs (None without such an input).
    """

    ordering: SelectionResult
    evolution: ClusterEvolution
    reduced_pool: CandidatePool
    selection: SelectionResult
    sign_reduction: SignReduction | None


def largest_lag(spec: Any) -> int:
    """The largest lag of a per-input lag specification: an int, a list (one per input) or a mapping
    (``{"min": a, "max": b}``, or input -> spec); an empty list counts as 1."""
    if isinstance(spec, Mapping):
        return max(largest_lag(v) for v in spec.values())
    if isinstance(spec, (list, tuple)):
        return max(largest_lag(v) for v in spec) if spec else 1
    return int(spec)


def plus_minus_one_inputs(
    pool: CandidatePool, signals: Mapping[str, np.ndarray], multi_valued: Sequence[str]
) -> tuple[str, ...]:
    """The inputs among ``multi_valued`` that are exactly ±1 on the pool's rows (``signals`` from ``pool.start``)."""
    rows = {name: np.asarray(v)[pool.start :] for name, v in signals.items()}
    return tuple(name for name in plus_minus_one_signals(rows) if name in multi_valued)


def scaled_cluster_evolution(
    ordering: SelectionResult,
    pool: CandidatePool,
    signals: Mapping[str, np.ndarray],
    pm1: Sequence[str],
    *,
    zero_rtol: float,
    sign_rtol: float,
    zero_atol: float,
) -> ClusterEvolution:
    """:func:`cluster_evolution` over ``ordering`` (steps 2-3), each cluster's coefficient scaled by the RMS of
    its unit-delayed regressor on ``signals`` over the RMS of the pool's target (for ``zero_atol``)."""
    evolution_clusters = clusters_of(ordering.terms, pm1)
    units = build_pool(unit_delayed_terms(evolution_clusters), signals, start=pool.start)
    rms_y = float(np.sqrt(np.mean(pool.target**2)))
    scales = {t.cluster: float(np.sqrt(np.mean(units.P[:, j] ** 2))) / rms_y for j, t in enumerate(units.terms)}
    return cluster_evolution(
        ordering,
        zero_rtol=zero_rtol,
        sign_rtol=sign_rtol,
        zero_atol=zero_atol,
        scales=scales,
        pool=pool.terms,
        pm1=pm1,
    )


def genuine_pool(
    genuine: Sequence[Cluster], signals: Mapping[str, np.ndarray], start: int, lags: str, spec: PoolSpec
) -> CandidatePool:
    """The pool of the ``genuine`` clusters' regressors from sample ``start`` (step 4): ``lags`` ``unit``, their
    unit-delayed terms; ``all``, every lag up to the pool's ``spec.ylag`` and (the largest of) ``spec.xlag``."""
    if lags == "unit":
        terms = unit_delayed_terms(genuine)
    else:
        xlag = spec.xlag if not isinstance(spec.xlag, (list, tuple, dict)) else largest_lag(spec.xlag)
        terms = lagged_terms(genuine, spec.ylag, xlag, output_lags=list(spec.output_lags))
    return build_pool(terms, signals, start=start)


def cluster_selection(
    pool: CandidatePool,
    signals: Mapping[str, np.ndarray],
    spec: PoolSpec,
    *,
    n_order: int,
    zero_rtol: float,
    sign_rtol: float,
    zero_atol: float,
    criterion: str,
    rule: str,
    lags: str,
) -> ClusterSelectionResult:
    """The term-cluster rule (module docstring, steps 1-5) on the candidate ``pool`` built on ``signals``
    (name -> (N,)) as ``spec`` says: the ERR ordering of ``n_order`` terms, the clusters judged along it
    (``zero_rtol``, ``sign_rtol``, ``zero_atol`` of :func:`classify`), the genuine ones' pool (``lags``
    ``unit`` or ``all``) ordered by ERR and sized by ``criterion`` read with ``rule``. No genuine cluster ->
    :class:`NoGenuineCluster`."""
    ordering = err_ordering(pool, n_order, criterion, rule)
    pm1 = plus_minus_one_inputs(pool, signals, spec.multi_valued)
    evolution = scaled_cluster_evolution(
        ordering, pool, signals, pm1, zero_rtol=zero_rtol, sign_rtol=sign_rtol, zero_atol=zero_atol
    )
    if not evolution.genuine:
        raise NoGenuineCluster(
            f"no genuine cluster among {len(evolution.clusters)} evaluated; "
            f"loosen selection.zero_rtol/sign_rtol or raise selection.n_order"
        )
    reduced = genuine_pool(evolution.genuine, signals, pool.start, lags, spec)
    final = err_ordering(reduced, len(reduced.terms), criterion, rule)
    reduction = reduce_clusters(clusters_of(ordering.terms), pm1) if pm1 else None
    return ClusterSelectionResult(
        ordering=ordering, evolution=evolution, reduced_pool=reduced, selection=final, sign_reduction=reduction
    )
