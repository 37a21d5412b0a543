"""Classical pipeline (Martins & Aguirre 2016, sec. 4.1): ERR ordering of the
full candidate pool (n_y = n_x = ℓ = 3 -> 455 terms), size by an information
criterion (AIC), parameters by extended least squares with noise terms that
are dropped in simulation.
"""
from __future__ import annotations

import time
from typing import Any

from workbench.data import Dataset
from workbench.pipelines.polynomial import (
    EstimatorOptions, PolynomialFitted, full_pool, multi_valued_channels, select, validate_common,
)


class ClassicalPipeline:
    """ERR + information criterion over the full pool; ELS estimation."""

    def __init__(self, name: str = "classical", ylag: int = 3, xlag: Any = 3, degree: int = 3,
                 n_terms: int = 40, criterion: str = "aic", rule: str = "min", estimator: str = "els",
                 n_noise_terms: int = 5, noise_degree: int = 1, noise_lag: int = 3,
                 els_max_iter: int = 20, els_tol: float = 1e-6) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.degree = degree
        self.n_terms = n_terms
        self.criterion = criterion
        self.rule = rule
        self.estimator = estimator
        self.n_noise_terms = n_noise_terms
        self.noise_degree = noise_degree
        self.noise_lag = noise_lag
        self.els_max_iter = els_max_iter
        self.els_tol = els_tol

    def _estimator(self) -> EstimatorOptions:
        return EstimatorOptions(self.estimator, self.n_noise_terms, self.noise_degree, self.noise_lag,
                                self.els_max_iter, self.els_tol)

    def fit(self, train: Dataset) -> PolynomialFitted:
        validate_common(self.name, self.ylag, self.xlag, self.degree, self.n_terms, self.criterion, self.rule)
        t0 = time.perf_counter()
        pool = full_pool(train, self.ylag, self.xlag, self.degree)
        sel = select(pool, self.n_terms, self.criterion, self.rule)
        model, els = self._estimator().fit(sel.chosen_terms, train, pool.start)
        steps = {"pool": pool, "selection": sel, "els": els, "fit_seconds": time.perf_counter() - t0}
        return PolynomialFitted(self.name, model, train.input_names, train.output_name,
                                multi_valued_channels(train), steps)
