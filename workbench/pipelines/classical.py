"""Classical pipeline (Martins & Aguirre 2016, sec. 4.1): ERR ordering of the
full candidate pool (n_y = n_x = ℓ = 3 -> 455 terms), size by an information
criterion (AIC), parameters by extended least squares with noise terms that
are dropped in simulation; optionally refined by simulation-error minimisation (``refinement``).
"""

from __future__ import annotations

from typing import Any

from workbench.data import Dataset
from workbench.pipelines.parts import Estimator, FROLSSelection, OutputFunctions, Refinement
from workbench.pipelines.polynomial import (
    MAX_CANDIDATE_BYTES,
    PolynomialFitted,
    PolynomialPipeline,
    multi_valued_channels,
    narx_inputs,
    narx_signals,
)


class ClassicalPipeline(PolynomialPipeline):
    """ERR + information criterion over the full candidate pool; LS/ELS estimation; optional refinement.

    Parameters
    ----------
    name, ylag, xlag, degree
        The run's name and the candidate pool (documented at :class:`~workbench.pipelines.polynomial.PolynomialPipeline`).
    selection : FROLSSelection
        ERR ordering and the information criterion that sizes the model (``n_terms``, ``criterion``, ``rule``).
    estimator : Estimator
        Parameter estimation of the selected terms (``method`` ``els`` or ``ls`` and the ELS options).
    output_functions : OutputFunctions
        Candidates of the output's own increments, sign(Δy) and |Δy| times monomials, added to the pool (none by
        default; docs/design.md, "Output-driven hysteresis").
    refinement : Refinement
        Simulation-error refinement of the final parameters (``mode`` ``none`` reproduces sec. 4.1).
    max_candidate_bytes : float
        Largest candidate matrix (float64 bytes) built; a larger pool is refused before it is built.
    """

    PARTS = {
        "selection": FROLSSelection,
        "estimator": Estimator,
        "refinement": Refinement,
        "output_functions": OutputFunctions,
    }

    def __init__(
        self,
        name: str = "classical",
        ylag: int = 3,
        xlag: Any = 3,
        degree: int = 3,
        selection: FROLSSelection = FROLSSelection(),
        estimator: Estimator = Estimator(),
        refinement: Refinement = Refinement(),
        max_candidate_bytes: float = MAX_CANDIDATE_BYTES,
        output_functions: OutputFunctions = OutputFunctions(),
    ) -> None:
        self.name = name
        self.ylag = ylag
        self.xlag = xlag
        self.degree = degree
        self.selection = selection
        self.estimator = estimator
        self.refinement = refinement
        self.max_candidate_bytes = max_candidate_bytes
        self.output_functions = output_functions

    @property
    def SCHEDULE_WEIGHT(self) -> float:  # the workers' scheduling attribute (workbench.runs.workers)
        """Relative cost for the order in which parallel workers take pipelines (longest first; wall time only,
        never results): 1 + (n_terms / 40)² with the simulation-error refinement (its Jacobians cost O(n_terms²)
        per sample: the oscillator's 90-term fit is the longest of ``experiment=bouc_wen``, weight 6.1 against
        ``sem``'s 3), else 1."""
        if self.refinement.mode == "none":
            return 1.0
        return 1.0 + (float(self.selection.n_terms) / 40.0) ** 2

    def fit_dataset(self, train: Dataset) -> PolynomialFitted:
        """Select, estimate and (optionally) refine a polynomial NARX model on the identification record ``train``.

        ``selection.choice: validation``: the ERR ordering on ``train`` without its last ``selection.holdout``
        share, the size by the nested models' free-run error on that held-out part (docs/design.md, "Choices on
        validation free-run error"); the chosen terms are then estimated on the whole of ``train``."""
        self._checked()
        split = self._split(train)
        fit_on = train if split is None else split.estimation
        signals = narx_signals(fit_on)
        pool = self._full_pool(fit_on, signals)
        sel, choice = self._nested_choice(self.selection.select(pool, signals, self._pool_spec(fit_on)), split, train)
        model, els = self.estimator.fit(sel.chosen_terms, narx_signals(train), narx_inputs(train), pool.start)
        steps = {"pool": pool, "selection": sel, "els": els, "choice": choice}
        return self._finish(model, train, multi_valued_channels(train), **steps)
