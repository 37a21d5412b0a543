"""The record of a structure-selection run: every intermediate result a pipeline produced, typed, so
that the summary and the recording read them without probing (docs/design.md, the Fitted protocol)."""

from __future__ import annotations

from dataclasses import dataclass

from workbench.narx.choice import ValidationChoice
from workbench.narx.clusters import ClusterEvolution, SignReduction
from workbench.narx.estimation import ELSResult
from workbench.narx.frols import SelectionResult
from workbench.narx.orders import OrderSearch
from workbench.narx.pool import CandidatePool
from workbench.narx.refine import RefinementRecord
from workbench.narx.sem import SEMResult


@dataclass(frozen=True)
class SelectionSteps:
    """Intermediate results; a field is None when the pipeline has no such step (all None for a network).

    - ``pool``: the deduplicated candidate pool (455 terms for the paper's settings);
    - ``ordering``: the ERR ordering over which cluster coefficients evolve (cluster pipeline);
    - ``evolution``: cluster verdicts (genuine / spurious) along that ordering;
    - ``reduced_pool``: the pool restricted to the genuine clusters' regressors;
    - ``selection``: the final ERR ordering with its information criterion and chosen size;
    - ``els``: the parameter estimate (LS/ELS) of the chosen structure;
    - ``sign_reduction``: clusters merged under s² ≡ 1 for the ±1 inputs (cluster pipeline);
    - ``sem``: the simulation-error selection history (sem pipeline);
    - ``refinement``: the simulation-error refinement of the final parameters, when enabled;
    - ``orders``: the order search of a linear baseline (``arx``, ``oe``): every order's free-run RRSE on the
      selection record and the one chosen.
    - ``choice``: the size chosen by free-run error on the held-out record, the criterion's beside (when
      the pipeline's ``selection.choice`` is ``validation``).
    """

    pool: CandidatePool | None = None
    ordering: SelectionResult | None = None
    evolution: ClusterEvolution | None = None
    reduced_pool: CandidatePool | None = None
    selection: SelectionResult | None = None
    els: ELSResult | None = None
    sign_reduction: SignReduction | None = None
    sem: SEMResult | None = None
    refinement: RefinementRecord | None = None
    orders: OrderSearch | None = None
    choice: ValidationChoice | None = None
