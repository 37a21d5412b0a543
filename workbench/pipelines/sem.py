"""Simulation-error selection pipeline (Piroddi & Spinelli 2003; docs/design.md, "Simulation-error methods").

1. the candidate pool (ylag, xlag, degree), identical columns removed;
2. the candidates pre-ranked by ERR (one-step FROLS), the top ``prerank`` kept;
3. the term set grown by the free-run (simulation) error of each candidate model, terms pruned when their
   removal does not raise the criterion; sized by an information criterion on the simulation error (and
   ``srr_tol``: stop when the best addition lowers the simulation error by less than that share of the
   output power);
4. optionally, the chosen model's parameters refined by simulation-error minimisation (``refine``).

Every step is in ``steps.sem`` (its history: terms added/pruned with the simulation error of each step).
"""

from __future__ import annotations

from typing import Any

from workbench.core.dataset import Dataset
from workbench.narx.candidates import candidate_terms
from workbench.narx.pool import OUTPUT
from workbench.narx.sem import sem_select
from workbench.narx.steps import SelectionSteps
from workbench.pipelines.arrays import ArrayFit
from workbench.pipelines.polynomial import (
    PolynomialFitted,
    PolynomialPipelineParams,
    aliases,
    multi_valued_channels,
    narx_signals,
    validate_common,
)


class SEMPipeline(ArrayFit, PolynomialPipelineParams):
    """Simulation-error structure selection over the candidate pool; LS parameters, optional refinement.

    Args:
        ylag, xlag, degree: the candidate pool (as the other polynomial pipelines).
        n_max: largest model size. prerank: candidates kept after the ERR ranking.
        criterion: ``aic`` | ``bic`` | ``aicc`` on the simulation-error variance.
        srr_tol: stop growing when the best addition's simulation-error reduction ratio is below it (0: grow
            to ``n_max``, the criterion sizes the model).
        refine / refine_max_nfev / refine_ridge / refine_stress: simulation-error refinement of the chosen model's
            parameters (``workbench.pipelines.refinement``; stress: the identification inputs' scale a refined model
            must stay bounded at, 0 switches the safeguard off).
    """

    def __init__(
        self,
        name: str = "sem",
        ylag: int = 1,
        xlag: Any = 1,
        degree: int = 3,
        n_max: int = 10,
        prerank: int = 30,
        criterion: str = "aic",
        srr_tol: float = 0.0,
        refine: str = "none",
        refine_max_nfev: int = 100,
        refine_ridge: float = 0.0,
        refine_stress: float = 1.5,
    ) -> None:
        self._store(locals())

    def fit(self, train: Dataset) -> PolynomialFitted:
        validate_common(self.name, self.ylag, self.xlag, self.degree, self.n_max, "aic", "min")
        names = aliases(train)
        inputs = [names[n] for n in train.input_names]
        pool = candidate_terms(OUTPUT, inputs, self.ylag, self.xlag, self.degree)
        result = sem_select(
            pool,
            narx_signals(train),
            OUTPUT,
            inputs,
            n_max=self.n_max,
            prerank=self.prerank,
            criterion=self.criterion,
            srr_tol=self.srr_tol,
            refine=False,
        )
        model, refinement = self._refined(result.model, train)
        return PolynomialFitted(
            self.name,
            model,
            train.input_names,
            train.output_name,
            multi_valued_channels(train),
            SelectionSteps(sem=result, refinement=refinement),
        )
