"""Term-cluster-based pipeline (Martins & Aguirre 2016, sec. 4.2).

1. ERR ordering of the full candidate pool;
2. cluster-coefficient evolution over the nested models 1..n_order;
3. spurious clusters (coefficient tends to zero or changes sign) are removed;
4. the pool is restricted to the unit-delayed regressors of the genuine clusters (``lags: unit``, the
   paper's choice) or to every lag of them up to ylag/xlag (``lags: all``, for higher-order dynamics);
5. the model size is chosen by an information criterion on that pool;
6. parameters by extended least squares; optionally refined by simulation-error minimisation (``refinement``).

A multi-valued input that is exactly ±1 on the identification record (sign(v) without zeros) obeys
sign² ≡ 1, so Ω_{x2 x3²} is the cluster Ω_{x2}: clusters are reduced canonically before they are judged
and the reduction is kept in ``steps.sign_reduction``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.data import Dataset
from workbench.narx.clusters import (
    ClusterEvolution,
    cluster_evolution,
    clusters_of,
    lagged_terms,
    plus_minus_one_signals,
    reduce_clusters,
    unit_delayed_terms,
)
from workbench.narx.frols import SelectionResult
from workbench.narx.pool import OUTPUT, CandidatePool, build_pool
from workbench.pipelines.parts import ClusterSelection, Estimator, OutputFunctions, Refinement, err_selection
from workbench.pipelines.polynomial import (
    MAX_CANDIDATE_BYTES,
    PolynomialFitted,
    PolynomialPipeline,
    aliases,
    multi_valued_channels,
    narx_inputs,
    narx_signals,
    validation_choice,
)


def max_lag(spec: Any) -> int:
    """The largest lag of a per-input lag specification (``lags: all`` uses it for every input)."""
    if isinstance(spec, dict):
        return max(max_lag(v) for v in spec.values())
    if isinstance(spec, (list, tuple)):
        return max(max_lag(v) for v in spec) if spec else 1
    return int(spec)


def evolve_clusters(
    rule: ClusterSelection, ordering: SelectionResult, pool: CandidatePool, signals: dict, pm1: tuple[str, ...]
) -> ClusterEvolution:
    """Cluster-coefficient evolution over ``ordering`` (steps 2-3 of the module docstring); each cluster's
    coefficient is scaled by the RMS of its unit-delayed regressor over the output's RMS (``zero_atol``)."""
    evolution_clusters = clusters_of(ordering.terms, pm1)
    units = build_pool(unit_delayed_terms(evolution_clusters), signals, start=pool.start)
    rms_y = float(np.sqrt(np.mean(pool.target**2)))
    scales = {t.cluster: float(np.sqrt(np.mean(units.P[:, j] ** 2))) / rms_y for j, t in enumerate(units.terms)}
    return cluster_evolution(
        ordering,
        zero_rtol=rule.zero_rtol,
        sign_rtol=rule.sign_rtol,
        zero_atol=rule.zero_atol,
        scales=scales,
        pool=pool.terms,
        pm1=pm1,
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
        self._store(locals())

    def _genuine_pool(self, genuine: list, signals: dict, start: int) -> CandidatePool:
        """The pool of the genuine clusters' regressors: unit-delayed or every lag (``selection.lags``)."""
        if self.selection.lags == "unit":
            terms = unit_delayed_terms(genuine)
        else:
            xlag = self.xlag if not isinstance(self.xlag, (list, tuple, dict)) else max_lag(self.xlag)
            terms = lagged_terms(genuine, self.ylag, xlag, output_lags=self.output_functions.lag_list)
        return build_pool(terms, signals, start=start)

    def fit(self, train: Dataset) -> PolynomialFitted:
        """The steps of the module docstring on the identification record ``train``.

        ``selection.choice: validation``: steps 1-5 on ``train`` without its last ``selection.holdout`` share,
        the size on the genuine clusters' pool by the nested models' free-run error on that held-out part
        (docs/design.md, "Choices on validation free-run error"); the chosen terms are then estimated (and
        refined) on the whole of ``train``."""
        self._checked()
        rule = self.selection
        split = self._split(train)
        fit_on = train if split is None else split.estimation
        signals = narx_signals(fit_on)
        pool = self._full_pool(fit_on, signals)
        ordering = err_selection(pool, rule.n_order, rule.criterion, rule.rule)
        multi = {aliases(fit_on)[c] for c in multi_valued_channels(fit_on)}
        pm1 = tuple(s for s in plus_minus_one_signals({k: v[pool.start :] for k, v in signals.items()}) if s in multi)
        evolution = evolve_clusters(rule, ordering, pool, signals, pm1)
        if not evolution.genuine:
            raise ValueError(
                f"{self.name}: no genuine cluster among {len(evolution.clusters)} evaluated; "
                f"loosen selection.zero_rtol/sign_rtol or raise selection.n_order"
            )
        reduced = self._genuine_pool(evolution.genuine, signals, pool.start)
        final = err_selection(reduced, len(reduced.terms), rule.criterion, rule.rule)
        choice = None
        if split is not None:
            models = final.nested_models(OUTPUT, narx_inputs(train))
            choice = validation_choice(
                models, split, final.criterion, final.chosen_size - 1, train, self.selection.choice_rtol
            )
            final = final.with_size(int(choice.sizes[choice.chosen]))
        model, els = self.estimator.fit(final.chosen_terms, narx_signals(train), narx_inputs(train), pool.start)
        return self._finish(
            model,
            train,
            multi_valued_channels(train),
            pool=pool,
            ordering=ordering,
            evolution=evolution,
            reduced_pool=reduced,
            selection=final,
            els=els,
            sign_reduction=reduce_clusters(clusters_of(ordering.terms), pm1) if pm1 else None,
            choice=choice,
        )
