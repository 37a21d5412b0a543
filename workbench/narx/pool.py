"""The candidate pool of a structure selection: terms, their regressor matrix with identical columns
removed (e.g. those that sign² ≡ 1 makes equal), and the target; and :class:`PoolSpec`, how the pool's
candidates were generated, which every selection (``select(pool, signals, spec)`` of the pipelines' selection
parts, ``workbench.pipelines.parts``) is given beside it."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from workbench.narx.regressors import DedupeReport, dedupe, regressor_matrix
from workbench.narx.terms import Term

#: the NARX name of the output signal (inputs are x1, x2, ... in dataset order)
OUTPUT = "y"


@dataclass(frozen=True)
class PoolSpec:
    """How a candidate pool's terms were generated, and which of its inputs are multi-valued.

    ``inputs``: the NARX input names (``x1, x2, …``); ``ylag``: the output's largest lag; ``xlag``: the inputs'
    lags (one largest lag, one per input, or ``{"min": a, "max": b}``); ``output_lags``: the lags of the output's
    increments (sign_dy, abs_dy; read only where the pool has such candidates); ``multi_valued``: the NARX names of the inputs
    that take few distinct values (e.g. sign(v), ``workbench.pipelines.polynomial.multi_valued_channels``).
    """

    inputs: tuple[str, ...]
    ylag: int
    xlag: Any
    output_lags: tuple[int, ...] = (1,)
    multi_valued: tuple[str, ...] = ()


@dataclass(frozen=True)
class CandidatePool:
    """Candidate terms after removing identical columns, with the matrix and ``target`` (N - start,).

    ``matrix`` (N - start, n_generated) holds every generated term's column; ``columns`` (len(terms),) the
    kept ones (dedupe's ``kept``), so no deduplicated copy is made (FROLS reads ``matrix`` and ``columns``).
    """

    terms: tuple[Term, ...]
    matrix: np.ndarray
    columns: tuple[int, ...]
    target: np.ndarray
    start: int
    dedupe: DedupeReport
    n_generated: int

    @cached_property
    def P(self) -> np.ndarray:
        """The kept candidates' columns, (N - start, len(terms)): a copy made on first use."""
        return np.asfortranarray(self.matrix[:, list(self.columns)])


def build_pool(terms: Sequence[Term], signals: Mapping[str, np.ndarray], start: int | None = None) -> CandidatePool:
    """Regressor matrix of ``terms`` with identical columns marked (first kept)."""
    start = max(t.max_lag for t in terms) if start is None else start
    P = regressor_matrix(terms, signals, start=start)
    rep = dedupe(terms, P)
    return CandidatePool(
        tuple(terms[i] for i in rep.kept),
        P,
        rep.kept,
        np.asarray(signals[OUTPUT], dtype=float)[start:],
        start,
        rep,
        len(terms),
    )
