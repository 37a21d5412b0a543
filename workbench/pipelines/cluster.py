"""Term-cluster-based pipeline (Martins & Aguirre 2016, sec. 4.2).

1. ERR ordering of the full candidate pool;
2. cluster-coefficient evolution over the nested models 1..n_order;
3. spurious clusters (coefficient tends to zero or changes sign) are removed;
4. the pool is restricted to the unit-delayed regressors of the genuine clusters (``lags: unit``, the
   paper's choice) or to every lag of them up to ylag/xlag (``lags: all``, for higher-order dynamics);
5. the model size is chosen by an information criterion on that pool;
6. parameters by extended least squares; optionally refined by simulation-error minimisation.

A multi-valued input that is exactly ±1 on the identification record (sign(v) without zeros) obeys
sign² ≡ 1, so Ω_{x2 x3²} is the cluster Ω_{x2}: clusters are reduced canonically before they are judged
and the reduction is kept in ``steps.sign_reduction``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.data import Dataset
from workbench.narx.clusters import (
    cluster_evolution,
    clusters_of,
    lagged_terms,
    plus_minus_one_signals,
    reduce_clusters,
    unit_delayed_terms,
)
from workbench.narx.pool import build_pool
from workbench.narx.steps import SelectionSteps
from workbench.pipelines.arrays import ArrayFit
from workbench.pipelines.polynomial import (
    MAX_CANDIDATE_BYTES,
    PolynomialFitted,
    PolynomialPipelineParams,
    aliases,
    full_pool,
    multi_valued_channels,
    narx_signals,
    select,
    validate_common,
)

LAGS = ("unit", "all")


def max_lag(spec: Any) -> int:
    """The largest lag of a per-input lag specification (``lags: all`` uses it for every input)."""
    if isinstance(spec, dict):
        return max(max_lag(v) for v in spec.values())
    if isinstance(spec, (list, tuple)):
        return max(max_lag(v) for v in spec) if spec else 1
    return int(spec)


class ClusterPipeline(ArrayFit, PolynomialPipelineParams):
    """Cluster-based structure selection; every intermediate result is kept in ``steps``."""

    def __init__(
        self,
        name: str = "cluster",
        ylag: int = 3,
        xlag: Any = 3,
        degree: int = 3,
        n_order: int = 30,
        zero_rtol: float = 0.1,
        sign_rtol: float = 0.05,
        zero_atol: float = 0.02,
        criterion: str = "aic",
        rule: str = "min",
        estimator: str = "els",
        n_noise_terms: int = 3,
        noise_degree: int = 1,
        noise_lag: int = 3,
        els_max_iter: int = 20,
        els_tol: float = 1e-6,
        lags: str = "unit",
        refine: str = "simulation",
        refine_max_nfev: int = 100,
        refine_ridge: float = 0.0,
        refine_stress: float = 1.5,
        max_candidate_bytes: float = MAX_CANDIDATE_BYTES,
    ) -> None:
        self._store(locals())

    def fit(self, train: Dataset) -> PolynomialFitted:
        validate_common(self.name, self.ylag, self.xlag, self.degree, self.n_order, self.criterion, self.rule)
        for key in ("zero_rtol", "sign_rtol", "zero_atol"):
            v = getattr(self, key)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{self.name}: {key} must be in [0, 1), got {v!r}")
        if self.lags not in LAGS:
            raise ValueError(f"{self.name}: unknown lags {self.lags!r}; allowed: {list(LAGS)}")
        pool = full_pool(train, self.ylag, self.xlag, self.degree, self.max_candidate_bytes, self.name)
        ordering = select(pool, self.n_order, self.criterion, self.rule)
        signals = narx_signals(train)
        multi = {aliases(train)[c] for c in multi_valued_channels(train)}
        pm1 = tuple(s for s in plus_minus_one_signals({k: v[pool.start :] for k, v in signals.items()}) if s in multi)
        evolution_clusters = clusters_of(ordering.terms, pm1)
        units = build_pool(unit_delayed_terms(evolution_clusters), signals, start=pool.start)
        rms_y = float(np.sqrt(np.mean(pool.target**2)))
        scales = {t.cluster: float(np.sqrt(np.mean(units.P[:, j] ** 2))) / rms_y for j, t in enumerate(units.terms)}
        evolution = cluster_evolution(
            ordering,
            zero_rtol=self.zero_rtol,
            sign_rtol=self.sign_rtol,
            zero_atol=self.zero_atol,
            scales=scales,
            pool=pool.terms,
            pm1=pm1,
        )
        reduction = reduce_clusters(clusters_of(ordering.terms), pm1) if pm1 else None
        genuine = evolution.genuine
        if not genuine:
            raise ValueError(
                f"{self.name}: no genuine cluster among {len(evolution.clusters)} evaluated; "
                f"loosen zero_rtol/sign_rtol or raise n_order"
            )
        terms = (
            unit_delayed_terms(genuine)
            if self.lags == "unit"
            else lagged_terms(
                genuine, self.ylag, self.xlag if not isinstance(self.xlag, (list, tuple, dict)) else max_lag(self.xlag)
            )
        )
        reduced = build_pool(terms, signals, start=pool.start)
        final = select(reduced, len(reduced.terms), self.criterion, self.rule)
        model, els = self._estimator().fit(final.chosen_terms, train, pool.start)
        model, refinement = self._refined(model, train)
        steps = SelectionSteps(
            pool=pool,
            ordering=ordering,
            evolution=evolution,
            reduced_pool=reduced,
            selection=final,
            els=els,
            sign_reduction=reduction,
            refinement=refinement,
        )
        return PolynomialFitted(
            self.name, model, train.input_names, train.output_name, multi_valued_channels(train), steps
        )
