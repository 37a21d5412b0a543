"""Term-cluster-based pipeline (Martins & Aguirre 2016, sec. 4.2).

1. ERR ordering of the full candidate pool;
2. cluster-coefficient evolution over the nested models 1..n_order;
3. spurious clusters (coefficient tends to zero or changes sign) are removed;
4. the pool is restricted to the unit-delayed regressors of the genuine clusters;
5. the model size is chosen by an information criterion on that pool;
6. parameters by extended least squares.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from workbench.data import Dataset
from workbench.narx.pool import build_pool
from workbench.narx.steps import SelectionSteps
from workbench.narx.clusters import cluster_evolution, clusters_of, unit_delayed_terms
from workbench.pipelines.polynomial import (
    MAX_CANDIDATE_BYTES, PolynomialFitted, PolynomialPipelineParams, full_pool, multi_valued_channels, narx_signals,
    select, validate_common,
)


class ClusterPipeline(PolynomialPipelineParams):
    """Cluster-based structure selection; every intermediate result is kept in ``steps``."""

    def __init__(self, name: str = "cluster", ylag: int = 3, xlag: Any = 3, degree: int = 3,
                 n_order: int = 30, zero_rtol: float = 0.1, sign_rtol: float = 0.05, zero_atol: float = 0.02,
                 criterion: str = "aic", rule: str = "min", estimator: str = "els",
                 n_noise_terms: int = 5, noise_degree: int = 1, noise_lag: int = 3,
                 els_max_iter: int = 20, els_tol: float = 1e-6,
                 max_candidate_bytes: float = MAX_CANDIDATE_BYTES) -> None:
        self._store(locals())

    def fit(self, train: Dataset) -> PolynomialFitted:
        validate_common(self.name, self.ylag, self.xlag, self.degree, self.n_order, self.criterion, self.rule)
        for key in ("zero_rtol", "sign_rtol", "zero_atol"):
            v = getattr(self, key)
            if not 0.0 <= v < 1.0:
                raise ValueError(f"{self.name}: {key} must be in [0, 1), got {v!r}")
        pool = full_pool(train, self.ylag, self.xlag, self.degree, self.max_candidate_bytes, self.name)
        ordering = select(pool, self.n_order, self.criterion, self.rule)
        signals = narx_signals(train)
        evolution_clusters = clusters_of(ordering.terms)
        units = build_pool(unit_delayed_terms(evolution_clusters), signals, start=pool.start)
        rms_y = float(np.sqrt(np.mean(pool.target ** 2)))
        scales = {t.cluster: float(np.sqrt(np.mean(units.P[:, j] ** 2))) / rms_y for j, t in enumerate(units.terms)}
        evolution = cluster_evolution(ordering, zero_rtol=self.zero_rtol, sign_rtol=self.sign_rtol,
                                      zero_atol=self.zero_atol, scales=scales, pool=pool.terms)
        genuine = evolution.genuine
        if not genuine:
            raise ValueError(f"{self.name}: no genuine cluster among {len(evolution.clusters)} evaluated; "
                             f"loosen zero_rtol/sign_rtol or raise n_order")
        reduced = build_pool(unit_delayed_terms(genuine), signals, start=pool.start)
        final = select(reduced, len(reduced.terms), self.criterion, self.rule)
        model, els = self._estimator().fit(final.chosen_terms, train, pool.start)
        steps = SelectionSteps(pool=pool, ordering=ordering, evolution=evolution, reduced_pool=reduced,
                               selection=final, els=els)
        return PolynomialFitted(self.name, model, train.input_names, train.output_name,
                                multi_valued_channels(train), steps)
