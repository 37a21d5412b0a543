"""The record of a structure-selection run: every intermediate result a pipeline produced, typed, so
that the summary and the recording read them without probing (docs/design.md, the Fitted protocol)."""
from __future__ import annotations

from dataclasses import dataclass

from workbench.narx.clusters import ClusterEvolution
from workbench.narx.estimation import ELSResult
from workbench.narx.frols import SelectionResult
from workbench.narx.pool import CandidatePool


@dataclass(frozen=True)
class SelectionSteps:
    """Intermediate results; a field is None when the pipeline has no such step (all None for a network).

    - ``pool``: the deduplicated candidate pool (455 terms for the paper's settings);
    - ``ordering``: the ERR ordering over which cluster coefficients evolve (cluster pipeline);
    - ``evolution``: cluster verdicts (genuine / spurious) along that ordering;
    - ``reduced_pool``: the pool restricted to the genuine clusters' regressors;
    - ``selection``: the final ERR ordering with its information criterion and chosen size;
    - ``els``: the parameter estimate (LS/ELS) of the chosen structure.
    """

    pool: CandidatePool | None = None
    ordering: SelectionResult | None = None
    evolution: ClusterEvolution | None = None
    reduced_pool: CandidatePool | None = None
    selection: SelectionResult | None = None
    els: ELSResult | None = None
