"""Candidate term pools for polynomial NARX(MAX) models.

``candidate_terms("y", ["x1", "x2", "x3"], ylag=3, xlag=3, degree=3)`` gives the
455 terms of Martins & Aguirre (2016) section 4.1: the constant and every
product of degree <= 3 of the 12 lagged signals y(k-1..3), x_i(k-1..3).
"""
from __future__ import annotations

from itertools import combinations_with_replacement
from typing import Sequence

from workbench.narx.terms import Factor, Term

LagSpec = int | Sequence[int]


def _lags(spec: LagSpec, what: str) -> list[int]:
    """``3`` -> [1, 2, 3]; ``[1, 3]`` -> [1, 3]."""
    if isinstance(spec, bool):
        raise ValueError(f"{what}: lag must be an int or a list of ints, got {spec!r}")
    if isinstance(spec, int):
        if spec < 0:
            raise ValueError(f"{what}: maximum lag must be >= 0, got {spec}")
        return list(range(1, spec + 1))
    lags = [int(v) for v in spec]
    if any(v < 1 for v in lags) or len(set(lags)) != len(lags):
        raise ValueError(f"{what}: lags must be distinct integers >= 1, got {list(spec)!r}")
    return sorted(lags)


def lagged_signals(output: str | None, inputs: Sequence[str], ylag: LagSpec,
                   xlag: LagSpec | Sequence[LagSpec]) -> list[Factor]:
    """The base regressors, output lags first, then each input's lags.

    ``xlag`` is one spec for all inputs, or one per input (an int or a list of lags each).
    """
    base: list[Factor] = []
    if output is not None:
        base += [Factor(output, lag) for lag in _lags(ylag, f"ylag of {output!r}")]
    if isinstance(xlag, (int, bool)):
        per_input = [xlag] * len(inputs)
    else:
        per_input = list(xlag)
        if per_input and all(isinstance(v, int) and not isinstance(v, bool) for v in per_input) \
                and len(per_input) != len(inputs):
            raise ValueError(f"xlag has {len(per_input)} entries for {len(inputs)} inputs")
        if len(per_input) != len(inputs):
            raise ValueError(f"xlag has {len(per_input)} entries for {len(inputs)} inputs")
    for name, spec in zip(inputs, per_input):
        base += [Factor(name, lag) for lag in _lags(spec, f"xlag of {name!r}")]
    return base


def candidate_terms(output: str, inputs: Sequence[str], ylag: LagSpec,
                    xlag: LagSpec | Sequence[LagSpec], degree: int,
                    constant: bool = True) -> list[Term]:
    """All monomials of degree 1..``degree`` of the lagged signals (plus ``1``).

    Deterministic order: constant, then by degree, then lexicographic in the
    base order (y lags, then x1 lags, x2 lags, ...). Returns a list of Terms.
    """
    if degree < 1:
        raise ValueError(f"degree must be >= 1, got {degree}")
    if len(set(inputs)) != len(inputs) or output in inputs:
        raise ValueError(f"signal names must be distinct: output {output!r}, inputs {list(inputs)!r}")
    base = lagged_signals(output, inputs, ylag, xlag)
    terms: list[Term] = [Term(())] if constant else []
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(base, d):
            terms.append(Term(combo))
    return terms


def noise_candidate_terms(output: str, inputs: Sequence[str], residual: str, ylag: LagSpec,
                          xlag: LagSpec | Sequence[LagSpec], elag: LagSpec,
                          degree: int) -> list[Term]:
    """Moving-average (noise) candidates: monomials with at least one lagged residual."""
    base = lagged_signals(output, inputs, ylag, xlag) + [Factor(residual, lag) for lag in _lags(elag, "elag")]
    out = []
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(base, d):
            if any(f.signal == residual for f in combo):
                out.append(Term(combo))
    return out
