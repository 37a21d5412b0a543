"""Candidate term pools for polynomial NARX(MAX) models.

``candidate_terms("y", ["x1", "x2", "x3"], ylag=3, xlag=3, degree=3)`` gives the
455 terms of Martins & Aguirre (2016) section 4.1: the constant and every
product of degree <= 3 of the 12 lagged signals y(k-1..3), x_i(k-1..3).

Lag specifications
------------------
One *lag spec* gives the lags of one signal:

- an int ``n``: lags ``1..n`` (``0``: no lags of that signal);
- a list of ints: exactly those lags, e.g. ``[0, 1, 2]`` (``0`` is the current
  sample x(k), direct feedthrough) or ``[2, 3]`` (a delay of 2);
- a mapping ``{"min": a, "max": b}``: lags ``a..b`` (``min`` defaults to 1),
  e.g. ``{"min": 0, "max": 2}`` = ``[0, 1, 2]``, ``{"min": 3, "max": 5}`` = delay 3.

``ylag`` is one lag spec; output lags start at 1 (y(k) is what the model
predicts), so lag 0 of the output is an error. ``xlag`` is either one lag spec
shared by every input or a per-input form:

- a list with one lag spec per input, at least one of them a list or mapping,
  e.g. ``[[0, 1], 3]`` (x1: lags 0, 1; x2: lags 1..3), ``[[0, 1, 2]]`` (one
  input: lags 0..2), ``[[1, 2, 3], [1, 2]]`` (per-input maximum lags 3 and 2);
- a mapping input name -> lag spec naming every input, e.g.
  ``{"x1": [0, 1], "x2": {"min": 2, "max": 4}}``.

A flat list of ints is one lag set shared by every input (``xlag=[0, 1]`` with
three inputs: lags 0 and 1 of each), except when its length equals the number
of inputs: ``xlag=[0, 1, 2]`` with three inputs could mean "lags 0, 1, 2 of
each input" or "maximum lags 0, 1, 2, one per input", so it is a ValueError
that shows both unambiguous spellings (``[[0, 1, 2]] * 3``, or
``[[], [1], [1, 2]]``). Strings are never lag specs (``ylag="3"`` is an error).
"""

from __future__ import annotations

import operator
from collections.abc import Mapping, Sequence
from itertools import combinations_with_replacement
from typing import Any

from workbench.narx.output_functions import check_functions
from workbench.narx.terms import Factor, Term

LagSpec = int | Sequence[int] | Mapping[str, int]


def _is_int(v: Any) -> bool:
    if isinstance(v, bool):
        return False
    try:
        operator.index(v)
    except TypeError:
        return False
    return True


def _is_int_list(v: Any) -> bool:
    return isinstance(v, Sequence) and not isinstance(v, (str, bytes)) and all(_is_int(e) for e in v)


def _lags(spec: Any, what: str, min_lag: int = 0) -> list[int]:
    """One lag spec -> sorted distinct lags: ``3`` -> [1, 2, 3]; ``[0, 2]`` -> [0, 2];
    ``{"min": 0, "max": 2}`` -> [0, 1, 2]. Lags below ``min_lag`` -> ValueError."""
    if _is_int(spec):
        n = operator.index(spec)
        if n < 0:
            raise ValueError(f"{what}: maximum lag must be >= 0, got {n}")
        return list(range(1, n + 1))
    if isinstance(spec, Mapping):
        unknown = set(spec) - {"min", "max"}
        if unknown or "max" not in spec:
            raise ValueError(
                f"{what}: a lag range is {{'min': a, 'max': b}} ('min' optional, default 1); got {dict(spec)!r}"
            )
        lo, hi = spec.get("min", 1), spec["max"]
        if not (_is_int(lo) and _is_int(hi)):
            raise ValueError(f"{what}: 'min' and 'max' must be integers, got {dict(spec)!r}")
        lo, hi = operator.index(lo), operator.index(hi)
        if hi < lo:
            raise ValueError(f"{what}: 'max' ({hi}) is smaller than 'min' ({lo})")
        lags = list(range(lo, hi + 1))
    elif _is_int_list(spec):
        lags = [operator.index(v) for v in spec]
        if len(set(lags)) != len(lags):
            raise ValueError(f"{what}: lags must be distinct, got {list(spec)!r}")
    else:
        raise ValueError(
            f"{what}: a lag spec is an int, a list of ints or {{'min': a, 'max': b}}, "
            f"got {spec!r} ({type(spec).__name__})"
        )
    if any(v < min_lag for v in lags):
        detail = " (output lags start at 1: y(k) is the predicted sample)" if min_lag == 1 else ""
        raise ValueError(f"{what}: lags must be >= {min_lag}{detail}, got {list(lags)!r}")
    return sorted(lags)


def input_lags(inputs: Sequence[str], xlag: Any) -> dict[str, list[int]]:
    """Resolve ``xlag`` (see the module docstring) to input name -> sorted lags."""
    inputs = list(inputs)
    n = len(inputs)
    if isinstance(xlag, (str, bytes)):
        raise ValueError(f"xlag must be an int, a list or a mapping, got the string {xlag!r}")
    if isinstance(xlag, Mapping) and not (set(xlag) <= {"min", "max"} and not set(xlag) & set(inputs)):
        missing = [name for name in inputs if name not in xlag]
        unknown = [str(k) for k in xlag if k not in inputs]
        if missing or unknown:
            raise ValueError(
                f"xlag mapping must name every input exactly: missing {missing}, unknown {unknown}; inputs {inputs}"
            )
        return {name: _lags(xlag[name], f"xlag of {name!r}") for name in inputs}
    if _is_int(xlag) or isinstance(xlag, Mapping):
        return {name: _lags(xlag, f"xlag of {name!r}") for name in inputs}
    if not isinstance(xlag, Sequence):
        raise ValueError(f"xlag must be an int, a list or a mapping, got {xlag!r} ({type(xlag).__name__})")
    per = list(xlag)
    if _is_int_list(per):
        if len(per) == n:
            raise ValueError(
                f"ambiguous xlag={per!r} for {n} input(s) {inputs}: a flat list of {n} ints could be one lag "
                f"set for every input or one maximum lag per input; write the lag set per input, e.g. "
                f"{[per] * n!r}, or the per-input maxima as {[[*range(1, v + 1)] for v in per]!r}"
            )
        return {name: _lags(per, f"xlag of {name!r}") for name in inputs}
    if len(per) != n:
        raise ValueError(f"xlag has {len(per)} entries for {n} inputs {inputs}")
    return {name: _lags(spec, f"xlag of {name!r}") for name, spec in zip(inputs, per)}


def lagged_signals(output: str | None, inputs: Sequence[str], ylag: LagSpec, xlag: Any) -> list[Factor]:
    """The base regressors, output lags first, then each input's lags (ascending).

    ``ylag``: one lag spec (lags >= 1); ``xlag``: see the module docstring.
    """
    base: list[Factor] = []
    if output is not None:
        base += [Factor(output, lag) for lag in _lags(ylag, f"ylag of {output!r}", min_lag=1)]
    for name, lags in input_lags(inputs, xlag).items():
        base += [Factor(name, lag) for lag in lags]
    return base


def candidate_terms(
    output: str, inputs: Sequence[str], ylag: LagSpec, xlag: Any, degree: int, constant: bool = True
) -> list[Term]:
    """All monomials of degree 1..``degree`` of the lagged signals (plus ``1``).

    Deterministic order: constant, then by degree, then lexicographic in the
    base order (y lags, then x1 lags, x2 lags, ...). Returns a list of Terms.
    """
    if not _is_int(degree) or degree < 1:
        raise ValueError(f"degree must be an integer >= 1, got {degree!r}")
    if len(set(inputs)) != len(inputs) or output in inputs:
        raise ValueError(f"signal names must be distinct: output {output!r}, inputs {list(inputs)!r}")
    base = lagged_signals(output, inputs, ylag, xlag)
    terms: list[Term] = [Term(())] if constant else []
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(base, d):
            terms.append(Term(combo))
    return terms


def noise_candidate_terms(
    output: str, inputs: Sequence[str], residual: str, ylag: LagSpec, xlag: Any, elag: LagSpec, degree: int
) -> list[Term]:
    """Moving-average (noise) candidates: monomials with at least one lagged residual (lags >= 1)."""
    base = lagged_signals(output, inputs, ylag, xlag) + [
        Factor(residual, lag) for lag in _lags(elag, "elag", min_lag=1)
    ]
    out = []
    for d in range(1, degree + 1):
        for combo in combinations_with_replacement(base, d):
            if any(f.signal == residual for f in combo):
                out.append(Term(combo))
    return out


def output_function_lags(spec: Any, what: str = "output_function_lags") -> list[int]:
    """The lags (>= 1) of the output-increment factors from a lag spec: ``2`` -> [1, 2]; ``[1, 3]``; ``{"max": 2}``."""
    lags = _lags(spec, what, min_lag=1)
    if not lags:
        raise ValueError(f"{what}: at least one lag >= 1 is needed, got {spec!r}")
    return lags


def output_function_terms(
    output: str,
    inputs: Sequence[str],
    ylag: LagSpec,
    xlag: Any,
    functions: Sequence[str],
    lags: LagSpec = 1,
    degree: int = 2,
) -> list[Term]:
    """Candidates with one factor of the output's increments: ``sign_dy(k-i)`` or ``abs_dy(k-i)``
    (``functions``, at the lags of ``lags``, >= 1) times every monomial of degree 0..``degree``-1 of the
    base regressors (:func:`lagged_signals` of ``ylag``/``xlag``); docs/design.md, "Output-driven hysteresis".

    ``degree`` is the total degree, the derived factor included (``degree=2``: sign_dy(k-1),
    sign_dy(k-1)*y(k-2), abs_dy(k-1)*x1(k), …). One derived factor per term: sign(Δy)² ≡ 1 away from
    Δy = 0 and |Δy|·sign(Δy) = Δy is linear in y. Order: by function, lag, then degree as
    :func:`candidate_terms`. ``functions`` empty -> [].
    """
    fns = check_functions(functions, output)
    if not fns:
        return []
    if not _is_int(degree) or degree < 1:
        raise ValueError(f"degree of the output-function terms must be an integer >= 1, got {degree!r}")
    base = lagged_signals(output, inputs, ylag, xlag)
    derived = [Factor(f, lag) for f in fns for lag in output_function_lags(lags)]
    terms: list[Term] = []
    for d in derived:
        for extra in range(degree):
            for combo in combinations_with_replacement(base, extra):
                terms.append(Term((d, *combo)))
    return terms
