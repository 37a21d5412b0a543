"""Term-cluster-based pipeline (Martins & Aguirre 2016, sec. 4.2).

1-5. the term-cluster rule, the ``selection`` part (:class:`~workbench.pipelines.parts.ClusterSelection`, the
   steps in :mod:`workbench.narx.clusters`): ERR ordering of the full candidate pool, the clusters'
   coefficients over its nested models, spurious clusters removed, the genuine clusters' pool (``lags``
   ``unit`` or ``all``) sized by an information criterion;
6. parameters by extended least squares; optionally refined by simulation-error minimisation (``refinement``).

A multi-valued input that is exactly ±1 on the identification record (sign(v) without zeros) obeys
sign² ≡ 1, so Ω_{x2 x3²} is the cluster Ω_{x2}: clusters are reduced canonically before they are judged
and the reduction is kept in ``steps.sign_reduction``.
"""

from __future__ import annotations

from typing import Any

from workbench.data import Dataset
from workbench.narx.clusters import NoGenuineCluster
from workbench.pipelines.parts import ClusterSelection, Estimator, OutputFunctions, Refinement
from workbench.pipelines.polynomial import (
    MAX_CANDIDATE_BYTES,
    PolynomialFitted,
    PolynomialPipeline,
    multi_valued_channels,
    narx_inputs,
    narx_signals,
)


class ClusterPipeline(PolynomialPipeline):
    """Cluster-based structure selection; every intermediate result is kept in ``steps``.

    Parameters
    ----------
    name, ylag, xlag, degree
        The run's name and the candidate pool; ``lags: all`` uses ylag/xlag (documented at :class:`~workbench.pipelines.polynomial.PolynomialPipeline`).
    selection : ClusterSelection
        The term-cluster rule: ordering length, spurious-cluster thresholds, criterion, ``lags``.
    estimator : Estimator
        Parameter estimation of the selected terms (``method`` ``els`` or ``ls`` and the ELS options).
    output_functions : OutputFunctions
        Candidates of the output's own increments, sign(Δy) and |Δy| times monomials, added to the pool (none by
        default; docs/design.md, "Output-driven hysteresis").
    refinement : Refinement
        Simulation-error refinement of the final parameters (safeguarded, on by default).
    max_candidate_bytes : float
        Largest candidate matrix (float64 bytes) built; a larger pool is refused before it is built.
    """

    PARTS = {
        "selection": ClusterSelection,
        "estimator": Estimator,
        "refinement": Refinement,
        "output_functions": OutputFunctions,
    }

    def __init__(
        self,
        name: str = "cluster",
        ylag: int = 3,
        xlag: Any = 3,
        degree: int = 3,
        selection: ClusterSelection = ClusterSelection(),
        estimator: Estimator = Estimator(),
        refinement: Refinement = Refinement(mode="simulation"),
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

    def fit_dataset(self, train: Dataset) -> PolynomialFitted:
        """The steps of the module docstring on the identification record ``train``.

        ``selection.choice: validation``: steps 1-5 on ``train`` without its last ``selection.holdout`` share,
        the size on the genuine clusters' pool by the nested models' free-run error on that held-out part
        (docs/design.md, "Choices on validation free-run error"); the chosen terms are then estimated (and
        refined) on the whole of ``train``."""
        self._checked()
        split = self._split(train)
        fit_on = train if split is None else split.estimation
        signals = narx_signals(fit_on)
        pool = self._full_pool(fit_on, signals)
        try:
            result = self.selection.select(pool, signals, self._pool_spec(fit_on))
        except NoGenuineCluster as exc:
            raise NoGenuineCluster(f"{self.name}: {exc}") from None
        final, choice = self._nested_choice(result.selection, split, train)
        model, els = self.estimator.fit(final.chosen_terms, narx_signals(train), narx_inputs(train), pool.start)
        return self._finish(
            model,
            train,
            multi_valued_channels(train),
            pool=pool,
            ordering=result.ordering,
            evolution=result.evolution,
            reduced_pool=result.reduced_pool,
            selection=final,
            els=els,
            sign_reduction=result.sign_reduction,
            choice=choice,
        )
