"""The candidate pool of a structure selection: terms, their regressor matrix with identical columns
removed (e.g. those that sign² ≡ 1 makes equal), and the target."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from workbench.narx.regressors import DedupeReport, dedupe, regressor_matrix
from workbench.narx.terms import Term

#: the NARX name of the output signal (inputs are x1, x2, ... in dataset order)
OUTPUT = "y"


@dataclass(frozen=True)
class CandidatePool:
    """Candidate terms (M,) after removing identical columns, with the matrix ``P`` (N - start, M) and
    ``target`` (N - start,)."""

    terms: tuple[Term, ...]
    P: np.ndarray
    target: np.ndarray
    start: int
    dedupe: DedupeReport
    n_generated: int


def build_pool(terms: Sequence[Term], signals: Mapping[str, np.ndarray], start: int | None = None) -> CandidatePool:
    """Regressor matrix of ``terms`` with identical columns removed (first kept)."""
    start = max(t.max_lag for t in terms) if start is None else start
    P = regressor_matrix(terms, signals, start=start)
    rep = dedupe(terms, P)
    kept = list(rep.kept)
    return CandidatePool(tuple(terms[i] for i in kept), np.asfortranarray(P[:, kept]),
                         np.asarray(signals[OUTPUT], dtype=float)[start:], start, rep, len(terms))
