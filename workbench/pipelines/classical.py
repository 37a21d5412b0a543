"""Classical pipeline (Martins & Aguirre 2016, sec. 4.1): ERR ordering of the
full candidate pool (n_y = n_x = ℓ = 3 -> 455 terms), size by an information
criterion (AIC), parameters by extended least squares with noise terms that
are dropped in simulation; optionally refined by simulation-error minimisation (``refine``).
"""

from __future__ import annotations

from typing import Any

from workbench.data import Dataset
from workbench.narx.steps import SelectionSteps
from workbench.pipelines.arrays import ArrayFit
from workbench.pipelines.polynomial import (
    MAX_CANDIDATE_BYTES,
    PolynomialFitted,
    PolynomialPipelineParams,
    full_pool,
    multi_valued_channels,
    select,
    validate_common,
)


class ClassicalPipeline(ArrayFit, PolynomialPipelineParams):
    """ERR + information criterion over the full pool; ELS estimation."""

    def __init__(
        self,
        name: str = "classical",
        ylag: int = 3,
        xlag: Any = 3,
        degree: int = 3,
        n_terms: int = 40,
        criterion: str = "aic",
        rule: str = "min",
        estimator: str = "els",
        n_noise_terms: int = 3,
        noise_degree: int = 1,
        noise_lag: int = 3,
        els_max_iter: int = 20,
        els_tol: float = 1e-6,
        refine: str = "none",
        refine_max_nfev: int = 100,
        refine_ridge: float = 0.0,
        refine_stress: float = 1.5,
        max_candidate_bytes: float = MAX_CANDIDATE_BYTES,
    ) -> None:
        self._store(locals())

    def fit(self, train: Dataset) -> PolynomialFitted:
        validate_common(self.name, self.ylag, self.xlag, self.degree, self.n_terms, self.criterion, self.rule)
        pool = full_pool(train, self.ylag, self.xlag, self.degree, self.max_candidate_bytes, self.name)
        sel = select(pool, self.n_terms, self.criterion, self.rule)
        model, els = self._estimator().fit(sel.chosen_terms, train, pool.start)
        model, refinement = self._refined(model, train)
        steps = SelectionSteps(pool=pool, selection=sel, els=els, refinement=refinement)
        return PolynomialFitted(
            self.name, model, train.input_names, train.output_name, multi_valued_channels(train), steps
        )
