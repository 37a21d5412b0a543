"""Simulation-error selection pipeline (Piroddi & Spinelli 2003; docs/design.md, "Simulation-error methods").

1. the candidate pool (ylag, xlag, degree), identical columns removed;
2. the candidates pre-ranked by ERR (one-step FROLS), the top ``prerank`` kept;
3. the term set grown by the free-run (simulation) error of each candidate model, terms pruned when their
   removal does not raise the criterion; sized by an information criterion on the simulation error (and
   ``srr_tol``: stop when the best addition lowers the simulation error by less than that share of the
   output power);
   (steps 2-3: the ``selection`` part, :class:`~workbench.pipelines.parts.SEMSelection`, on
   :func:`workbench.narx.sem.sem_select`);
4. optionally, the chosen model's parameters refined by simulation-error minimisation (``refinement``).

Every step is in ``steps.sem`` (its history: terms added/pruned with the simulation error of each step).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from workbench.core.dataset import Dataset
from workbench.narx.choice import ValidationChoice
from workbench.narx.model import PolynomialNARX
from workbench.narx.pool import OUTPUT
from workbench.narx.sem import SEMResult
from workbench.pipelines.parts import Estimator, OutputFunctions, Refinement, SEMSelection
from workbench.pipelines.polynomial import (
    HeldOut,
    PolynomialFitted,
    PolynomialPipeline,
    full_pool,
    multi_valued_channels,
    narx_inputs,
    narx_signals,
    validation_choice,
)


class SEMPipeline(PolynomialPipeline):
    """Simulation-error structure selection over the candidate pool; LS parameters, optional refinement.

    Parameters
    ----------
    name, ylag, xlag, degree
        The run's name and the candidate pool (documented at :class:`~workbench.pipelines.polynomial.PolynomialPipeline`).
    selection : SEMSelection
        The simulation-error selection: ``n_max``, ``prerank``, ``criterion``, ``srr_tol``.
    output_functions : OutputFunctions
        Candidates of the output's own increments, sign(Δy) and |Δy| times monomials, added to the pool (none by
        default; docs/design.md, "Output-driven hysteresis").
    refinement : Refinement
        Simulation-error refinement of the chosen model's parameters (:func:`workbench.narx.refine.refine_model`).
    """

    PARTS = {"selection": SEMSelection, "refinement": Refinement, "output_functions": OutputFunctions}
    #: relative cost for the order in which parallel workers take pipelines (longest first; wall time only,
    #: never results; ``workbench.runs.workers``): the search simulates thousands of candidate models
    SCHEDULE_WEIGHT = 3

    def __init__(
        self,
        name: str = "sem",
        ylag: int = 1,
        xlag: Any = 1,
        degree: int = 3,
        selection: SEMSelection = SEMSelection(),
        refinement: Refinement = Refinement(),
        output_functions: OutputFunctions = OutputFunctions(),
    ) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.degree = degree
        self.selection = selection
        self.refinement = refinement
        self.output_functions = output_functions

    def fit_dataset(self, train: Dataset) -> PolynomialFitted:
        """Select terms by free-run error on the identification record ``train``, then (optionally) refine.

        ``selection.choice: validation``: the search on ``train`` without its last ``selection.holdout`` share,
        the model among the search's steps by free-run error on that held-out part (docs/design.md, "Choices on
        validation free-run error"; the criterion's step reported beside); its terms are then estimated by least
        squares on the whole of ``train``."""
        self._checked()
        split = self._split(train)
        fit_on = train if split is None else split.estimation
        signals = narx_signals(fit_on)
        # the candidate pool of ylag, xlag, degree and output_functions; the sem pipeline sets no size limit
        pool = full_pool(fit_on, self.ylag, self.xlag, self.degree, math.inf, self.name, signals, self.output_functions)
        result = self.selection.select(pool, signals, self._pool_spec(fit_on))
        if split is None:
            return self._finish(result.model, train, multi_valued_channels(train), sem=result)
        result, choice = self._choose(result, split, train)
        return self._finish(result.model, train, multi_valued_channels(train), sem=result, choice=choice)

    def _choose(self, result: SEMResult, split: HeldOut, train: Dataset) -> tuple[SEMResult, ValidationChoice]:
        """The search step whose model does best on the held-out part, re-estimated (LS) on all of ``train``."""
        steps = [i for i, s in enumerate(result.history) if s.terms]
        models = [
            PolynomialNARX(OUTPUT, result.model.inputs, result.history[i].terms, result.history[i].theta) for i in steps
        ]
        crit = steps.index(result.chosen_step) if result.chosen_step in steps else len(steps) - 1
        choice = validation_choice(
            models, split, result.criterion, crit, train, self.selection.choice_rtol, self.selection.edge_limit
        )
        step = steps[choice.chosen]
        start = max(t.max_lag for t in result.history[step].terms)
        model, _ = Estimator(method="ls").fit(
            result.history[step].terms, narx_signals(train), narx_inputs(train), start
        )
        msg = f"{result.message}; step {step} chosen by validation free-run RRSE ({result.criterion}: step {result.chosen_step})"
        return dataclasses.replace(result, model=model, chosen_step=step, message=msg), choice
